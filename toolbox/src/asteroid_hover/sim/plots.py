"""Figures of a closed-loop run, laid out like the paper's Figs 3-25.

``states.png``  Pi, alpha, beta, gamma, P, R (Figs 3-8, 9-14, 17-22)
``control.png`` control torque and force (Figs 15-16, 24-25)
``energy.png``  F_C - F_C(z_e) (Fig 23), and its change since t = 0 relative to its start
``errors.png``  |R - R_e| and the attitude error on log scales (not in the paper)

:func:`plot_overview` puts the position and attitude errors of several scenarios on
one page (the paper's story: uncontrolled drifts, shaping librates, dissipation converges).

The figures are :class:`matplotlib.figure.Figure` objects drawn without pyplot, so
importing this module selects no backend and touches no global state.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Mapping

import numpy as np
from matplotlib.figure import Figure

from ..io import atomic_path

if TYPE_CHECKING:
    from .results import SimulationResult

__all__ = ["plot_result", "plot_overview", "save_figure", "run_title"]

_BLOCKS = (("Pi", 0, "N m s"), ("alpha", 3, "-"), ("beta", 6, "-"), ("gamma", 9, "-"),
           ("P", 15, "kg m/s"), ("R", 12, "m"))


def save_figure(fig: Figure, path: Path) -> Path:
    """Save a figure atomically (whole file or none)."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    return path


def run_title(scenario: str, behaviour: str, t_end: float, status: str) -> str:
    """``"full: converges over 2e+05 s"`` (the behaviour), plus the integration status when it is not ok."""
    title = f"{scenario}: {behaviour} over {t_end:.3g} s"
    return title if status == "ok" else f"{title} (integration {status})"


def plot_result(result: "SimulationResult", out_dir: str | Path, names: Mapping[str, str]) -> dict[str, Path]:
    """Write the four figures of a run into ``out_dir``; returns their paths.

    ``names`` gives each figure's file name by its key ("fig_states", "fig_control", "fig_energy",
    "fig_errors"): :data:`~asteroid_hover.sim.results.FIGURES`, which the run's outputs list.
    """
    out = Path(out_dir)
    t = result.t
    s = result.summary()
    title = run_title(result.scenario, s["behaviour"], s["t_end"], result.status)
    paths = {}

    fig = Figure(figsize=(13, 6.5), layout="constrained")
    axes = fig.subplots(2, 3, sharex=True)
    for ax, (name, i0, unit) in zip(axes.flat, _BLOCKS):
        for k in range(3):
            ax.plot(t, result.z[:, i0 + k], label=f"{name}[{k + 1}]")
        ax.set_title(name)
        ax.set_ylabel(unit)
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(f"State, {title}")
    paths["fig_states"] = save_figure(fig, out / names["fig_states"])

    fig = Figure(figsize=(12, 4), layout="constrained")
    for ax, (name, i0, unit) in zip(fig.subplots(1, 2), (("T", 0, "N m"), ("F", 3, "N"))):
        for k in range(3):
            ax.plot(t, result.u[:, i0 + k], label=f"{name}[{k + 1}]")
        ax.set_title(f"control {'torque' if name == 'T' else 'force'} {name}")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(unit)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Control, {title}")
    paths["fig_control"] = save_figure(fig, out / names["fig_control"])

    # F_C - F_C(z_e) itself (Fig 23) and its change since t = 0 relative to its start: a
    # conserved F_C is a flat line at 0 there (no offset axis such as 1e-12 + 2.454).
    E = result.energy_error
    fig = Figure(figsize=(12, 4), layout="constrained")
    ax_abs, ax_rel = fig.subplots(1, 2)
    ax_abs.plot(t, E)
    ax_abs.set_ylabel("F_C - F_C(z_e) [J]")
    ax_abs.set_title("modified energy above z_e (eq 36)")
    ax_rel.plot(t, (E - E[0]) / max(abs(E[0]), 1e-300))
    ax_rel.set_ylabel("(F_C(t) - F_C(0)) / |F_C(0) - F_C(z_e)| [-]")
    ax_rel.set_title("its change since t = 0, relative")
    for ax in (ax_abs, ax_rel):
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    fig.suptitle(f"Modified energy, {title}")
    paths["fig_energy"] = save_figure(fig, out / names["fig_energy"])

    fig = Figure(figsize=(12, 4), layout="constrained")
    for ax, y, label in zip(fig.subplots(1, 2), (result.position_error, result.attitude_error_deg),
                            ("|R - R_e| [m]", "attitude error [deg]")):
        ax.semilogy(t, np.maximum(y, 1e-300))
        ax.set_xlabel("t [s]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    fig.suptitle(f"Distance to z_e, {title}")
    paths["fig_errors"] = save_figure(fig, out / names["fig_errors"])
    return paths


def plot_overview(series: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray, str]], path: str | Path,
                  title: str = "Position and attitude error of each scenario") -> Path:
    """One page with every scenario's |R - R_e| and attitude error on log scales.

    Parameters
    ----------
    series : mapping
        Scenario name -> (t [s], |R - R_e| [m], attitude error [deg], the run's title or
        behaviour as the legend label).
    path : path
        The PNG to write.
    """
    fig = Figure(figsize=(13, 4.8), layout="constrained")
    ax_pos, ax_att = fig.subplots(1, 2, sharex=True)
    for name, (t, pos, att, label) in series.items():
        ax_pos.semilogy(t, np.maximum(pos, 1e-300), label=label or name)
        ax_att.semilogy(t, np.maximum(att, 1e-300), label=label or name)
    ax_pos.set_ylabel("|R - R_e| [m]")
    ax_att.set_ylabel("attitude error [deg]")
    for ax in (ax_pos, ax_att):
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3, which="both")
    ax_pos.legend(fontsize=8, loc="best")
    fig.suptitle(title)
    return save_figure(fig, Path(path))
