"""Cost of one evaluation of the equations of motion (eq 9), single and batched.

Compares the model's paths with a plain numpy implementation of eq 9 written here
with ``np.cross`` on 3-vectors (and checked against the model first):

* ``Model.rhs_list``      - floats in, tuple out: the integrators' hot path;
* ``Model.vector_field``  - one state as an ndarray of shape (18,);
* ``Model.vector_field``  - a batch of N states, shape (N, 18), cost per state;
* the numpy reference, single state and batched (``np.cross`` along the last axis).

The speed-up column compares each path with the reference of the same kind (single
state with single state, batch with batch).

Run from the repository root::

    .venv/bin/python benchmarks/bench_dynamics.py [--batch N] [--repeat K]
"""

from __future__ import annotations

import argparse
import timeit
from pathlib import Path
from typing import Callable

import numpy as np

from asteroid_hover.core.dynamics import Model
from asteroid_hover.core.equilibrium import find_equilibrium
from asteroid_hover.core.params import load_config

PAPER = Path(__file__).resolve().parents[1] / "models" / "paper.toml"


def eq9_numpy(model: Model, z: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Eq 9 with control, the obvious numpy way; z of shape (..., 18), u of shape (..., 6)."""
    Pi, a, b, g, R, P = (z[..., 3 * k:3 * k + 3] for k in range(6))
    I = model.inertia
    m, mu, w = model.m, model.mu, model.omega
    t0, t2 = model.tau0, model.tau2
    dot = lambda x, y: np.sum(x * y, axis=-1, keepdims=True)  # noqa: E731
    r2 = dot(R, R)
    r = np.sqrt(r2)
    ar, br, gr = dot(a, R), dot(b, R), dot(g, R)
    # Eq 7 as V = -mu m/r - k3/r^3 + Q/r^5 with Q = 3 mu/2 [R.I.R - m t0 (g.R)^2 - 2 m t2 ((a.R)^2 - (b.R)^2)].
    k3 = 0.5 * mu * (I.sum() - m * t0)
    Q = 1.5 * mu * (dot(R, I * R) - m * t0 * gr**2 - 2 * m * t2 * (ar**2 - br**2))
    dV_da = -6 * mu * m * t2 * ar * R / r**5
    dV_db = 6 * mu * m * t2 * br * R / r**5
    dV_dg = -3 * mu * m * t0 * gr * R / r**5
    dV_dR = (mu * m / r**3 + 3 * k3 / r**5 - 5 * Q / r**7) * R \
        + 3 * mu / r**5 * (I * R - m * t0 * gr * g - 2 * m * t2 * (ar * a - br * b))
    omega_b = Pi / I                      # I^-1 Pi
    rel = omega_b - w * g                 # I^-1 Pi - omega_T gamma
    Pi_dot = (np.cross(Pi, omega_b) + np.cross(a, dV_da) + np.cross(b, dV_db)
              + np.cross(g, dV_dg) + np.cross(R, dV_dR) + u[..., 0:3])
    return np.concatenate([
        Pi_dot,
        np.cross(a, rel), np.cross(b, rel), np.cross(g, omega_b),
        np.cross(R, omega_b) + P / m,
        np.cross(P, omega_b) - dV_dR + u[..., 3:6],
    ], axis=-1)


def seconds_per_call(fn: Callable[[], object], repeat: int) -> float:
    """Best of ``repeat`` timings, each over enough calls to last about 0.2 s."""
    timer = timeit.Timer(fn)
    number, _ = timer.autorange()
    return min(timer.repeat(repeat=repeat, number=number)) / number


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=1000, help="states in the batch (default 1000)")
    parser.add_argument("--repeat", type=int, default=5, help="timing repeats, best kept (default 5)")
    args = parser.parse_args()

    cfg = load_config(PAPER)
    model = Model(cfg.asteroid, cfg.spacecraft)
    z_e = find_equilibrium(cfg, model).z_e
    rng = np.random.default_rng(0)
    scale = np.repeat([60.0, 1.0, 1.0, 1.0, 1200.0, 1700.0], 3)
    Z = z_e + 0.1 * scale * rng.standard_normal((args.batch, 18))
    U = rng.standard_normal((args.batch, 6))
    z, u = Z[0], U[0]
    zl, ul = z.tolist(), u.tolist()

    # The reference must agree before its timing means anything.
    ref = eq9_numpy(model, Z, U)
    ours = model.vector_field(Z, U)
    rel_err = float(np.max(np.abs(ours - ref) / (np.abs(ref).max(axis=0) + 1e-300)))
    assert rel_err < 1e-12, f"numpy reference disagrees with Model.vector_field: {rel_err:.1e}"

    single_ref = seconds_per_call(lambda: eq9_numpy(model, z, u), args.repeat)
    batch_ref = seconds_per_call(lambda: eq9_numpy(model, Z, U), args.repeat) / args.batch
    rows = [  # (path, seconds per state, seconds per state of the numpy reference of the same kind)
        ("Model.rhs_list (floats), one state", seconds_per_call(lambda: model.rhs_list(zl, ul), args.repeat),
         single_ref),
        ("Model.vector_field, one state", seconds_per_call(lambda: model.vector_field(z, u), args.repeat),
         single_ref),
        (f"Model.vector_field, batch of {args.batch}",
         seconds_per_call(lambda: model.vector_field(Z, U), args.repeat) / args.batch, batch_ref),
        ("numpy np.cross reference, one state", single_ref, single_ref),
        (f"numpy np.cross reference, batch of {args.batch}", batch_ref, batch_ref),
    ]
    print(f"Eq 9 with control, paper parameters; the reference agrees to {rel_err:.1e} (relative, per column)")
    print(f"{'path':<44}{'per state':>13}{'speed-up vs numpy':>20}")
    for name, per_state, ref in rows:
        print(f"{name:<44}{per_state * 1e6:>10.3f} us{ref / per_state:>19.1f}x")
    print(f"batching: {single_ref / batch_ref:.0f}x (numpy reference), "
          f"{rows[1][1] / rows[2][1]:.0f}x (Model.vector_field) cheaper per state than one at a time")

if __name__ == "__main__":
    main()
