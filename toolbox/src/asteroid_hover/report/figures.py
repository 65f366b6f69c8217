"""The report's figures: the pole maps and the sampled-data rates, as PNG bytes.

Drawn from the numbers of :class:`~.data.ReportData` (nothing is computed here but the axes).
"""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FixedLocator, NullLocator

from ..analysis.linear import ALL_CASES
from ..analysis.sampled import DEFAULT_HORIZON, FAITHFUL_TOLERANCE
from .data import ReportData

__all__ = ["pole_map", "sampled_figure"]


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


_CASE_COLORS = {"uncontrolled": "#c0392b", "shaping": "#2b5797", "full": "#7d3c98",
                "damping": "#1e8449", "lqr": "#d68910", "robust": "#17a589"}


def _symlog_ticks(lin: float, lim: float, every: int = 1, upper: bool = False) -> tuple[list[float], list[str]]:
    """Major ticks at 0 and +-10^k (every ``every`` decades) up to the limit, plain labels."""
    top = int(round(math.log10(lim)))
    ks = [k for k in range(int(round(math.log10(lin))), top + 1) if (top - k) % every == 0]
    pos = [10.0**k for k in ks]
    neg = [] if upper else [-p for p in reversed(pos)]
    ticks = neg + [0.0] + pos
    labels = ([] if upper else [f"-1e{k}" for k in reversed(ks)]) + ["0"] + [f"1e{k}" for k in ks]
    return ticks, labels


def _symlog_axis(ax: Any, which: str, lin: float, lim: float, every: int = 1, upper: bool = False) -> None:
    ticks, labels = _symlog_ticks(lin, lim, every, upper)
    axis = ax.xaxis if which == "x" else ax.yaxis
    (ax.set_xscale if which == "x" else ax.set_yscale)("symlog", linthresh=lin)
    (ax.set_xlim if which == "x" else ax.set_ylim)(-(lin if upper else lim), lim)
    axis.set_major_locator(FixedLocator(ticks))
    axis.set_minor_locator(NullLocator())
    axis.set_ticklabels(labels)


def pole_map(d: ReportData) -> bytes:
    """The pole tables' poles (each conjugate pair once, :func:`~.data._pole_rows`) on symlog axes."""
    cases = d.cases
    fig = Figure(figsize=(14.5, 6.6), layout="constrained")
    axes = fig.subplots(2, 4)
    axes.flat[-1].set_axis_off()
    lin = 1e-5
    allpoles = np.concatenate([cases[c].eigenvalues_reduced for c in ALL_CASES])
    lim = 10 ** math.ceil(math.log10(max(np.max(np.abs(allpoles)), 1e-12)))
    for ax, name in zip(axes.flat, list(ALL_CASES) + ["all"]):
        names = ALL_CASES if name == "all" else (name,)
        for n in names:
            ev = np.array([r.pole for r in d.poles[n]])
            ax.scatter(ev.real, np.abs(ev.imag), s=28 if name != "all" else 18, marker="x",
                       color=_CASE_COLORS[n], label=n, linewidths=1.4)
        ax.axvline(0.0, color="#888", lw=0.8)
        ax.axhline(0.0, color="#888", lw=0.8)
        ax.axvspan(0, lim, color="#c0392b", alpha=0.05)
        _symlog_axis(ax, "x", lin, lim, every=2)
        _symlog_axis(ax, "y", lin, lim, upper=True)
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=7)
        if name == "all":
            ax.set_title("all cases", fontsize=10)
            ax.legend(fontsize=7, loc="upper right")  # Re s > 0, high Im s: empty for a stabilised loop
        else:
            c = cases[name]
            ax.set_title(f"{name}: {c.linear_verdict}", fontsize=10, color=_CASE_COLORS[name])
        ax.set_xlabel("Re s [1/s] (symlog)", fontsize=8)
        ax.set_ylabel("Im s [rad/s] (symlog)", fontsize=8)
    fig.suptitle("Closed-loop poles of the reduced (12-state; robust: 20 with its observers) linearisation at z_e "
                 "(upper half plane; the spectrum is conjugate-symmetric)", fontsize=12)
    return _png(fig)


def sampled_figure(curves: dict[str, np.ndarray], w: float, damping_rate: float, shaping: str) -> bytes:
    """The sampled-data figure from :func:`~.data._sampled_curves` (w: fastest shaping frequency; shaping:
    what the shaping case is, in words)."""
    fig = Figure(figsize=(11.5, 4.4), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    hs, g_z, g_p = curves["h"], curves["shaping_zoh_growth"], curves["shaping_pc_growth"]
    ax1.loglog(hs, np.where(g_z > 0, g_z, np.nan), "-", color="#c0392b", lw=2, label="ZOH: max growth rate")
    ax1.loglog(hs, w**2 * hs / 4, ":", color="#555", lw=1.2, label=r"$\omega^2 h/4$, $\omega$ = %.4f rad/s" % w)
    d_p = curves["shaping_pc_damping"]
    d_p = np.where(d_p * hs > 1e-14, d_p, np.nan)  # below ~50 ulp per step: round-off
    ax1.loglog(hs, d_p, "--", color="#2b5797", lw=2,
               label="predictor-corrector: numerical damping (|rate|, the rate is negative)")
    ax1.loglog(hs, np.where(g_p > 1e-12 / hs, g_p, np.nan), "-", color="#2b5797", lw=2,
               label="predictor-corrector: max growth rate")
    thr = FAITHFUL_TOLERANCE / DEFAULT_HORIZON
    ax1.axhline(thr, color="#888", lw=0.8, ls="-.")
    ax1.text(hs[0], thr * 1.3, f"{FAITHFUL_TOLERANCE:g} / {DEFAULT_HORIZON:.0e} s", fontsize=7, color="#666")
    ax1.set_xlabel("communication step h [s]")
    ax1.set_ylabel("rate [1/s]")
    ax1.set_title(f"potential shaping ({shaping.split(':')[0]}): rate added by sampling", fontsize=10)
    ax1.grid(True, which="both", alpha=0.25)
    ax1.legend(fontsize=7.5, loc="upper left")
    for scheme, key, color in (("zoh", "damping_zoh_growth", "#c0392b"),
                               ("predictor-corrector", "damping_pc_growth", "#2b5797")):
        ax2.semilogx(hs, curves[key], "-", color=color, lw=2, label=f"{scheme}")
    ax2.axhline(damping_rate, color="#1e8449", ls=":", lw=1.2, label="continuous time")
    ax2.axhline(0.0, color="#888", lw=0.8)
    top = max(1e-6, float(np.nanmax(np.abs(curves["damping_pc_growth"]))), abs(damping_rate))
    _symlog_axis(ax2, "y", 1e-6, 10 ** math.ceil(math.log10(top)))
    ax2.set_xlabel("communication step h [s]")
    ax2.set_ylabel(r"max ln|$\lambda$|/h [1/s] (symlog)")
    ax2.set_title("damping law (configured D_w, D_v): slowest mode of the sampled loop", fontsize=10)
    ax2.grid(True, which="both", alpha=0.25)
    ax2.legend(fontsize=7.5, loc="upper left")
    return _png(fig)
