"""Closed-loop results: time histories, summary figures of merit, atomic writers.

The in-process simulator and the co-simulation produce the same
:class:`SimulationResult`, and write the same CSV columns and JSON keys, so that
their output folders compare file by file.  :func:`run_folder` holds a run's output folder
for the run: checked and locked before it starts, the previous run's files removed, so a
run that is killed leaves nothing of another run to be read as its own.
"""

from __future__ import annotations

import math
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from ..core.components import INPUT_NAMES, attitude_error
from ..core.controllers import HoveringController
from ..core.dynamics import STATE_NAMES, casimir_residual
from ..core.effort import effort_magnitudes
from ..core.params import ParameterError
from ..io import FolderBusy, atomic_write_text, folder_lock, output_problem, write_json

__all__ = ["BEHAVIOURS", "ARRIVED_POSITION_M", "ARRIVED_ATTITUDE_DEG", "FAR_POSITION_M", "FAR_ATTITUDE_DEG",
           "SETTLED_FRACTION", "behaviour", "SimulationResult", "write_outputs", "FIGURES", "RUN_OUTPUTS", "run_folder"]

#: The figures of a run (:func:`~asteroid_hover.sim.plots.plot_result`), by their key in the paths.
FIGURES = {"fig_states": "states.png", "fig_control": "control.png", "fig_energy": "energy.png",
           "fig_errors": "errors.png"}
#: Everything a run writes into its folder, the summary first.
RUN_OUTPUTS = ("summary.json", "timeseries.csv", *FIGURES.values())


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
    x : ndarray, shape (n, n_states), or None
        The controller's internal states at the sample times (the robust law's
        observer and disturbance observers, :data:`~asteroid_hover.core.controllers.ROBUST_STATE_NAMES`),
        None for a static law or when the runner does not record them.
    cause : str or None
        Why a failed run's integration stopped (:attr:`~asteroid_hover.core.integrator.IntegrationError.kind`:
        "collapse", "budget", "non-finite"), None when it did not fail there.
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
    x: np.ndarray | None = None
    cause: str | None = None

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
        torque, force = effort_magnitudes(self.u.T)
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
            "peak_torque_Nm": float(self.stats.get("peak_torque_Nm", torque.max())),
            "peak_force_N": float(self.stats.get("peak_force_N", force.max())),
            "torque_impulse_Nms": float(self.stats.get("torque_impulse_Nms", math.nan)),
            "delta_v_m_s": float(self.stats.get("force_impulse_Ns", math.nan)) / m,
            "time_to_1m_0.1deg_s": _settling_time(self.t, pos, att),
            "wall_s": float(self.stats.get("wall_s", math.nan)),
        }
        s.update({k: v for k, v in self.stats.items() if k not in s and not k.startswith("_")})
        s["behaviour"] = behaviour(s)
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
        """The columns as CSV; each header names its unit, ``"time [s]"``, ``"R[1] [m]"``."""
        cols = self.columns()
        header = ",".join(f'"{n} [{_unit(n)}]"' for n in cols)
        data = np.column_stack(list(cols.values()))
        lines = [header] + [",".join(f"{v:.17g}" for v in row) for row in data]
        return "\n".join(lines) + "\n"

    def write(self, out_dir: str | Path, figures: bool = True) -> dict[str, Path]:
        """Write ``timeseries.csv``, ``summary.json`` and (optionally) PNG figures, each atomically."""
        return write_outputs(self, out_dir, figures)


#: Units of the CSV columns, by the name's block (the part before "[").
_UNITS = {"time": "s", "Pi": "N m s", "alpha": "1", "beta": "1", "gamma": "1", "R": "m", "P": "kg m/s",
          "T": "N m", "F": "N", "H": "J", "energy_error": "J", "casimir_residual": "1", "position_error": "m",
          "attitude_error_deg": "deg"}


def _unit(name: str) -> str:
    return _UNITS[name.split("[")[0]]


#: Behaviours of a run (:func:`behaviour`), judged on the horizon it ran.
BEHAVIOURS = ("diverges", "diverging", "converges", "converging", "bounded", "incomplete")
#: Arrival tolerances: "time to 1 m / 0.1 deg" (:func:`_settling_time`), and the smallest error
#: :func:`behaviour` calls growing.
ARRIVED_POSITION_M, ARRIVED_ATTITUDE_DEG = 1.0, 0.1
#: Errors :func:`behaviour` calls far (diverges): beyond 10x the initial one and beyond these.
FAR_POSITION_M, FAR_ATTITUDE_DEG = 1000.0, 90.0
#: A settled error ends below this fraction of its largest value (converges; also for F_C - F_C(z_e)
#: against its start).
SETTLED_FRACTION = 0.01


def behaviour(summary: dict[str, Any]) -> str:
    """What the run did over its horizon (``summary["t_end"]``), judged on position AND attitude.

    With e0, e1, e_max the initial, final and largest error (|R - R_e| [m] and the attitude
    error [deg]) and E the energy error F_C - F_C(z_e), in this order:

    ``incomplete``: the run stopped early (its status is not ``ok``);
    ``diverges``: |R - R_e| beyond max(10 e0, 1 km) or the attitude error beyond max(10 e0, 90 deg);
    ``diverging``: either error ends at its largest (e1 >= 0.9 e_max) and 20 % above its start or
    its arrival tolerance (1 m, 0.1 deg), whichever is larger (an unstable run on a short horizon);
    ``converges``: both errors end below 1 % of their largest value and |E| below 1 % of its start;
    ``converging``: not yet, but F_C never increased, lost at least 10 %, and each error ends below
    its start or settled (a dissipative law on a short horizon);
    ``bounded``: none of these (a libration that keeps its energy).
    The thresholds are documented in docs/simulation.md.
    """
    if summary["status"] != "ok":
        return "incomplete"
    errors = [(summary["initial_position_error_m"], summary["final_position_error_m"],
               summary["max_position_error_m"], ARRIVED_POSITION_M, FAR_POSITION_M),
              (summary["initial_attitude_error_deg"], summary["final_attitude_error_deg"],
               summary["max_attitude_error_deg"], ARRIVED_ATTITUDE_DEG, FAR_ATTITUDE_DEG)]
    if any(e_max > max(10.0 * e0, far) for e0, _, e_max, _, far in errors):
        return "diverges"
    if any(e1 >= 0.9 * e_max and e1 > 1.2 * max(e0, arrived) for e0, e1, e_max, arrived, _ in errors):
        return "diverging"
    settled = [e1 <= SETTLED_FRACTION * e_max for _, e1, e_max, _, _ in errors]
    E0, E1 = abs(summary["initial_energy_error_J"]), abs(summary["final_energy_error_J"])
    if all(settled) and E1 < SETTLED_FRACTION * E0:
        return "converges"
    if (summary["energy_non_increasing"] and E1 <= 0.9 * E0
            and all(ok or e1 < e0 for ok, (e0, e1, *_) in zip(settled, errors))):
        return "converging"
    return "bounded"


def _settling_time(t: np.ndarray, pos: np.ndarray, att: np.ndarray) -> float | None:
    """First time after which |R - R_e| < 1 m and the attitude error < 0.1 deg for good."""
    bad = np.flatnonzero((pos >= ARRIVED_POSITION_M) | (att >= ARRIVED_ATTITUDE_DEG))
    if bad.size == 0:
        return float(t[0])
    if bad[-1] == t.size - 1:
        return None
    return float(t[bad[-1] + 1])


@contextmanager
def run_folder(out: str | Path, option: str = "--out") -> Iterator[Path]:
    """The output folder of one run, held for the run (``with run_folder(out): ...``).

    Checked first (ParameterError naming ``option``: a file, a name too long, a folder that
    cannot be written), then locked (ParameterError naming the run that holds it), then the
    previous run's :data:`RUN_OUTPUTS` are removed, the summary first.
    """
    out = Path(out)
    problem = output_problem(out)
    if problem is not None:
        raise ParameterError(f"{option} {out}: {problem}")
    with ExitStack() as stack:
        try:
            stack.enter_context(folder_lock(out))
        except FolderBusy as exc:
            raise ParameterError(f"{option} {exc}; wait for it to finish or use another {option}") from None
        for name in RUN_OUTPUTS:
            (out / name).unlink(missing_ok=True)
        yield out


def write_outputs(result: SimulationResult, out_dir: str | Path, figures: bool = True) -> dict[str, Path]:
    out = Path(out_dir)
    paths = {
        "csv": atomic_write_text(out / "timeseries.csv", result.to_csv()),
        "json": write_json(out / "summary.json", result.summary()),
    }
    if figures:
        from .plots import plot_result  # matplotlib: only when figures are asked for

        paths.update(plot_result(result, out, FIGURES))
    return paths
