"""Actuator saturation in the Monte Carlo: how often and how long |T| and |F| saturate per law,
what the limits cost, and whether the robust law's observers wind up while they bind.

The Monte Carlo's ensembles keep what its success test needs (errors at the output times,
peaks, integrals); a saturation figure needs the *commanded* control, before the limits,
and, for the robust law, its internal states along the run.  This study traces chosen
samples of a Monte Carlo one case at a time, with the Monte Carlo's own dispersions, sensor
model and noise (:func:`~.montecarlo.draw_sample`, :func:`~.montecarlo.dispersed`,
:class:`~asteroid_hover.core.sensing.Sensors`), recording the state y = [z, int |T|, int |F|, x]
at every controller sample t_k (the noise is held over (t_k, t_k+1]).  The compiled loop
(:func:`asteroid_hover.compiled.loop.run_cases`, every landing recorded) integrates it; where
it stops (its step budget: a stiff stretch of the paper's law; a non-finite trial step) or without a
C compiler, the Python loop goes on, each sample interval alone by the core's
:class:`~asteroid_hover.core.integrator.DOP853` on
:func:`~asteroid_hover.core.effort.closed_loop_with_effort`, then by ``solve_ivp``'s LSODA once
stiff.  At each t_k the reading over (t_k, t_k+1] gives the applied and the commanded control.
Each case runs twice on the same noise, with the spec's actuator limits and without them, so
the limits' effect on success and convergence time is measured case by case.

Saturated at t_k: the commanded |T| (or |F|) exceeds the limit; the time saturated counts
each saturated sample's interval (resolution: the controller sample, 50 s by default).

Windup.  The robust law's disturbance estimates d_hat = p + L y obey d_hat' = L (d - d_hat)
with d what the nominal model misses of the true (Pi', P') under the *applied* control
(docs/control_laws.md section 6.2), and its omega_T observer does not see the control at
all.  :func:`observer_errors` gives omega_hat / omega_T - 1 and |d_hat - d| (d from the plant's
true eq 9 and the noise-free readings) along a trace; a windup would show as larger errors
after a saturated stretch than the unlimited run's at the same times.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.integrate import solve_ivp

from ..compiled.engine import resolve_engine, resolve_method
from ..compiled.loop import Grid, RunOptions, run_cases
from ..core.components import attitude_error
from ..core.effort import augmented_scale, closed_loop_with_effort, effort_magnitudes
from ..core.integrator import DOP853, IntegrationError
from ..core.params import config_from_dict
from ..core.sensing import Sensors
from ..core.setup import Setup
from ..io import write_json, write_table
from ..sim.ensemble import output_grid
from .batch import Study, StudySpecError, per_case, run_study
from .design import default_out, load_base
from .montecarlo import (Dispersion, MonteCarloSpec, Noise, dispersed, draw_sample, judge, min_step, noise_key,
                         nominal_controller, resolved, step_budget, summary_stats, wilson_interval)

__all__ = ["trace_case", "observer_errors", "saturation_metrics", "saturation_study", "run_saturation",
           "summarise_saturation", "plot_saturation", "RECORD_STEP"]

#: Recording step without noise [s] (with noise: the controller's sample step).
RECORD_STEP = 50.0


def trace_case(setup: Setup, spec: Mapping[str, Any], law: str, sample: int, limited: bool = True,
               engine: str | None = None) -> dict:
    """One Monte Carlo sample of ``law`` traced at every controller sample time.

    Parameters
    ----------
    setup : Setup
        The nominal setup (the controller's model and z_e).
    spec : mapping
        :meth:`MonteCarloSpec.as_dict` of the Monte Carlo.
    law : str
    sample : int
        The sample index i (its dispersions and noise are the Monte Carlo's sample i).
    limited : bool
        Apply the spec's actuator limits (False: unlimited actuators, the same noise).
    engine : {"compiled", "python"}, optional
        Who integrates (None: compiled when available, :func:`~asteroid_hover.compiled.engine.resolve_engine`).

    Returns
    -------
    dict
        ``t`` (n,), ``z`` (n, 18), ``x`` (n, n_states), ``seen`` (what the sensors read over
        (t_k, t_k+1]), ``u`` applied and ``u_cmd`` commanded there (n, 6), ``limits`` (|T|, |F|),
        ``plant`` (the dispersed Model), ``sensors``, ``exact`` (the noise-free sensors),
        ``controller`` and ``method`` (e.g. "compiled dop853/rosenbrock", "python+LSODA").
    """
    lim = {} if limited else {"max_torque": math.inf, "max_force": math.inf}
    ctrl, z_nom = nominal_controller(setup, {**spec, **lim}, law)
    draws = draw_sample(Dispersion(**spec["dispersion"]), spec["seed"], sample)
    plant, z0 = dispersed(setup.config, setup.model, z_nom, draws)
    noise = None if spec["noise"] is None else Noise(**spec["noise"])
    t = output_grid(spec["horizon_s"], noise.sample_step_s if noise is not None else RECORD_STEP)
    key = np.array([noise_key(spec["seed"], sample)], dtype=np.uint64)
    sensors = Sensors(setup.model, [plant], key, None if noise is None else noise.sigma, t)
    Y, method = _integrate(ctrl, plant, z0, sensors, t, spec, engine)
    # the readings over (t_k, t_k+1]: at mid-interval (the last row: over the last interval)
    mid = np.r_[0.5 * (t[:-1] + t[1:]), 0.5 * (t[-2] + t[-1])]
    seen = sensors(mid, np.zeros(t.size, dtype=np.int64), Y[:, :18])
    X = Y[:, 20:]
    free = replace(ctrl, max_torque=math.inf, max_force=math.inf)
    return {"t": t, "z": Y[:, :18], "x": X, "seen": seen, "u": ctrl.control(t, seen, X),
            "u_cmd": free.control(t, seen, X), "limits": (ctrl.max_torque, ctrl.max_force), "plant": plant,
            "sensors": sensors, "exact": Sensors(setup.model, [plant], key, None, None), "controller": ctrl,
            "method": method}


def _integrate(ctrl, plant, z0: np.ndarray, sensors: Sensors, t: np.ndarray, spec: Mapping[str, Any],
               engine: str | None) -> tuple[np.ndarray, str]:
    """y = [z, int |T| dt, int |F| dt, x] at the times t: the compiled loop (per case, recording every
    landing) and, from where it stops (its step budget: a stiff stretch; a non-finite trial step), the
    Python loop."""
    atol = spec["rtol"] * augmented_scale(ctrl)
    if resolve_engine(engine, ctrl) == "compiled":
        compiled = {**spec, "engine": "compiled"}
        runs = run_cases(ctrl, [plant], z0[None, :], Grid.of(t), sensors=sensors,
                         options=RunOptions(rtol=spec["rtol"], atol=atol,
                                            method=resolve_method(spec.get("method"), "compiled"),
                                            min_step=min_step(compiled),
                                            total_steps=step_budget(compiled) + 3 * t.size))
        Y, n = runs.Y[0], int(runs.n_recorded[0])
        if runs.code[0] == 0:
            return Y, f"compiled {runs.methods_used(0)}"
        # a stiff stretch (budget, collapse) or a non-finite trial step (the compiled DOP853 stops there
        # instead of rejecting it: the unlimited paper's law near the horizon) goes on from the last landing
        if n == 0 or runs.status(0) not in ("budget", "collapse", "non-finite"):
            raise IntegrationError(f"compiled loop: {runs.message[0]}")
        return _python_loop(ctrl, plant, sensors, t, Y, n - 1, spec["rtol"], atol,
                            f"compiled {runs.methods_used(0)}+python")
    Y = np.full((t.size, 20 + ctrl.n_states), np.nan)
    Y[0] = np.r_[z0, 0.0, 0.0, ctrl.initial_state(sensors(np.array([0.5 * t[1]]), np.zeros(1, dtype=np.int64),
                                                          z0[None, :])[0])]
    return _python_loop(ctrl, plant, sensors, t, Y, 0, spec["rtol"], atol, "python")


def _python_loop(ctrl, plant, sensors: Sensors, t: np.ndarray, Y: np.ndarray, k0: int, rtol: float,
                 atol: np.ndarray, method: str) -> tuple[np.ndarray, str]:
    """Rows k0 + 1 ... of Y, each controller sample interval alone (its noise held) by the core's
    DOP853, or LSODA from the first interval DOP853 cannot finish within its budget (stiff)."""
    case, mid = np.zeros(1, dtype=np.int64), np.zeros(1)

    def measure(_t: float, z: np.ndarray) -> np.ndarray:
        return sensors(mid, case, z[None, :])[0]

    rhs = closed_loop_with_effort(plant, ctrl, measure)
    ode = DOP853(rhs, rtol=rtol, atol=atol, min_step=1e-3, max_steps=2_000)
    stiff = False
    for k in range(k0, t.size - 1):
        mid[0] = 0.5 * (t[k] + t[k + 1])  # reads sample k
        if not stiff:
            try:
                Y[k + 1] = ode.integrate(t[k], Y[k], t[k + 1])
                continue
            except IntegrationError:
                stiff = True
        r = solve_ivp(rhs, (t[k], t[k + 1]), Y[k], method="LSODA", rtol=rtol, atol=atol)
        if not r.success:
            raise IntegrationError(f"LSODA failed at t = {t[k]:g} s: {r.message}")
        Y[k + 1] = r.y[:, -1]
    return Y, method + ("+LSODA" if stiff else "")


def _episodes(flag: np.ndarray, t: np.ndarray) -> dict[str, float]:
    """Time and episodes of a saturation flag held over each sample interval (t_k, t_k+1]; the
    fraction of the second half of the run (the steady state: what the noise saturates)."""
    dt = np.diff(t)
    on = flag[:-1]
    starts = np.flatnonzero(on & ~np.r_[False, on[:-1]])
    ends = np.flatnonzero(on & ~np.r_[on[1:], False])
    late = t[:-1] >= 0.5 * t[-1]
    return {"time_s": float(np.sum(dt[on])), "fraction": float(np.sum(dt[on]) / (t[-1] - t[0])),
            "late_fraction": float(np.sum(dt[on & late]) / np.sum(dt[late])), "episodes": int(starts.size),
            "first_duration_s": float(t[ends[0] + 1] - t[starts[0]]) if starts.size else 0.0,
            "first_end_s": float(t[ends[0] + 1]) if ends.size else 0.0,
            "last_end_s": float(t[ends[-1] + 1]) if ends.size else 0.0}


def observer_errors(trace: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """The robust law's estimate errors along a trace: omega_hat / omega_T - 1, and |d_hat - d|
    for the torque [N m] and the force [N], d being what the nominal model misses of the true
    (Pi', P') under the applied control (read as the sensors hand Pi and P over)."""
    ctrl, plant, sensors = trace["controller"], trace["plant"], trace["exact"]
    z, x, u, seen = trace["z"], trace["x"], trace["u"], trace["seen"]
    exact = sensors(trace["t"], np.zeros(len(z), dtype=np.int64), z)  # the noise-free readings
    f_true = plant.vector_field(z, u)
    f_true[:, 0:3] *= sensors.inertia_ratio[0]  # d/dt of the readings I_nom Omega, m_nom V
    f_true[:, 15:18] *= sensors.mass_ratio[0]
    miss = f_true - ctrl.model.vector_field(exact, u)
    d_T, d_F = ctrl._disturbance(list(seen.T), list(x.T))
    return {"omega": x[:, 1] / plant.omega - 1.0,
            "torque": np.linalg.norm(np.array(d_T).T - miss[:, 0:3], axis=1),
            "force": np.linalg.norm(np.array(d_F).T - miss[:, 15:18], axis=1)}


def saturation_metrics(trace: Mapping[str, Any], spec: Mapping[str, Any]) -> dict[str, Any]:
    """Success, convergence time, saturation episodes and times of a trace (flat dict)."""
    t, z = trace["t"], trace["z"]
    z_e = trace["controller"].equilibrium.z_e
    pos = np.linalg.norm(z[:, 12:15] - z_e[12:15], axis=1)
    att = np.rad2deg(attitude_error(z, z_e))
    every = int(round(spec["output_step_s"] / (t[1] - t[0])))  # judged on the Monte Carlo's output grid
    success, conv = judge(t[::every], pos[::every], att[::every], spec)
    torque, force = effort_magnitudes(trace["u_cmd"].T)
    out: dict[str, Any] = {"success": success, "convergence_time_s": conv, "method": trace["method"],
                           "peak_command_torque_Nm": float(torque.max()), "peak_command_force_N": float(force.max())}
    for name, mag, limit in (("torque", torque, trace["limits"][0]), ("force", force, trace["limits"][1])):
        for key, value in _episodes(mag > limit * (1 + 1e-12), t).items():
            out[f"{name}_saturated_{key}"] = value
    return out


def _chunk(params_list: Sequence[dict], context: dict) -> list[dict]:
    """Batch runner: each case traced with and without the limits."""
    setup = Setup.from_config(config_from_dict(context["base"]))
    return per_case(lambda p, c: _one(setup, c["spec"], p), params_list, context)


def _one(setup: Setup, spec: Mapping[str, Any], p: Mapping[str, Any]) -> dict:
    limited = trace_case(setup, spec, p["law"], p["sample"], limited=True, engine=spec["engine"])
    free = trace_case(setup, spec, p["law"], p["sample"], limited=False, engine=spec["engine"])
    out = saturation_metrics(limited, spec)
    ref = saturation_metrics(free, spec)
    out.update({"unlimited_success": ref["success"], "unlimited_convergence_time_s": ref["convergence_time_s"]})
    if limited["controller"].n_states:
        # the estimate errors when the first (transient) torque saturation ends, and their largest
        # value after it, with and without the limits: a windup shows as a limited error larger
        k = int(np.searchsorted(limited["t"], out["torque_saturated_first_end_s"]))
        for name, a, b in zip(("omega", "torque", "force"), observer_errors(limited).values(),
                              observer_errors(free).values()):
            out[f"{name}_estimate_error_after_transient"] = float(abs(a[k]))
            out[f"{name}_estimate_error_after_transient_unlimited"] = float(abs(b[k]))
            out[f"{name}_estimate_error_max_after"] = float(np.max(np.abs(a[k:])))
            out[f"{name}_estimate_error_max_after_unlimited"] = float(np.max(np.abs(b[k:])))
    return out


def saturation_study(base: Mapping[str, Any], spec: MonteCarloSpec, samples: Sequence[int]) -> Study:
    """The traces as a batch study: one case per (law, sample), one case a task."""
    if spec.noise is not None and spec.output_step_s % spec.noise.sample_step_s:
        raise StudySpecError("saturation: the output step must be a multiple of the sample step")
    cases = [{"law": law, "sample": int(i)} for law in spec.laws for i in samples]
    # the Monte Carlo's fingerprint (N and the laws left out: more samples or another law reuse the folder)
    return Study("saturation", _chunk, cases, context={**spec.context(base), "study": "saturation"}, chunk_size=1)


def summarise_saturation(table, spec: MonteCarloSpec) -> dict[str, Any]:
    """Per law: the fraction of cases saturating |T| and |F| (Wilson 95 %), the times saturated,
    success and convergence time with and without the limits, the robust law's estimate errors."""
    out: dict[str, Any] = {}
    for law in spec.laws:
        sub = table[(table["law"] == law) & (table["status"] == "ok")]
        n = int(len(sub))
        entry: dict[str, Any] = {"cases": n, "errors": int(((table["law"] == law) & (table["status"] != "ok")).sum())}
        for name in ("torque", "force"):
            k = int((sub[f"{name}_saturated_episodes"] > 0).sum()) if n else 0
            entry[f"{name}_saturating_cases"] = k
            entry[f"{name}_saturating_wilson95"] = list(wilson_interval(k, n))
            for key in ("time_s", "fraction", "late_fraction", "episodes", "first_duration_s", "first_end_s",
                        "last_end_s"):
                entry[f"{name}_saturated_{key}"] = summary_stats(sub[f"{name}_saturated_{key}"]) if n else {"n": 0}
        for tag in ("", "unlimited_"):
            k = int(sub[f"{tag}success"].astype(bool).sum()) if n else 0
            entry[f"{tag}successes"] = k
            entry[f"{tag}convergence_time_s"] = summary_stats(sub[f"{tag}convergence_time_s"]) if n else {"n": 0}
        for col in [c for c in sub.columns if "estimate_error" in c]:
            entry[col] = summary_stats(sub[col])
        out[law] = entry
    return out


def run_saturation(base_path: str | Path, spec: MonteCarloSpec, samples: Sequence[int],
                   out_dir: str | Path | None = None, *, figures: bool = True, **run_kwargs: Any) -> dict[str, Any]:
    """Trace ``samples`` of the Monte Carlo ``spec`` per law; write ``table.csv``, ``summary.json``
    and ``saturation.png``."""
    base = load_base(base_path)
    spec = resolved(spec)
    study = saturation_study(base, spec, samples)
    out = Path(out_dir) if out_dir is not None else default_out("saturation")
    run = run_study(study, out, **run_kwargs)
    paths = {"table": str(write_table(out / "table.csv", run.table))}
    per_law = summarise_saturation(run.table, spec)
    if figures:
        paths.update(plot_saturation(run.table, spec, out, base))
    summary = {"study": "saturation", "config": str(base_path), "spec": spec.as_dict(), "engine": spec.engine,
               "samples": [int(i) for i in samples], "laws": per_law, "run": run.stats, "files": paths}
    paths["summary"] = str(write_json(out / "summary.json", summary))
    return summary


def plot_saturation(table, spec: MonteCarloSpec, out: Path, base: Mapping[str, Any]) -> dict[str, str]:
    """``saturation.png``: the fraction of time |T| saturates per law; one robust case with and
    without the limits: the commanded and applied |T| over the transient, and the disturbance
    estimates' errors (running RMS over 20 samples) over the run."""
    from matplotlib.figure import Figure

    from ..sim.plots import save_figure

    colors = {"paper": "#d62728", "damping": "#1f77b4", "none": "#7f7f7f", "robust": "#17a589"}
    fig = Figure(figsize=(17, 4.8), layout="constrained")
    ax = fig.subplots(1, 3)
    ok = table[table["status"] == "ok"]
    bins = np.linspace(0.0, 1.0, 41)
    for law in spec.laws:
        sub = ok[ok["law"] == law]
        if len(sub):
            ax[0].hist(sub["torque_saturated_fraction"], bins=bins, alpha=0.55, color=colors[law],
                       label=f"{law} ({len(sub)} cases)")
    ax[0].set_xlabel(f"fraction of the run with the commanded |T| above {spec.max_torque:g} N m")
    ax[0].set_ylabel("cases")
    ax[0].legend(fontsize=8)
    if "robust" in spec.laws and len(ok[ok["law"] == "robust"]):
        setup = Setup.from_config(config_from_dict(base))
        sample = int(ok[ok["law"] == "robust"]["sample"].iloc[0])
        for limited, ls in ((True, "-"), (False, "--")):
            tr = trace_case(setup, spec.as_dict(), "robust", sample, limited=limited, engine=spec.engine)
            tag = "limited" if limited else "unlimited"
            first = tr["t"] <= 3e3
            ax[1].plot(tr["t"][first], effort_magnitudes(tr["u_cmd"][first].T)[0], ls, color="#17a589", lw=1,
                       label=f"|T| commanded, {tag}")
            if limited:
                ax[1].plot(tr["t"][first], effort_magnitudes(tr["u"][first].T)[0], color="k", lw=1,
                           label="|T| applied, limited")
            err = observer_errors(tr)
            for name, c in (("torque", "#17a589"), ("force", "#8e44ad")):
                rms = np.sqrt(np.convolve(err[name] ** 2, np.full(20, 1 / 20), mode="same"))
                ax[2].plot(tr["t"] / 1e3, rms, ls, color=c, lw=1,
                           label=f"{'|d_T hat - d_T| [N m]' if name == 'torque' else '|d_F hat - d_F| [N]'}, {tag}")
        ax[1].axhline(spec.max_torque, color="k", ls=":", lw=1, label="limit")
        ax[1].set_xlabel("t [s]")
        ax[1].set_ylabel("|T| [N m]")
        ax[1].set_title(f"robust law, sample {sample}: the transient")
        ax[2].set_xlabel("t [ks]")
        ax[2].set_ylabel("estimate error (running RMS, 20 samples)")
        ax[2].set_title("disturbance estimates with and without the limits")
        for a in ax[1:]:
            a.set_yscale("log")
            a.grid(alpha=0.3, which="both")
            a.legend(fontsize=8)
    fig.suptitle("Actuator saturation: how long |T| binds, and the robust law's estimates under it")
    return {"saturation": str(save_figure(fig, out / "saturation.png"))}
