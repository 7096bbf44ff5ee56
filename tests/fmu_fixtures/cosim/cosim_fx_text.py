"""Fixture FMU: String signals (plain pythonfmu, no dependencies declared).

After the step from t: text = prefix + str(n) (n = steps taken), echo =
text_in, length = len(text_in) (Integer).
"""
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, String


class CosimFxText(Fmi2Slave):
    """String source and String echo."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.prefix = "n="
        self.text_in = ""
        self.n = 0
        self.text = "n=0"
        self.echo = ""
        self.length = 0
        self.register_variable(String("prefix", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(String("text_in", causality=Fmi2Causality.input))
        self.register_variable(String("text", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        self.register_variable(String("echo", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        self.register_variable(Integer("length", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def exit_initialization_mode(self):
        self.text = f"{self.prefix}{self.n}"

    def do_step(self, current_time, step_size):
        self.n += 1
        self.text = f"{self.prefix}{self.n}"
        self.echo = self.text_in
        self.length = len(self.text_in)
        return True
