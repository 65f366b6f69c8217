"""Co-simulate the paper's closed loop with the two FMUs (fmpy), in a few lines.

    python examples/cosim_paper.py [--t-end 10000] [--fmu-dir build/fmus] [--out build/results/example]

1. builds the FMUs if they are missing;
2. runs the full control law (potential shaping + the paper's dissipation) with
   the predictor-corrector coupling at h = 1 s, the high-level way
   (:func:`asteroid_hover.cosim.run.cosimulate`), and writes CSV/JSON/PNG;
3. runs potential shaping alone the low-level way -- FMU components plus the
   master :func:`asteroid_hover.coupling.run_coupled`, where a controller FMU of
   your own plugs in -- once with the zero-order hold and once with the
   predictor-corrector at h = 10 s, and prints how much F_C drifted: the hold
   pumps energy, the predictor-corrector does not.

Takes about 10 s with the defaults.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from asteroid_hover.core.controllers import make_controller
from asteroid_hover.coupling import run_coupled
from asteroid_hover.cosim.run import cosimulate, ensure_fmus
from asteroid_hover.core.fmu_parameters import controller_values, plant_values
from asteroid_hover.core.setup import Setup
from asteroid_hover.cosim.components import FMUController, FMUPlant
from asteroid_hover.core.params import load_config

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=ROOT / "models" / "paper.toml")
    ap.add_argument("--t-end", type=float, default=1e4, help="horizon of the full-law run [s]")
    ap.add_argument("--fmu-dir", type=Path, default=ROOT / "build" / "fmus")
    ap.add_argument("--out", type=Path, default=ROOT / "build" / "results" / "example")
    args = ap.parse_args(argv)

    config = load_config(args.config)
    plant_fmu, controller_fmu = ensure_fmus(args.fmu_dir)  # the native FMUs (built if missing)

    # -- high level: a scenario through the FMUs, the same files as `asteroid-hover simulate`
    t0 = time.perf_counter()
    result = cosimulate(config, "full", fmu_dir=args.fmu_dir, step=1.0, coupling="predictor-corrector",
                        t_end=args.t_end, progress=False)
    result.write(args.out)
    s = result.summary()
    print(f"full law, predictor-corrector, h = 1 s, {s['t_end']:g} s: {s['status']} in "
          f"{time.perf_counter() - t0:.1f} s; |R - R_e| = {s['final_position_error_m']:.3g} m, "
          f"attitude error {s['final_attitude_error_deg']:.3g} deg, {s['fmi_calls']} FMI calls -> {args.out}")

    # -- low level: FMU components and the master (any controller FMU with the same names plugs in)
    shaping = make_controller(config, law="none")
    for coupling in ("zoh-gauss-seidel", "predictor-corrector"):
        with FMUPlant(plant_fmu, plant_values(Setup.from_config(config), rtol=1e-11)) as plant, \
                FMUController(controller_fmu, controller_values(config, "none")) as ctrl:
            run = run_coupled(plant, ctrl, t_end=2000.0, step=10.0, coupling=coupling, progress=False)
        E = shaping.energy_error(run.z)          # F_C - F_C(z_e): conserved by shaping
        drift = float(np.max(np.abs(E - E[0])) / abs(E[0]))
        print(f"shaping only, {coupling:<19} h = 10 s, 2000 s: max |F_C drift| / F_C(0) = {drift:.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
