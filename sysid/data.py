"""Identification data: a typed container with validation and npz storage.

An :class:`IdData` holds one experiment on the testbed: inputs
``U = [Vf, Vr, Vl, Vb]`` (N x 4, volts, deviations from the motor bias) and
outputs ``Y = [pitch, roll, yaw]`` (N x 3, degrees), sampled every ``Ts``
seconds, plus free-form JSON metadata (seed, region, plant parameters, ...).

Validation lists *all* problems (like ``fmpy.validation``) and
:meth:`IdData.validate` raises one :class:`IdDataError` naming every channel
and sample index that is wrong.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "INPUT_NAMES",
    "OUTPUT_NAMES",
    "TS",
    "IdData",
    "IdDataError",
    "min_samples",
]

#: Names of the input channels, in column order of ``IdData.u``.
INPUT_NAMES: tuple[str, ...] = ("Vf", "Vr", "Vl", "Vb")
#: Names of the output channels, in column order of ``IdData.y``.
OUTPUT_NAMES: tuple[str, ...] = ("pitch", "roll", "yaw")
#: Sample period of the testbed controllers [s].
TS: float = 0.1


class IdDataError(ValueError):
    """Identification data unusable for the requested model (lists all problems)."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("invalid identification data:\n  - " + "\n  - ".join(self.problems))


def min_samples(ny: int, nu: int, nk: int, n_params_per_output: int | None = None) -> int:
    """Smallest record length for an ARX fit of orders (ny, nu, nk).

    The first usable sample is ``t0 = max(ny, nk + nu - 1)``; the least-squares
    problem per output has ``1 + 3 ny + 4 nu`` unknowns (offset, A rows, B rows)
    and needs strictly more equations than unknowns for a residual covariance.
    """
    if n_params_per_output is None:
        n_params_per_output = 1 + len(OUTPUT_NAMES) * ny + len(INPUT_NAMES) * nu
    t0 = max(ny, nk + nu - 1)
    return t0 + n_params_per_output + 1


@dataclass
class IdData:
    """One identification experiment.

    Attributes
    ----------
    u : ndarray, shape (N, 4)
        Inputs ``[Vf, Vr, Vl, Vb]`` [V].
    y : ndarray, shape (N, 3)
        Outputs ``[pitch, roll, yaw]`` [deg].
    Ts : float
        Sample period [s].
    metadata : dict
        JSON-serialisable description (seed, region, plant parameters, ...).
    """

    u: np.ndarray
    y: np.ndarray
    Ts: float = TS
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.u = np.atleast_2d(np.asarray(self.u, dtype=float))
        self.y = np.atleast_2d(np.asarray(self.y, dtype=float))
        self.Ts = float(self.Ts)
        shape_problems = self._shape_problems()
        if shape_problems:
            raise IdDataError(shape_problems)

    # ------------------------------------------------------------------ basics
    @property
    def N(self) -> int:
        """Number of samples."""
        return self.u.shape[0]

    @property
    def time(self) -> np.ndarray:
        """Sample times ``k * Ts`` (computed, never accumulated)."""
        return np.arange(self.N) * self.Ts

    def __len__(self) -> int:
        return self.N

    def segment(self, start: int, stop: int | None = None) -> "IdData":
        """Samples ``start:stop`` as a new IdData (metadata copied, range noted)."""
        meta = dict(self.metadata)
        stop_ = self.N if stop is None else stop
        meta["segment"] = [int(start), int(stop_ if stop_ >= 0 else self.N + stop_)]
        return IdData(self.u[start:stop].copy(), self.y[start:stop].copy(), self.Ts, meta)

    def split(self, n_identify: int) -> tuple["IdData", "IdData"]:
        """First ``n_identify`` samples (identification) and the rest (test).

        The paper identifies on the first 800 samples and tests on the last 600.
        """
        return self.segment(0, n_identify), self.segment(n_identify)

    # -------------------------------------------------------------- validation
    def _shape_problems(self) -> list[str]:
        p: list[str] = []
        if self.u.ndim != 2 or self.u.shape[1] != len(INPUT_NAMES):
            p.append(f"u must have shape (N, {len(INPUT_NAMES)}), got {self.u.shape}")
        if self.y.ndim != 2 or self.y.shape[1] != len(OUTPUT_NAMES):
            p.append(f"y must have shape (N, {len(OUTPUT_NAMES)}), got {self.y.shape}")
        if not p and self.u.shape[0] != self.y.shape[0]:
            p.append(f"u has {self.u.shape[0]} samples but y has {self.y.shape[0]}")
        if not (np.isfinite(self.Ts) and self.Ts > 0):
            p.append(f"Ts must be a positive finite number, got {self.Ts}")
        return p

    def problems(self, ny: int = 1, nu: int = 1, nk: int = 1,
                 n_min: int | None = None, rtol_constant: float = 1e-12) -> list[str]:
        """All problems that make the data unusable for orders (ny, nu, nk).

        Parameters
        ----------
        ny, nu, nk : int
            Model orders the data is meant for.
        n_min : int, optional
            Required record length; default :func:`min_samples` (ny, nu, nk).
        rtol_constant : float
            A channel whose peak-to-peak range is at most ``rtol_constant *
            max(1, |mean|)`` counts as constant (no excitation).

        Returns
        -------
        list of str
            Empty when the data is usable.
        """
        p = self._shape_problems()
        if p:
            return p
        for name, arr, names in (("u", self.u, INPUT_NAMES), ("y", self.y, OUTPUT_NAMES)):
            bad = ~np.isfinite(arr)
            for j, ch in enumerate(names):
                idx = np.flatnonzero(bad[:, j])
                if idx.size:
                    shown = ", ".join(str(int(i)) for i in idx[:5])
                    more = f" (and {idx.size - 5} more)" if idx.size > 5 else ""
                    p.append(f"{name}[:, {j}] ({ch}) has non-finite values at sample "
                             f"{shown}{more}")
        need = min_samples(ny, nu, nk) if n_min is None else n_min
        if self.N < need:
            p.append(f"too short: {self.N} samples, orders ny={ny}, nu={nu}, nk={nk} "
                     f"need at least {need}")
        for name, arr, names in (("u", self.u, INPUT_NAMES), ("y", self.y, OUTPUT_NAMES)):
            for j, ch in enumerate(names):
                col = arr[:, j]
                col = col[np.isfinite(col)]
                if col.size == 0:
                    continue
                if np.ptp(col) <= rtol_constant * max(1.0, abs(float(np.mean(col)))):
                    p.append(f"{name}[:, {j}] ({ch}) is constant ({col[0]:g}): no excitation")
        return p

    def validate(self, ny: int = 1, nu: int = 1, nk: int = 1, n_min: int | None = None) -> None:
        """Raise :class:`IdDataError` listing every problem, or return None."""
        p = self.problems(ny, nu, nk, n_min=n_min)
        if p:
            raise IdDataError(p)

    # ----------------------------------------------------------------- storage
    def save(self, path: str | Path) -> Path:
        """Write to ``path`` (``.npz``): arrays plus metadata as a JSON string."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        np.savez(path, u=self.u, y=self.y, Ts=np.array(self.Ts),
                 metadata=np.array(json.dumps(self.metadata, sort_keys=True)),
                 input_names=np.array(INPUT_NAMES), output_names=np.array(OUTPUT_NAMES))
        return path

    @classmethod
    def load(cls, path: str | Path) -> "IdData":
        """Read a file written by :meth:`save`."""
        with np.load(Path(path), allow_pickle=False) as z:
            return cls(u=z["u"], y=z["y"], Ts=float(z["Ts"]),
                       metadata=json.loads(str(z["metadata"])))
