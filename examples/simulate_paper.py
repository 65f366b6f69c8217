"""The paper's closed loop in-process, in a few lines: no FMU involved.

    python examples/simulate_paper.py [--t-end 20000] [--law damping] [--out build/results/example-simulate]

Works out the setup once (model, relative equilibrium z_e, initial state z0 of eq 67),
simulates potential shaping plus the chosen dissipation law (continuous time, DOP853 at
rtol 1e-11), prints the final position and attitude errors and the Casimir drift, and
writes ``timeseries.csv``, ``summary.json`` and the figures.  About 5 s with the defaults.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from asteroid_hover import PAPER_CONFIG, Setup, simulate


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=PAPER_CONFIG, help="TOML parameter file (default: the paper's)")
    ap.add_argument("--law", choices=("paper", "damping"), default="damping", help="dissipation law (default: damping)")
    ap.add_argument("--t-end", type=float, default=2e4, help="horizon [s] (default: 2e4)")
    ap.add_argument("--out", type=Path, default=Path("build/results/example-simulate"), help="output folder")
    args = ap.parse_args(argv)

    setup = Setup.load(args.config)
    print(f"z_e: R_e = {setup.equilibrium.R_e:.3f} m on axis {setup.equilibrium.axis}")
    scenario = "full" if args.law == "paper" else "damping"
    result = simulate(setup, scenario, t_end=args.t_end)   # the scenario's defaults, horizon overridden
    s = result.summary()
    print(f"{scenario}: status {result.status}; |R - R_e| {s['initial_position_error_m']:.2f} m -> "
          f"{s['final_position_error_m']:.3g} m, attitude error {s['initial_attitude_error_deg']:.2f} deg -> "
          f"{s['final_attitude_error_deg']:.3g} deg after {s['t_end']:.0f} s")
    print(f"Casimir drift {s['max_casimir_drift']:.1e}, torque impulse {s['torque_impulse_Nms']:.3g} N m s")
    paths = result.write(args.out)
    print("written:", ", ".join(str(p) for p in paths.values()))
    return 0 if result.status == "ok" else 1


if __name__ == "__main__":
    raise SystemExit(main())
