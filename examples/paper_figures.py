"""Reproduce the paper's numerical experiments (Figs 3-25) with the in-process simulator.

    python examples/paper_figures.py [--out docs/figures/paper] [--scale 1.0]

Runs the uncontrolled case (Figs 3-8), potential shaping (Figs 9-16) and the full
law (Figs 17-25) from the initial condition of eq 67 in continuous time, and writes
for each a folder with ``states.png`` (Pi, alpha, beta, gamma, P, R), ``control.png``
(T, F), ``energy.png`` (F_C - F_C(z_e)), ``errors.png`` (log scale) and the summary.
``--scale`` multiplies the horizons (3e4 s uncontrolled, 2e5 s controlled); the full
horizons take about a minute on one core.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from asteroid_hover.core.params import load_config
from asteroid_hover.core.scenarios import get_scenario
from asteroid_hover.sim.simulate import simulate


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--config", default="models/paper.toml", help="parameter file (default: the paper's)")
    parser.add_argument("--out", type=Path, default=Path("docs/figures/paper"), help="output folder")
    parser.add_argument("--scale", type=float, default=1.0, help="factor on the horizons (default 1)")
    parser.add_argument("--keep-csv", action="store_true", help="keep timeseries.csv (default: figures and summary)")
    args = parser.parse_args(argv)
    config = load_config(args.config)
    for name in ("uncontrolled", "shaping", "full"):
        scenario = get_scenario(config, name)
        t_end = scenario.t_end * args.scale
        result = simulate(config, name, t_end=t_end, output_step=t_end / 2000, progress=False)
        paths = result.write(args.out / name)
        if not args.keep_csv:
            paths.pop("csv").unlink()
        summary = result.summary()
        print(f"{name:<13} {summary['status']:<7} |R-R_e| {summary['final_position_error_m']:.3g} m, "
              f"attitude {summary['final_attitude_error_deg']:.3g} deg -> {args.out / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
