"""A pinned virtual environment per foreign master (cofmupy, Ecos), made on first use, and runs in it.

A master whose PyPI package would change the project's environment (cofmupy pins an older
fmpy) or that we keep apart anyway (Ecos) lives in ``build/<name>-venv`` with exactly one
pinned requirement. The venv's stamp file records that requirement: a changed pin makes
:meth:`PinnedVenv.ensure` rebuild the venv instead of using the old install. A lock file beside
the venv keeps two processes from building it at once.

The adapter runs a runner script there as a subprocess: :func:`run_runner` copies the runner
beside the job (run from its own folder, ``import cofmupy`` must not find our adapter module of
the same name) and runs it isolated (``-I``, no ``PYTHONPATH`` / ``LD_PRELOAD`` of ours).
"""
from __future__ import annotations

import fcntl
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

__all__ = ["PinnedVenv", "clean_env", "run_runner"]


def clean_env() -> dict[str, str]:
    """This process's environment without what would make the venv's Python load our packages."""
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "LD_PRELOAD")}


@dataclass(frozen=True)
class PinnedVenv:
    """A venv at ``path`` holding ``requirement`` (``"name==version"``).

    ``first_use`` says in the log line how long the first install takes (measured here).
    """

    path: Path
    requirement: str
    first_use: str = ""

    @property
    def python(self) -> Path:
        """The venv's interpreter (it may not exist yet: see :meth:`ensure`)."""
        return self.path / "bin" / "python"

    @property
    def stamp(self) -> Path:
        """Written last by :meth:`ensure`, holding the requirement it installed."""
        return self.path / ".installed"

    def ready(self) -> bool:
        """The venv exists and its stamp names this requirement."""
        return (self.python.is_file() and self.stamp.is_file()
                and self.stamp.read_text().strip() == self.requirement)

    def ensure(self, log: Callable[[str], object] = print) -> Path:
        """The venv's Python, (re)creating the venv (``pip install <requirement>``) unless ready.

        Raises
        ------
        RuntimeError
            If the venv cannot be made (no network to PyPI, ...), with the failed command and
            pip's last lines.
        """
        if self.ready():
            return self.python
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path.parent / f"{self.path.name}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not self.ready():  # another process may have made it while we waited
                self._create(log)
        return self.python

    def _create(self, log: Callable[[str], object]) -> None:
        when = f" ({self.first_use})" if self.first_use else ""
        log(f"creating {self.path} with {self.requirement}{when} ...")
        base = getattr(sys, "_base_executable", sys.executable)
        for cmd in ([base, "-m", "venv", "--clear", str(self.path)],
                    [str(self.python), "-m", "pip", "install", "-q", self.requirement]):
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
            if p.returncode != 0:
                tail = " | ".join((p.stdout + p.stderr).strip().splitlines()[-3:])
                raise RuntimeError(f"{' '.join(cmd[:4])} failed (exit {p.returncode}): {tail}")
        self.stamp.write_text(self.requirement + "\n")


def run_runner(python: Path, runner: Path, job: Path, workdir: Path) -> subprocess.CompletedProcess:
    """Run ``python -I <copy of runner in workdir> <job>`` from ``workdir`` with :func:`clean_env`
    (text output captured)."""
    copy = workdir / runner.name
    shutil.copyfile(runner, copy)
    return subprocess.run([str(python), "-I", str(copy), str(job)], capture_output=True, text=True,
                          env=clean_env(), cwd=str(workdir))
