"""The truth fields in C (codegen/fields.py, c/ah_field.c, ah_polyhedron.c, ah_carlson.c) against
their Python twins, and the compiled engine in each field against the Python engine.

* Carlson's R_F, R_D (hand-written, the duplication algorithm) against scipy's: the series is
  truncated below the double's precision, so the two agree to a few ulps (1e-14 relative);
* U and its derivatives to order 4 of each field (the generated harmonics recursion and the C
  contraction, the generated ellipsoid, the hand-written polyhedron loop) against
  ``GravityField.derivatives`` / ``fourth``: the same formulas in another order, so round-off
  (1e-12 of each order's largest component; the fourth derivatives by differences amplify
  the third ones' round-off by |r| / h = 1e3: 1e-10);
* the fused closed loop in a field equals the Python closed loop to round-off, and its Jacobian
  (the generated pieces in the field: fourth derivatives of U) equals differences of it, for the
  plant in a field, the controller's model in one, and both;
* whole runs on the compiled engine (simulate, the ensembles) agree with the Python engine to
  the integrator's tolerance, as ``tests/test_compiled.py`` shows for degree 2 (1e-9 of the
  state scales at rtol 1e-11).
"""

from __future__ import annotations

import ctypes
from dataclasses import replace

import numpy as np
import pytest

from asteroid_hover.compiled import library as L
from asteroid_hover.core.components import STATE_SCALE
from asteroid_hover.core.effort import augmented_scale, closed_loop_with_effort
from asteroid_hover.core.gravity.ellipsoid import Ellipsoid, ellipsoid_coefficients, semi_axes_for_harmonics
from asteroid_hover.core.gravity.field import PointMass
from asteroid_hover.core.gravity.harmonics import Harmonics
from asteroid_hover.core.gravity.mesh import contact_binary_mesh, ellipsoid_mesh
from asteroid_hover.core.gravity.mutual import FieldModel
from asteroid_hover.core.gravity.polyhedron import Polyhedron
from asteroid_hover.core.params import load_config
from asteroid_hover.core.setup import Setup
from asteroid_hover.io import PAPER_CONFIG
from asteroid_hover.sim.ensemble import FieldPlantBatch, PlantBatch, run_closed_loop
from asteroid_hover.sim.simulate import simulate

import stiff_lib as S

CFG = load_config(PAPER_CONFIG)
AXES = semi_axes_for_harmonics(94.0, 500.0, -0.2, 0.2, 2000.0)
EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def lib():
    lib = L.library()
    if lib is None:
        pytest.skip("no C compiler: the compiled engine is not available")
    return lib


def _fields() -> dict[str, object]:
    C, S_ = ellipsoid_coefficients(AXES, 500.0, 8)
    rng = np.random.default_rng(5)
    Cr, Sr = np.tril(rng.normal(size=(7, 7))) * 0.03, np.tril(rng.normal(size=(7, 7))) * 0.03
    Cr[0, 0], Cr[1], Sr[1], Sr[:, 0] = 1.0, 0.0, 0.0, 0.0
    return {"ellipsoid": Ellipsoid(94.0, AXES), "harmonics": Harmonics(94.0, 500.0, C, S_),
            "harmonics (no symmetry)": Harmonics(94.0, 500.0, Cr, Sr),
            "polyhedron": Polyhedron(94.0, ellipsoid_mesh(AXES, 4).centered()),
            "contact binary": Polyhedron(94.0, contact_binary_mesh(scale=400.0, frequency=6).centered())}


FIELDS = _fields()
POINTS = np.array([[1222.0, 0.0, 0.0], [900.0, 700.0, -300.0], [-400.0, 1300.0, 800.0], [0.0, 0.0, 1600.0],
                   [3000.0, -2500.0, 1000.0]])


def _c_derivatives(lib, field, point, point_mass_inertia=False) -> tuple[np.ndarray, np.ndarray]:
    model = FieldModel(CFG.asteroid, CFG.spacecraft, field=field,
                       inertia_term="point_mass" if point_mass_inertia else "full")
    f = L.field_struct(model)
    out = np.empty(int(L.FIELD_DEFINES["AH_FIELD_NC"]))
    r = np.ascontiguousarray(point, dtype=float)
    assert lib.ah_field_derivatives(f, L.pointer(r), 4, L.pointer(out)) == 0
    return out[:20], out[20:]


def test_carlson_integrals_match_scipy(lib):
    from scipy.special import elliprd, elliprf

    rng = np.random.default_rng(1)
    args = 10.0 ** rng.uniform(-3.0, 7.0, size=(400, 3))
    args[:40, 0] = 0.0                                        # one argument zero (the complete integrals)
    for x, y, z in args:
        assert lib.ah_carlson_rf(x, y, z) == pytest.approx(elliprf(x, y, z), rel=1e-14, abs=0)
        assert lib.ah_carlson_rd(x, y, z) == pytest.approx(elliprd(x, y, z), rel=1e-14, abs=0)
    assert np.isnan(lib.ah_carlson_rf(-1.0, 1.0, 1.0)) and np.isnan(lib.ah_carlson_rd(1.0, 1.0, 0.0))


@pytest.mark.parametrize("name", list(FIELDS))
def test_c_field_matches_python(lib, name):
    field = FIELDS[name]
    for p in POINTS:
        c3, c4 = _c_derivatives(lib, field, p)
        py3, py4 = np.array(field.derivatives(*p), dtype=float), np.array(field.fourth(*p))
        for lo, hi in ((0, 1), (1, 4), (4, 10), (10, 20)):
            size = np.max(np.abs(py3[lo:hi]))
            assert np.max(np.abs(c3[lo:hi] - py3[lo:hi])) <= 1e-12 * size, (name, p, lo)
        bound = 1e-12 if field.exact_fourth else 1e-10
        assert np.max(np.abs(c4 - py4)) <= bound * np.max(np.abs(py4)), (name, p)


def test_interior_ellipsoid_and_point_mass_inertia(lib):
    """Inside the ellipsoid (lambda = 0: the interior branch of the generated switches) and the
    inertia field of the paper's truncation (the point mass, to order 4)."""
    field = FIELDS["ellipsoid"]
    inside = np.array([300.0, 50.0, -100.0])
    c3, _ = _c_derivatives(lib, field, inside)
    py3 = np.array(field.derivatives(*inside), dtype=float)
    assert np.max(np.abs(c3 - py3)) <= 1e-12 * np.max(np.abs(py3))
    model = FieldModel(CFG.asteroid, CFG.spacecraft, field=field, inertia_term="point_mass")
    out = np.empty(2 * int(L.FIELD_DEFINES["AH_FIELD_NC"]))
    r = np.ascontiguousarray(POINTS[1])
    lib.ah_field_point.restype, lib.ah_field_point.argtypes = ctypes.c_int, [ctypes.POINTER(L.Field), S.P, ctypes.c_int,
                                                                             S.P]
    assert lib.ah_field_point(L.field_struct(model), L.pointer(r), 4, L.pointer(out)) == 0
    pm = PointMass(94.0)
    expect = np.r_[pm.derivatives(*r), pm.fourth(*r)]
    n = int(L.FIELD_DEFINES["AH_FIELD_NC"])
    np.testing.assert_allclose(out[n:], expect, rtol=1e-13, atol=1e-13 * np.abs(expect).max())


def _loop_models(kind: str, combo: str):
    """(plant, controller) of a combination: the plant in the field, the controller's model, or both."""
    field_setup = Setup.from_config(CFG.with_(gravity=replace(CFG.gravity.with_model(kind), mesh_frequency=4)))
    deg2 = Setup.from_config(CFG)
    plant = field_setup.model if combo in ("plant", "both") else deg2.model
    base = field_setup if combo in ("controller", "both") else deg2
    return plant, base


@pytest.mark.parametrize("law", ["paper", "robust"])
@pytest.mark.parametrize("combo", ["plant", "controller", "both"])
@pytest.mark.parametrize("kind", ["ellipsoid", "harmonics", "polyhedron"])
def test_loop_in_a_field_and_its_jacobian(lib, kind, combo, law):
    """The fused loop in the field(s) is the Python closed loop to round-off; its Jacobian equals
    Richardson differences of it (as tests/test_stiff.py for degree 2: 1e-7 of the scaled
    Jacobian's largest entry bounds both errors; the fourth derivatives by differences, 1e-9 of
    their size, enter only the inertia term)."""
    from test_stiff import _differences

    plant, base = _loop_models(kind, combo)
    ctrl = base.controller(law)
    t = 5e3
    z = base.z0 + 0.01 * augmented_scale(ctrl)[:18] * np.sin(np.arange(18.0))
    loop = S.Loop(lib, plant, ctrl)
    x = ctrl.initial_state(z) * 1.01 if ctrl.n_states else None
    y = np.r_[z, 10.0, 20.0, [] if x is None else x]
    py = np.array(closed_loop_with_effort(plant, ctrl, loop.measure)(t, y))
    sc = augmented_scale(ctrl)
    assert np.max(np.abs(loop.fun(t, y) - py) / sc) <= 1e-12 * np.max(np.abs(py / sc))
    J = loop.jac(t, y)
    Jfd = _differences(loop.fun, t, y, sc)
    Js, Jfds = J * sc[None, :] / sc[:, None], Jfd * sc[None, :] / sc[:, None]
    assert np.max(np.abs(Js - Jfds)) <= 1e-7 * np.max(np.abs(Js))


def _scaled_difference(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)) / STATE_SCALE))


@pytest.mark.parametrize("kind", ["ellipsoid", "harmonics", "polyhedron"])
def test_compiled_engine_agrees_with_python_in_each_field(lib, kind):
    """simulate on both engines in the field (the full law, 3000 s, auto on the compiled engine):
    1e-9 of the state scales at rtol 1e-11, as in degree 2 (tests/test_compiled.py)."""
    setup = Setup.from_config(CFG.with_(gravity=replace(CFG.gravity.with_model(kind), mesh_frequency=4)))
    py = simulate(setup, "full", t_end=3000.0, engine="python")
    c = simulate(setup, "full", t_end=3000.0)
    assert c.stats["engine"] == "compiled" and py.status == c.status == "ok"
    assert _scaled_difference(py.z[-1], c.z[-1]) <= 1e-9
    for key in ("torque_impulse_Nms", "force_impulse_Ns", "peak_torque_Nm", "peak_force_N"):
        assert c.stats[key] == pytest.approx(py.stats[key], rel=1e-8, abs=1e-12)


def test_sampled_plant_in_a_field_agrees_with_python(lib):
    """The sampled mode (CompiledPlant: ah_plant_step in the field) against the Python components."""
    setup = Setup.from_config(CFG.with_(gravity=CFG.gravity.with_model("ellipsoid")))
    kw = dict(t_end=600.0, sample_step=10.0)
    py, c = simulate(setup, "full", engine="python", **kw), simulate(setup, "full", engine="compiled", **kw)
    assert py.status == c.status == "ok" and c.stats["engine"] == "compiled"
    assert max(_scaled_difference(a, b) for a, b in zip(py.z, c.z)) <= 1e-9


def test_ensemble_in_a_field(lib):
    """A batch of dispersed spacecraft in one truth field (FieldPlantBatch) on both engines; the
    cases of a batch must share the field."""
    setup = Setup.from_config(CFG.with_(gravity=CFG.gravity.with_model("harmonics")))
    ctrl = setup.controller("damping")
    models = [setup.model, replace(setup.model, spacecraft=replace(CFG.spacecraft, mass=CFG.spacecraft.mass * 1.02))]
    batch = PlantBatch(models)
    assert isinstance(batch, FieldPlantBatch) and isinstance(batch.take(np.array([1])), FieldPlantBatch)
    z0 = np.array([setup.z0, setup.z0])
    kw = dict(rtol=1e-10, min_step=1e-3)
    py = run_closed_loop(batch, ctrl, z0, 2000.0, 500.0, engine="python", **kw)
    c = run_closed_loop(batch, ctrl, z0, 2000.0, 500.0, engine="compiled", **kw)
    assert py.status.tolist() == c.status.tolist() == ["ok", "ok"] and c.stats["engine"] == "compiled"
    assert np.max(np.abs(c.z_final - py.z_final) / STATE_SCALE) <= 1e-8
    other = FieldModel(CFG.asteroid, CFG.spacecraft, field=Ellipsoid(94.0, AXES))
    with pytest.raises(ValueError, match="share one field"):
        PlantBatch([setup.model, other])


def test_truth_field_apart_from_the_design_runs_compiled(lib):
    """[design] eq 7, the plant in the ellipsoid, no forces: the compiled engine runs it (the plant's
    field and the controller's apart in one fused loop) as the Python engine does."""
    from asteroid_hover.core.params import Design

    setup = Setup.from_config(replace(CFG, gravity=CFG.gravity.with_model("ellipsoid"), design=Design(gravity="degree2")))
    assert isinstance(setup.truth, FieldModel) and getattr(setup.model, "field", None) is None
    py = simulate(setup, "damping", t_end=2000.0, engine="python")
    c = simulate(setup, "damping", t_end=2000.0)
    assert c.stats["engine"] == "compiled" and py.status == c.status == "ok"
    assert _scaled_difference(py.z[-1], c.z[-1]) <= 1e-9
