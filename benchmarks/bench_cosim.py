"""Co-simulation benchmark and the measured sampling effect, in one run.

Part 1, cost (the paper's full-control scenario, predictor-corrector, h = 1 s,
2e4 s unless ``--t-end``):

* wall time through the two FMUs (fmpy) against the in-process components, both
  driven by the same master :func:`asteroid_hover.coupling.run_coupled` with the same
  scheme: the FMI overhead ratio (the runs agree bit for bit, checked);
* steps per second (communication steps) for both;
* per-step overhead of the master itself: ``run_coupled`` with trivial stub
  components, per scheme, in microseconds;
* share of the wall time spent inside the plant's integrator (in-process: the
  ``PlantComponent.do_step`` calls, i.e. DOP853; FMU: the ``fmi2DoStep`` calls of
  the plant, i.e. DOP853 plus the pythonfmu bridge).

The two long runs alternate ``--reps`` times and the fastest of each is kept;
times are the CPU time of the process (``time.process_time``), robust on a
shared machine, with the wall time next to them.

Part 2, the sampling effect (potential shaping only: undamped, F_C conserved in
continuous time).  The plant starts on the fastest closed-loop mode of the
linearisation (about 0.0327 rad/s) at a small amplitude
(linear regime); the
growth rate sigma of the mode amplitude is fitted from F_C - F_C(z_e) ~ e^{2 sigma t}
for h in {0.5, 1, 2, 5, 10} s and the zoh-gauss-seidel, zoh-jacobi and
predictor-corrector couplings (in-process components, the same master as the
FMUs: part 1 shows they are identical), next to the rate of the same mode in
the discrete-time linearisation (:mod:`asteroid_hover.analysis.linear`).
Also the relative change of
F_C over 2000 s from the paper's initial state (eq 67).  Writes the table as
JSON and the figure ``docs/figures/cosim_sampling.png``.

Run from the repository root::

    .venv/bin/python benchmarks/bench_cosim.py [--t-end 2e4] [--reps 2] [--fmu-dir build/fmus] [--quick]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from asteroid_hover.cli.cosim import ensure_fmus
from asteroid_hover.core.components import ControllerComponent, PlantComponent
from asteroid_hover.core.controllers import make_controller
from asteroid_hover.coupling import run_coupled
from asteroid_hover.cosim.run import CONTROLLER_FMU, PLANT_FMU
from asteroid_hover.core.dynamics import Model
from asteroid_hover.core.equilibrium import find_equilibrium
from asteroid_hover.core.fmu_parameters import controller_values, plant_values
from asteroid_hover.core.setup import Setup
from asteroid_hover.cosim.components import FMUController, FMUPlant
from asteroid_hover.analysis.linear import LinearAnalysis
from asteroid_hover.analysis.reduced import REDUCED_SCALE
from asteroid_hover.analysis.sampled import scheme_rates
from asteroid_hover.analysis.spectra import scaled_eigenvalues
from asteroid_hover.core.params import load_config
from asteroid_hover.core.scenarios import initial_state

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "models" / "paper.toml"
STEPS = (0.5, 1.0, 2.0, 5.0, 10.0)
SCHEMES = ("zoh-gauss-seidel", "zoh-jacobi", "predictor-corrector")
RTOL = 1e-11


# ----------------------------------------------------------------------------- timing helpers
class Timed:
    """Wraps a component's ``do_step`` with a stopwatch."""

    def __init__(self, comp):
        self.comp, self.name, self.elapsed, self.calls = comp, comp.name, 0.0, 0

    def __getattr__(self, item):
        return getattr(self.comp, item)

    def do_step(self, t, h):
        t0 = time.process_time()
        self.comp.do_step(t, h)
        self.elapsed += time.process_time() - t0
        self.calls += 1


class StubPlant:
    name = "stub plant"

    def __init__(self):
        self.z = np.ones(18)

    def set_inputs(self, u):
        pass

    def do_step(self, t, h):
        pass

    def read_outputs(self):
        return self.z

    def get_state(self):
        return None

    def set_state(self, s):
        pass


class StubController:
    name = "stub controller"

    def __init__(self):
        self.u = np.zeros(6)

    def set_inputs(self, z):
        pass

    def read_outputs(self, t):
        return self.u

    def do_step(self, t, h):
        pass


def run_fmu(fmu_dir, config, t_end, h, coupling, law="paper"):
    with FMUPlant(fmu_dir / PLANT_FMU, plant_values(Setup.from_config(config), rtol=RTOL)) as plant, \
            FMUController(fmu_dir / CONTROLLER_FMU, controller_values(config, law)) as ctrl:
        timed = Timed(plant)
        t0, c0 = time.perf_counter(), time.process_time()
        run = run_coupled(timed, ctrl, t_end, h, coupling, record_every=20, progress=False)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        calls = plant.calls + ctrl.calls
    return run, wall, cpu, timed.elapsed, calls


def in_process(config, law, z0=None, rtol=RTOL):
    model = Model(config.asteroid, config.spacecraft)
    eq = find_equilibrium(config, model)
    ctrl = make_controller(config, law=law, model=model, equilibrium=eq)
    z0 = initial_state(config, eq) if z0 is None else z0
    return PlantComponent(model, z0, eq, rtol=rtol), ControllerComponent(ctrl), ctrl, eq


def run_in_process(config, t_end, h, coupling, law="paper"):
    plant, comp, _, _ = in_process(config, law)
    timed = Timed(plant)
    t0, c0 = time.perf_counter(), time.process_time()
    run = run_coupled(timed, comp, t_end, h, coupling, record_every=20, progress=False)
    return run, time.perf_counter() - t0, time.process_time() - c0, timed.elapsed


def master_overhead(n=20000, reps=5):
    out = {}
    for coupling in SCHEMES:
        best = np.inf
        for _ in range(reps):
            t0 = time.process_time()
            run_coupled(StubPlant(), StubController(), float(n), 1.0, coupling, record_every=20, progress=False)
            best = min(best, time.process_time() - t0)
        out[coupling] = best / n * 1e6
    return out


# ----------------------------------------------------------------------------- sampling effect
def fastest_mode_state(la: LinearAnalysis, amplitude: float = 1e-2) -> tuple[np.ndarray, float]:
    """z_e plus the real part of the fastest closed-loop mode (shaping case).

    The mode is mostly attitude (the R x W_RR dR torque); its largest scaled component
    (units 1e2 N m s, 1 rad, 1e3 m, 1e3 kg m/s) is set to ``amplitude``: a linear regime.
    """
    c = la.case("shaping")
    D = REDUCED_SCALE
    As = c.A_reduced * D[None, :] / D[:, None]
    w, v = np.linalg.eig(As)
    k = int(np.argmax(np.abs(w.imag)))
    vs = v[:, k] * np.exp(-1j * np.angle(v[np.argmax(np.abs(v[:, k])), k]))  # largest entry real
    xi = amplitude * (vs.real / np.max(np.abs(vs.real))) * D  # physical [dPi, theta, dR, dP]
    z = la.z_e.copy()
    rot = Rotation.from_rotvec(-xi[3:6])  # d b = b_e x theta: rotation of the triad by -theta
    for blk in (slice(3, 6), slice(6, 9), slice(9, 12)):
        z[blk] = rot.apply(la.z_e[blk])
    z[0:3] += xi[0:3]
    z[12:15] += xi[6:9]
    z[15:18] += xi[9:12]
    return z, float(abs(w[k].imag))


def linear_mode_rate(la: LinearAnalysis, scheme: str, h: float) -> float:
    """Growth rate ln|lambda|/h of the fastest continuous mode in the sampled linearisation."""
    c = la.case("shaping")
    s = scaled_eigenvalues(c.A_reduced, REDUCED_SCALE)
    fast = s[np.argmax(np.abs(s.imag))]
    lam = scheme_rates(c.A_reduced, la.Ar, la.Br, c.K_reduced, h, scheme)["discrete"]
    nearest = lam[np.argmin(np.abs(lam - np.exp(fast * h)))]
    return float(np.log(np.abs(nearest)) / h)


def simulated_mode_rate(config, z0, scheme, h, t_end):
    plant, comp, ctrl, _ = in_process(config, "none", z0=z0)
    every = max(1, int(round(10.0 / h)))
    run = run_coupled(plant, comp, t_end, h, scheme, record_every=every, progress=False)
    E = ctrl.energy_error(run.z)
    if run.status != "ok" or np.any(E <= 0):
        return float("nan"), run
    slope = np.polyfit(run.t, np.log(E), 1)[0]
    return float(slope / 2.0), run


def paper_ic_drift(config, scheme, h, t_end=2000.0):
    plant, comp, ctrl, _ = in_process(config, "none")
    run = run_coupled(plant, comp, t_end, h, scheme, record_every=max(1, int(round(10.0 / h))), progress=False)
    E = ctrl.energy_error(run.z)
    return float((E[-1] - E[0]) / E[0])


def figure(rows, omega, path: Path) -> Path:
    from matplotlib.figure import Figure

    from asteroid_hover.sim.plots import save_figure

    fig = Figure(figsize=(7.5, 4.8), layout="constrained")
    ax = fig.subplots()
    colours = {"zoh-gauss-seidel": "tab:red", "zoh-jacobi": "tab:orange", "predictor-corrector": "tab:blue"}
    hh = np.geomspace(0.3, 15, 60)
    for scheme in SCHEMES:
        r = [x for x in rows if x["scheme"] == scheme]
        h = np.array([x["step"] for x in r])
        lin = np.abs([x["linear_rate"] for x in r])
        sim = np.abs([x["simulated_rate"] for x in r])
        sign = "" if scheme != "predictor-corrector" else " (damping, |rate|)"
        ax.loglog(h, lin, "-", color=colours[scheme], label=f"{scheme}: linearisation{sign}")
        ax.loglog(h, sim, "o", color=colours[scheme], mfc="none", ms=8, label=f"{scheme}: simulation")
    ax.loglog(hh, omega ** 2 * hh / 4, ":", color="grey", label=r"$\omega^2 h/4$")
    ax.set_xlabel("communication step h [s]")
    ax.set_ylabel("growth rate of the fastest mode [1/s]")
    ax.set_title(f"Sampling effect on the undamped shaping loop (fastest mode {omega:.4f} rad/s)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7.5, loc="lower right")
    return save_figure(fig, path)


# ----------------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=2e4, help="horizon of the cost runs [s]")
    ap.add_argument("--step", type=float, default=1.0)
    ap.add_argument("--reps", type=int, default=2, help="alternating repetitions of the cost runs")
    ap.add_argument("--fmu-dir", type=Path, default=ROOT / "build" / "fmus")
    ap.add_argument("--json", type=Path, default=ROOT / "build" / "bench" / "cosim.json")
    ap.add_argument("--figure", type=Path, default=ROOT / "docs" / "figures" / "cosim_sampling.png")
    ap.add_argument("--quick", action="store_true", help="short horizons (smoke test)")
    args = ap.parse_args(argv)
    if args.quick:
        args.t_end, args.reps = 500.0, 1
    config = load_config(PAPER)
    ensure_fmus(args.fmu_dir)
    h, T = args.step, args.t_end
    results: dict = {"t_end_s": T, "step_s": h, "coupling": "predictor-corrector"}

    # ---- part 1: cost
    fmu_best = ip_best = None
    for _ in range(args.reps):
        f = run_fmu(args.fmu_dir, config, T, h, "predictor-corrector")
        i = run_in_process(config, T, h, "predictor-corrector")
        fmu_best = f if fmu_best is None or f[2] < fmu_best[2] else fmu_best
        ip_best = i if ip_best is None or i[2] < ip_best[2] else ip_best
    (frun, fwall, fcpu, fstep, fcalls), (irun, iwall, icpu, istep) = fmu_best, ip_best
    same = bool(np.array_equal(frun.z, irun.z))
    n = frun.stats["steps"]
    over = master_overhead(reps=3 if args.quick else 5)
    results.update(
        identical_trajectories=same, communication_steps=n, plant_steps=frun.stats["plant_steps"],
        wall_fmu_s=fwall, wall_in_process_s=iwall, cpu_fmu_s=fcpu, cpu_in_process_s=icpu,
        fmi_overhead_ratio=fcpu / icpu, fmi_overhead_ratio_wall=fwall / iwall,
        steps_per_s_fmu=n / fcpu, steps_per_s_in_process=n / icpu,
        us_per_step_fmu=fcpu / n * 1e6, us_per_step_in_process=icpu / n * 1e6,
        integrator_share_in_process=istep / icpu, plant_dostep_share_fmu=fstep / fcpu,
        fmi_calls=fcalls, fmi_calls_per_step=fcalls / n, master_overhead_us=over,
        final_position_error_m=float(np.linalg.norm(frun.z[-1, 12:15] - find_equilibrium(config).z_e[12:15])))
    print(f"Full-control scenario, predictor-corrector, h = {h:g} s, {T:g} s ({n} communication steps, "
          f"{frun.stats['plant_steps']} plant steps), best of {args.reps}:")
    print("  (CPU time of this process; wall time in brackets: the machine may be shared)")
    print(f"  FMUs (fmpy)          {fcpu:8.2f} s [{fwall:.2f}]  {n / fcpu:7.0f} steps/s  {fcpu / n * 1e6:7.0f} us/step"
          f"  ({fcalls / n:.1f} FMI calls/step)")
    print(f"  in-process           {icpu:8.2f} s [{iwall:.2f}]  {n / icpu:7.0f} steps/s  {icpu / n * 1e6:7.0f} us/step")
    print(f"  FMI overhead ratio   {fcpu / icpu:8.3f} [{fwall / iwall:.3f}]  (trajectories identical: {same})")
    print(f"  integrator share     in-process {istep / icpu:.1%} (PlantComponent.do_step), "
          f"FMU {fstep / fcpu:.1%} (plant fmi2DoStep)")
    print("  master overhead      " + ", ".join(f"{k} {v:.1f} us/step" for k, v in over.items())
          + " (stub components)")

    # ---- part 2: sampling effect
    la = LinearAnalysis(config)
    z_mode, omega = fastest_mode_state(la)
    rows = []
    steps = (1.0, 5.0) if args.quick else STEPS
    t0 = time.perf_counter()
    for scheme in SCHEMES:
        for hs in steps:
            lin = linear_mode_rate(la, scheme, hs)
            if scheme == "predictor-corrector":
                horizon = 2e3 if args.quick else 2e4
            else:  # amplitude growth e^2 at most: stay linear
                horizon = min(2e4, max(50 * hs, 2.0 / abs(lin)))
                if args.quick:
                    horizon = min(horizon, 2e3)
            sim, _ = simulated_mode_rate(config, z_mode, scheme, hs, horizon)
            drift = paper_ic_drift(config, scheme, hs, 400.0 if args.quick else 2000.0)
            rows.append(dict(scheme=scheme, step=hs, linear_rate=lin, simulated_rate=sim,
                             relative_difference=(sim - lin) / abs(lin), horizon_s=horizon,
                             paper_ic_energy_change_2000s=drift))
    results["sampling"] = {"fastest_mode_rad_s": omega, "omega2_h_over_4_at_1s": omega ** 2 / 4,
                           "rows": rows, "wall_s": time.perf_counter() - t0}
    print(f"\nSampling effect, potential shaping only, fastest mode {omega:.5f} rad/s "
          f"(omega^2 h/4 = {omega ** 2 / 4:.3e} h):")
    print(f"  {'scheme':<20} {'h [s]':>6} {'linear [1/s]':>13} {'simulated [1/s]':>16} {'rel. diff':>10} "
          f"{'e-fold [s]':>11} {'dF_C/F_C, paper IC, 2000 s':>27}")
    for r in rows:
        ef = 1.0 / r["linear_rate"] if r["linear_rate"] > 0 else float("inf")
        print(f"  {r['scheme']:<20} {r['step']:>6g} {r['linear_rate']:>13.3e} {r['simulated_rate']:>16.3e} "
              f"{r['relative_difference']:>10.2%} {ef:>11.3g} {r['paper_ic_energy_change_2000s']:>27.3e}")
    fig = figure(rows, omega, args.figure)
    print(f"\nfigure: {fig}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    from asteroid_hover.sim.results import atomic_write_text

    atomic_write_text(args.json, json.dumps(results, indent=2, default=float) + "\n")
    print(f"json:   {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
