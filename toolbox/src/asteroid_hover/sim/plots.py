"""Figures of a closed-loop run, laid out like the paper's Figs 3-25.

``states.png``  Pi, alpha, beta, gamma, P, R (Figs 3-8, 9-14, 17-22)
``control.png`` control torque and force (Figs 15-16, 24-25)
``energy.png``  F_C - F_C(z_e) (Fig 23)
``errors.png``  |R - R_e| and the attitude error on log scales (not in the paper)
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..io import atomic_path  # noqa: E402

if TYPE_CHECKING:
    from .results import SimulationResult

__all__ = ["plot_result", "save_figure"]

_BLOCKS = (("Pi", 0, "N m s"), ("alpha", 3, "-"), ("beta", 6, "-"), ("gamma", 9, "-"),
           ("P", 15, "kg m/s"), ("R", 12, "m"))


def save_figure(fig: plt.Figure, path: Path) -> Path:
    """Save a figure atomically (whole file or none) and close it."""
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
    finally:
        plt.close(fig)
    return path


def plot_result(result: "SimulationResult", out_dir: str | Path) -> dict[str, Path]:
    """Write the four figures of a run into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    t = result.t
    title = f"{result.scenario} ({result.status})"
    paths = {}

    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True, constrained_layout=True)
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
    paths["fig_states"] = save_figure(fig, out / "states.png")

    fig, axes = plt.subplots(1, 2, figsize=(12, 4), constrained_layout=True)
    for ax, (name, i0, unit) in zip(axes, (("T", 0, "N m"), ("F", 3, "N"))):
        for k in range(3):
            ax.plot(t, result.u[:, i0 + k], label=f"{name}[{k + 1}]")
        ax.set_title(f"control {'torque' if name == 'T' else 'force'} {name}")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(unit)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Control, {title}")
    paths["fig_control"] = save_figure(fig, out / "control.png")

    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    ax.plot(t, result.energy_error)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("F_C - F_C(z_e) [J]")
    ax.set_title(f"Modified energy, {title}")
    ax.grid(alpha=0.3)
    paths["fig_energy"] = save_figure(fig, out / "energy.png")

    fig, axes = plt.subplots(1, 2, figsize=(12, 4), constrained_layout=True)
    for ax, y, label in zip(axes, (result.position_error, result.attitude_error_deg),
                            ("|R - R_e| [m]", "attitude error [deg]")):
        ax.semilogy(t, np.maximum(y, 1e-300))
        ax.set_xlabel("t [s]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    fig.suptitle(f"Distance to z_e, {title}")
    paths["fig_errors"] = save_figure(fig, out / "errors.png")
    return paths
