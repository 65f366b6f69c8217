"""Cost of one evaluation of the truth fields (U and its derivatives to the third order), Python and C.

Side by side in one run, the same point and the same mesh:

* the polyhedron (Werner & Scheeres with the third derivatives) on the 2000-face geodesic
  ellipsoid of the paper's asteroid, against ESA's ``polyhedral-gravity`` 3.3.1 on one
  thread (U, grad U, grad grad U only; ``parallel=False``): our numpy kernel and our C kernel
  (``ah_polyhedron.c``, timed in C: ``ah_field_repeat`` calls it ``--repeat`` times, so no
  ctypes overhead enters; the peer's time includes its Python call, a few us);
* the harmonics at degree and order 16 (to the third order) and the ellipsoid's closed form,
  Python and C (the generated recursion and closed form, Carlson's integrals in C);
* eq 9 once (``rhs_list``) in each field against eq 7's ``Model``;
* with ``--scenario``: the paper's full-law scenario (2e5 s, eqs 41-42 and 68-72) in each field
  through the compiled engine (method auto), its figures: wall time, steps, methods, where
  it ends (R - R_e, attitude error) and the effort.

Run from the repository root::

    .venv/bin/python benchmarks/bench_gravity.py [--repeat K] [--scenario] [--t-end T]
"""

from __future__ import annotations

import argparse
import ctypes
import time
import timeit

import numpy as np

from asteroid_hover.compiled import library as L
from asteroid_hover.core.gravity.mutual import FieldModel
from asteroid_hover.core.setup import Setup
from asteroid_hover.sim.simulate import simulate

from asteroid_hover.core.equilibrium import find_equilibrium
from asteroid_hover.core.gravity.build import field_of, model_for
from asteroid_hover.core.params import load_config
from asteroid_hover.core.scenarios import initial_state
from asteroid_hover.io import PAPER_CONFIG


def _per_call(fn, repeat: int) -> float:
    """Best of five timings of ``repeat`` calls, per call [s]."""
    return min(timeit.repeat(fn, number=repeat, repeat=5)) / repeat


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=200, help="calls per timing (default 200)")
    ap.add_argument("--scenario", action="store_true", help="also the full-law scenario in each field (compiled)")
    ap.add_argument("--t-end", type=float, default=2e5, help="its horizon [s] (default the paper's 2e5)")
    args = ap.parse_args(argv)
    import polyhedral_gravity as pg  # the peer (a test dependency)

    cfg = load_config(PAPER_CONFIG)
    p = [1250.0, 400.0, 300.0]
    fields = {name: field_of(cfg.gravity.with_model(name), cfg.asteroid)
              for name in ("polyhedron", "ellipsoid")}
    fields["harmonics"] = field_of(cfg.gravity.with_model("harmonics"), cfg.asteroid)  # degree 16
    poly = fields["polyhedron"]
    mesh = poly.mesh
    peer = pg.Polyhedron((mesh.vertices, mesh.faces), density=cfg.asteroid.mu / (6.67430e-11 * mesh.volume),
                         integrity_check=pg.PolyhedronIntegrity.DISABLE)
    ours_U = poly.derivatives(*p)[0]
    theirs_U = pg.evaluate(peer, p, parallel=False)[0]
    assert abs(ours_U - theirs_U) <= 1e-10 * abs(theirs_U)

    t_peer = _per_call(lambda: pg.evaluate(peer, p, parallel=False), args.repeat)
    print(f"one evaluation at {p} m (best of 5 x {args.repeat})")
    print(f"  {'field':<40}{'time [us]':>12}{'vs peer':>10}")
    print(f"  {'polyhedral-gravity, 2000 faces, 1 thread':<40}{t_peer * 1e6:>12.1f}{1.0:>10.2f}")
    for name, f in (("polyhedron, 2000 faces (to order 3)", poly), ("harmonics, N = 16 (to order 3)",
                                                                     fields["harmonics"]),
                    ("ellipsoid, closed form (to order 3)", fields["ellipsoid"])):
        t = _per_call(lambda f=f: f.derivatives(*p), args.repeat)
        print(f"  {name:<40}{t * 1e6:>12.1f}{t / t_peer:>10.3g}")
    lib = L.library()
    if lib is not None:
        for name, f in (("C polyhedron, 2000 faces (to order 3)", poly), ("C harmonics, N = 16 (to order 3)",
                                                                          fields["harmonics"]),
                        ("C ellipsoid, closed form (to order 3)", fields["ellipsoid"]),
                        ("C harmonics, N = 16 (to order 4)", fields["harmonics"])):
            t = _c_per_call(lib, f, p, 4 if "order 4" in name else 3, args.repeat)
            print(f"  {name:<40}{t * 1e6:>12.1f}{t / t_peer:>10.3g}")
    print("\neq 9 once (rhs_list), the paper's z0 in each field")
    base = None
    for name in ("degree2", "harmonics", "ellipsoid", "polyhedron"):
        c = cfg.with_(gravity=cfg.gravity.with_model(name))
        model = model_for(c)
        z = initial_state(c, find_equilibrium(c, model)).tolist()
        t = _per_call(lambda m=model, z=z: m.rhs_list(z, [0.0] * 6), args.repeat)
        base = base or t
        print(f"  {name:<40}{t * 1e6:>12.1f}{t / base:>10.1f} x degree2")
    if args.scenario:
        _scenario(cfg, args.t_end)
    return 0


def _c_per_call(lib: ctypes.CDLL, field, p: list[float], order: int, repeat: int) -> float:
    """Best of five timings of ``repeat`` C evaluations (inside one C call), per evaluation [s]."""
    f = L.field_struct(FieldModel(load_config(PAPER_CONFIG).asteroid, load_config(PAPER_CONFIG).spacecraft,
                                  field=field))
    r, out = np.array(p, dtype=float), np.empty(int(L.FIELD_DEFINES["AH_FIELD_NC"]))
    py = np.array(field.derivatives(*p), dtype=float)
    assert lib.ah_field_repeat(f, L.pointer(r), order, 1, L.pointer(out)) == 0
    assert np.max(np.abs(out[:20] - py)) <= 1e-12 * np.max(np.abs(py))   # the same field
    return min(timeit.repeat(lambda: lib.ah_field_repeat(f, L.pointer(r), order, repeat, L.pointer(out)),
                             number=1, repeat=5)) / repeat


def _scenario(cfg, t_end: float) -> None:
    """The full-law scenario in each field on the compiled engine: where it ends and what it cost."""
    print(f"\nthe full-law scenario ({t_end:g} s) on the compiled engine (method auto), each field")
    print(f"  {'field':<12}{'status':>8}{'wall [s]':>10}{'steps':>9}{'methods':>19}{'R_e [m]':>10}"
          f"{'|R - R_e| [m]':>15}{'att. err [deg]':>16}{'int |F| dt [Ns]':>17}")
    for name in ("degree2", "harmonics", "ellipsoid", "polyhedron"):
        setup = Setup.from_config(cfg.with_(gravity=cfg.gravity.with_model(name)))
        t0 = time.perf_counter()
        res = simulate(setup, "full", t_end=t_end, engine="compiled")
        wall = time.perf_counter() - t0
        s = res.stats
        dR = float(np.asarray(res.position_error)[-1])
        print(f"  {name:<12}{res.status:>8}{wall:>10.2f}{s.get('steps', float('nan')):>9.0f}"
              f"{s.get('methods_used', ''):>19}{setup.equilibrium.R_e:>10.2f}{dR:>15.3e}"
              f"{float(res.attitude_error_deg[-1]):>16.3e}{s.get('force_impulse_Ns', float('nan')):>17.4f}")


if __name__ == "__main__":
    raise SystemExit(main())
