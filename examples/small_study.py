"""A small design study: Monte Carlo of the damping law with and without an asteroid-model error.

    python examples/small_study.py [--n 40] [--out build/studies/example-mc]

Runs n dispersed closed loops (insertion errors: 10 m, 2 deg, 1e-5 rad/s, 1e-3 m/s per
axis) twice: once with the asteroid known exactly and once with 2 % errors in mu, C20,
C22 and omega_T (the controller keeps the nominal model); the spacecraft is known
exactly and the controller reads its state without noise (the study's other
dispersions, which ``asteroid-hover monte-carlo`` applies by default), through the vectorised
ensembles on local processes; writes ``table.csv``/``table.parquet``, the figures and
``summary.json`` per run, and prints the success rates with their Wilson 95 %
intervals.  About 15 s with the defaults; the full study is ``asteroid-hover monte-carlo``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from asteroid_hover import PAPER_CONFIG
from asteroid_hover.studies.montecarlo import Dispersion, MonteCarloSpec, run_monte_carlo


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40, help="runs per setting (default: 40)")
    ap.add_argument("--out", type=Path, default=Path("build/studies/example-mc"), help="output folder")
    args = ap.parse_args(argv)

    for label, model_error in (("exact asteroid", 0.0), ("2 % model error", 0.02)):
        dispersion = Dispersion(mu=model_error, c20=model_error, c22=model_error, omega=model_error,
                                mass=0.0, inertia=0.0)
        spec = MonteCarloSpec(n=args.n, laws=("damping",), dispersion=dispersion, noise=None)
        summary = run_monte_carlo(PAPER_CONFIG, spec, args.out / label.split()[0], progress=False)
        law = summary["laws"]["damping"]
        lo, hi = law["wilson95"]
        print(f"  {label:<16} success {law['successes']:>3} of {law['cases']} "
              f"({100 * law['success_rate']:.0f} %, Wilson 95 % [{100 * lo:.0f}, {100 * hi:.0f}] %)")
    print("written under", args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
