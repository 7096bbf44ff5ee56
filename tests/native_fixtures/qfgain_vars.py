"""The variables of the layer's test model QfGain (tests/native_fixtures/QfGain.c)."""
from fmu_support.native_build import NativeVar as V

VARIABLES = [
    V("u", 0, "Real", "input", "continuous", "input", 0.0, unit="V", lo=-1e6, hi=1e6),
    V("k", 1, "Real", "parameter", "tunable", "gain", 2.0, unit="1", initial="exact", lo=-100.0, hi=100.0),
    V("offset", 2, "Real", "parameter", "fixed", "offset", 0.0, unit="V", initial="exact"),
    V("seed", 3, "Integer", "parameter", "fixed", "noise seed", 1, initial="exact", lo=-1000, hi=1000),
    V("enabled", 4, "Boolean", "parameter", "tunable", "gain on", True, initial="exact"),
    V("label", 5, "String", "parameter", "fixed", "a label", "gain", initial="exact"),
    V("fail_at", 6, "Real", "parameter", "tunable", "error after this time (<0 never)", -1.0, unit="s",
      initial="exact"),
    V("discard_at", 7, "Real", "parameter", "tunable", "discard after this time", -1.0, unit="s",
      initial="exact"),
    V("terminate_at", 8, "Real", "parameter", "tunable", "terminate after this time", -1.0, unit="s",
      initial="exact"),
    V("nan_at", 9, "Real", "parameter", "tunable", "NaN output after this time", -1.0, unit="s",
      initial="exact"),
    V("y", 10, "Real", "output", "continuous", "k u + offset", None, unit="V", initial="calculated",
      depends_on=("u",)),
    V("acc", 11, "Real", "output", "continuous", "integral of u", None, unit="V.s", initial="calculated",
      depends_on=()),
    V("noise", 12, "Real", "output", "continuous", "N(0,1) per step", None, unit="1", initial="calculated",
      depends_on=()),
    V("n_steps", 13, "Integer", "output", "discrete", "steps done", None, initial="calculated", depends_on=()),
    V("positive", 14, "Boolean", "output", "discrete", "y > 0", None, initial="calculated", depends_on=("u",)),
    V("echo", 15, "String", "output", "discrete", "label and resources", None, initial="calculated",
      depends_on=()),
]
