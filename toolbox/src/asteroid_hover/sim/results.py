"""Closed-loop results: time histories, summary figures of merit, atomic writers.

The in-process simulator and the co-simulation produce the same
:class:`SimulationResult`, and write the same CSV columns and JSON keys, so that
their output folders compare file by file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.components import INPUT_NAMES, attitude_error
from ..core.controllers import HoveringController
from ..core.dynamics import STATE_NAMES, casimir_residual
from ..io import atomic_write_text, write_json

__all__ = ["SimulationResult", "write_outputs"]


@dataclass
class SimulationResult:
    """Time histories of one closed-loop run.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    z : ndarray, shape (n, 18)
        States.
    u : ndarray, shape (n, 6)
        Control [T, F] applied at (from) each sample time.
    controller : HoveringController
        Defines z_e and the modified energy F_C used for the monitored signals.
    status : str
        "ok", or "incomplete" / "failed" / "interrupted" (Ctrl-C) with ``message`` saying why.
    stats : dict
        Effort integrals and run statistics: ``torque_impulse_Nms`` (integral of |T| dt),
        ``force_impulse_Ns`` (integral of |F| dt), ``peak_torque_Nm``, ``peak_force_N``,
        ``wall_s``, ``steps``, ``rhs_evaluations``, ...
    """

    t: np.ndarray
    z: np.ndarray
    u: np.ndarray
    controller: HoveringController
    scenario: str = ""
    t_end: float = math.nan
    status: str = "ok"
    message: str = ""
    stats: dict[str, Any] = field(default_factory=dict)

    # ---------------------------------------------------------------- signals
    @property
    def energy_error(self) -> np.ndarray:
        """F_C(z) - F_C(z_e) [J] (eq 36)."""
        return self.controller.energy_error(self.z)

    @property
    def hamiltonian(self) -> np.ndarray:
        return self.controller.model.hamiltonian(self.z)

    @property
    def casimir_drift(self) -> np.ndarray:
        return casimir_residual(self.z)

    @property
    def position_error(self) -> np.ndarray:
        """|R - R_e| [m]."""
        return np.linalg.norm(self.z[:, 12:15] - self.controller.equilibrium.z_e[12:15], axis=1)

    @property
    def attitude_error_deg(self) -> np.ndarray:
        return np.rad2deg(attitude_error(self.z, self.controller.equilibrium.z_e))

    # ---------------------------------------------------------------- summary
    def summary(self) -> dict[str, Any]:
        """Figures of merit (the JSON summary; the co-simulation writes the same keys)."""
        pos, att, E = self.position_error, self.attitude_error_deg, self.energy_error
        m = self.controller.model.m
        s = {
            "scenario": self.scenario,
            "status": self.status,
            "message": self.message,
            "t_end": float(self.t[-1]),
            "t_end_requested": float(self.t_end),
            "initial_position_error_m": float(pos[0]),
            "initial_attitude_error_deg": float(att[0]),
            "final_position_error_m": float(pos[-1]),
            "final_attitude_error_deg": float(att[-1]),
            "max_position_error_m": float(pos.max()),
            "max_attitude_error_deg": float(att.max()),
            "initial_energy_error_J": float(E[0]),
            "final_energy_error_J": float(E[-1]),
            "max_relative_energy_change": float(np.max(np.abs(E - E[0])) / max(abs(E[0]), 1e-300)),
            "energy_non_increasing": bool(np.all(np.diff(E) <= 1e-9 * max(abs(E[0]), 1e-300))),
            "max_casimir_drift": float(self.casimir_drift.max()),
            "peak_torque_Nm": float(self.stats.get("peak_torque_Nm", np.linalg.norm(self.u[:, :3], axis=1).max())),
            "peak_force_N": float(self.stats.get("peak_force_N", np.linalg.norm(self.u[:, 3:], axis=1).max())),
            "torque_impulse_Nms": float(self.stats.get("torque_impulse_Nms", math.nan)),
            "delta_v_m_s": float(self.stats.get("force_impulse_Ns", math.nan)) / m,
            "time_to_1m_0.1deg_s": _settling_time(self.t, pos, att),
            "wall_s": float(self.stats.get("wall_s", math.nan)),
        }
        s.update({k: v for k, v in self.stats.items() if k not in s and not k.startswith("_")})
        return s

    # ---------------------------------------------------------------- writers
    def columns(self) -> dict[str, np.ndarray]:
        """The CSV columns: time, state and control (FMU names), monitored signals."""
        cols: dict[str, np.ndarray] = {"time": self.t}
        cols.update({n: self.z[:, i] for i, n in enumerate(STATE_NAMES)})
        cols.update({n: self.u[:, i] for i, n in enumerate(INPUT_NAMES)})
        cols.update({"H": self.hamiltonian, "energy_error": self.energy_error,
                     "casimir_residual": self.casimir_drift, "position_error": self.position_error,
                     "attitude_error_deg": self.attitude_error_deg})
        return cols

    def to_csv(self) -> str:
        cols = self.columns()
        header = ",".join(f'"{n}"' for n in cols)
        data = np.column_stack(list(cols.values()))
        lines = [header] + [",".join(f"{v:.17g}" for v in row) for row in data]
        return "\n".join(lines) + "\n"

    def write(self, out_dir: str | Path, figures: bool = True) -> dict[str, Path]:
        """Write ``timeseries.csv``, ``summary.json`` and (optionally) PNG figures, each atomically."""
        return write_outputs(self, out_dir, figures)


def _settling_time(t: np.ndarray, pos: np.ndarray, att: np.ndarray) -> float | None:
    """First time after which |R - R_e| < 1 m and the attitude error < 0.1 deg for good."""
    bad = np.flatnonzero((pos >= 1.0) | (att >= 0.1))
    if bad.size == 0:
        return float(t[0])
    if bad[-1] == t.size - 1:
        return None
    return float(t[bad[-1] + 1])


def write_outputs(result: SimulationResult, out_dir: str | Path, figures: bool = True) -> dict[str, Path]:
    out = Path(out_dir)
    paths = {
        "csv": atomic_write_text(out / "timeseries.csv", result.to_csv()),
        "json": write_json(out / "summary.json", result.summary()),
    }
    if figures:
        from .plots import plot_result

        paths.update(plot_result(result, out))
    return paths
