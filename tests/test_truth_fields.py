"""The closed loop in a truth field: one potential (force and torque), its equilibria, the paper's case.

* the harmonics holding only C20 and C22, with the paper's truncation of the inertia term,
  are eq 7: the vector field, H, z_e and the energy-Casimir coefficients to round-off;
* in every field the uncontrolled flow conserves H and the Casimirs (force and torque come
  from one V, so the Poisson structure of eq 8 holds), to the integrator's tolerance;
* the Hessian of V (fourth derivatives of U in its inertia term) against differences of its
  exact gradient;
* the equilibria continued from degree 2 are equilibria (eq 9's rates vanish), what the
  dropped inertia terms move is measured, and ``[gravity]`` / ``--gravity`` reach them.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from asteroid_hover.analysis.energy_casimir import analyse
from asteroid_hover.cli.main import main
from asteroid_hover.core.components import STATE_SCALE
from asteroid_hover.core.dynamics import Model, casimir_residual
from asteroid_hover.core.equilibrium import find_equilibrium
from asteroid_hover.core.gravity.build import field_of, model_for
from asteroid_hover.core.gravity.ellipsoid import Ellipsoid, semi_axes_for_harmonics
from asteroid_hover.core.gravity.harmonics import Harmonics, gfc_text
from asteroid_hover.core.gravity.mesh import ellipsoid_mesh
from asteroid_hover.core.gravity.mutual import FieldModel
from asteroid_hover.core.gravity.polyhedron import Polyhedron
from asteroid_hover.core.integrator import DOP853
from asteroid_hover.core.params import Gravity, ParameterError, load_config
from asteroid_hover.core.scenarios import initial_state
from asteroid_hover.core.setup import Setup
from asteroid_hover.io import PAPER_CONFIG

CFG = load_config(PAPER_CONFIG)
AXES = semi_axes_for_harmonics(94.0, 500.0, -0.2, 0.2, 2000.0)


def _degree2_harmonics() -> Harmonics:
    C = np.zeros((3, 3))
    C[0, 0], C[2, 0], C[2, 2] = 1.0, CFG.asteroid.c20, CFG.asteroid.c22
    return Harmonics(CFG.asteroid.mu, CFG.asteroid.radius, C, np.zeros((3, 3)))


def _off_equilibrium(z_e: np.ndarray) -> np.ndarray:
    """A state on the Casimir manifold, well away from z_e (turned, moved, spun)."""
    z = z_e.copy()
    A = Rotation.from_rotvec([0.1, -0.2, 0.3]).as_matrix()
    z[3:6], z[6:9], z[9:12] = A[:, 0], A[:, 1], A[:, 2]
    z[12:15] += [30.0, 80.0, -50.0]
    z[0:3] *= 1.1
    z[15:18] += [0.3, -0.2, 0.1]
    return z


def test_harmonics_c20_c22_truncated_is_degree2() -> None:
    """eq 7 to round-off: the vector field (on the manifold: V differs off it by terms in the Casimirs,
    which B(z) annihilates), H, R_e, the multipliers' combination and the energy-Casimir coefficients."""
    degree2 = Model(CFG.asteroid, CFG.spacecraft)
    truth = FieldModel(CFG.asteroid, CFG.spacecraft, field=_degree2_harmonics(), inertia_term="point_mass")
    eq2 = find_equilibrium(CFG, degree2)
    z = _off_equilibrium(eq2.z_e)
    f2, f = degree2.vector_field(z), truth.vector_field(z)
    scale = np.abs(f2) + 1e-12 * np.max(np.abs(f2))
    assert np.max(np.abs(f - f2) / STATE_SCALE) <= 1e-14 and np.max(np.abs(f - f2) / scale) <= 1e-9
    assert truth.hamiltonian(z) == pytest.approx(degree2.hamiltonian(z), rel=1e-15, abs=0)
    eq = find_equilibrium(CFG, truth)
    assert eq.R_e == pytest.approx(eq2.R_e, rel=1e-13)
    assert eq.shift <= 1e-10 * eq2.R_e and eq.attitude_shift_deg <= 1e-9
    c, c2 = analyse(truth, eq).coefficients, analyse(degree2, eq2).coefficients
    for name, value in c2.items():
        assert c[name] == pytest.approx(value, rel=1e-8), name


def _fields() -> dict[str, FieldModel]:
    from asteroid_hover.core.gravity.ellipsoid import ellipsoid_coefficients

    C, S = ellipsoid_coefficients(AXES, 500.0, 8)
    rng = np.random.default_rng(3)
    Cr, Sr = np.tril(rng.normal(size=(5, 5))) * 0.03, np.tril(rng.normal(size=(5, 5))) * 0.03
    Cr[0, 0], Cr[1], Sr[1], Sr[:, 0] = 1.0, 0.0, 0.0, 0.0  # no degree 1: the centre of mass at the origin
    Cr[2, 0], Cr[2, 2] = -0.2, 0.2
    make = lambda f: FieldModel(CFG.asteroid, CFG.spacecraft, field=f)  # noqa: E731
    return {"ellipsoid": make(Ellipsoid(94.0, AXES)), "harmonics": make(Harmonics(94.0, 500.0, C, S)),
            "harmonics (no symmetry)": make(Harmonics(94.0, 500.0, Cr, Sr)),
            "polyhedron": make(Polyhedron(94.0, ellipsoid_mesh(AXES, 4).centered()))}


@pytest.mark.parametrize("name", ["ellipsoid", "harmonics (no symmetry)", "polyhedron"])
def test_uncontrolled_flow_conserves_H_and_casimirs(name: str) -> None:
    """Force and torque from one V: H conserved to the integrator's tolerance, the Casimirs to round-off,
    over 1e4 s away from the (moved) equilibrium."""
    model = _fields()[name]
    eq = find_equilibrium(CFG, model)
    z0 = initial_state(CFG, eq)
    rtol = 1e-11
    ode = DOP853(lambda t, y: model.rhs_list(y.tolist(), [0.0] * 6), rtol=rtol, atol=rtol * STATE_SCALE)
    H0 = model.hamiltonian(z0)
    z, drift_H, drift_C = z0, 0.0, 0.0
    for t0, t1 in zip(np.linspace(0, 1e4, 11)[:-1], np.linspace(0, 1e4, 11)[1:]):
        z = ode.integrate(t0, z, t1)
        drift_H = max(drift_H, abs(model.hamiltonian(z) - H0))
        drift_C = max(drift_C, casimir_residual(z))
    assert np.linalg.norm(z[12:15] - eq.z_e[12:15]) > 1.0   # it moved
    assert drift_H < 1e-8 * abs(H0)
    assert drift_C < 1e-12


@pytest.mark.parametrize("name", ["ellipsoid", "harmonics", "polyhedron"])
def test_potential_hessian_matches_differences(name: str) -> None:
    """The analytic Hessian of V against central differences of the exact gradient (steps 1e-6 on the
    attitude, 1e-3 m on R: truncation ~1e-12, round-off ~1e-10 of the entries' scale)."""
    model = _fields()[name]
    z = _off_equilibrium(find_equilibrium(CFG, Model(CFG.asteroid, CFG.spacecraft)).z_e)
    Hv = model.potential_hessian(z)
    h = np.r_[np.full(9, 1e-6), np.full(3, 1e-3)]
    D = np.zeros((12, 12))
    for k in range(12):
        e = np.zeros(18)
        e[3 + k] = h[k]
        D[:, k] = (model.potential_gradient(z + e) - model.potential_gradient(z - e)) / (2.0 * h[k])
    assert np.max(np.abs(D - Hv)) <= 1e-8 * np.max(np.abs(Hv))
    assert np.array_equal(Hv, Hv.T) or np.max(np.abs(Hv - Hv.T)) <= 1e-14 * np.max(np.abs(Hv))


@pytest.mark.parametrize("name", ["ellipsoid", "harmonics (no symmetry)", "polyhedron"])
def test_continued_equilibrium_is_an_equilibrium(name: str) -> None:
    """eq 9's rates vanish at the continued z_e (relative to the terms that balance there), grad F = K mu."""
    model = _fields()[name]
    eq = find_equilibrium(CFG, model)
    rates = np.array(model.rhs_list(eq.z_e.tolist(), [0.0] * 6))
    force = model.m * model.omega**2 * eq.R_e
    torque = model.omega**2 * float(np.max(model.inertia))
    assert np.max(np.abs(rates[15:18])) <= 1e-10 * force
    assert np.max(np.abs(rates[0:3])) <= 1e-8 * torque
    assert np.max(np.abs(rates[3:15])) <= 1e-12 * np.max(np.abs(eq.z_e[12:15]))
    assert eq.gradient_residual <= 1e-10
    assert eq.reference is not None and eq.shift > 1.0   # the ellipsoid's higher degrees move it by metres


def test_a_branch_that_runs_into_the_centre_fails_cleanly() -> None:
    """Eros's inner v root (degree 2, 10.3 km) continued into its ellipsoid: the branch heads for the
    centre, where the solver tries poses at which degree 2's potential (1/r^5) is not finite and the
    homotopy's terms would be inf * 0. That solve fails, with no arithmetic on the non-finite
    rates (no RuntimeWarning), and the root is refused in one message; the outer one continues."""
    import warnings

    from asteroid_hover.core.params import EquilibriumChoice

    cfg = load_config(PAPER_CONFIG.parent / "asteroids" / "eros.toml")
    field = cfg.with_(gravity=cfg.gravity.with_model("ellipsoid", "test"))
    degree2 = Model(cfg.asteroid, cfg.spacecraft)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ParameterError, match=r"^gravity.model: the v-axis equilibrium of degree 2 \(R_e = 10271.7 m\)"
                                                 r" does not continue into the ellipsoid field"):
            Setup.from_config(replace(field, equilibrium=EquilibriumChoice(axis="v", root=0)))
        outer = Setup.from_config(replace(field, equilibrium=EquilibriumChoice(axis="v", root=1)))
    rates = np.array(outer.model.rhs_list(outer.equilibrium.z_e.tolist(), [0.0] * 6))
    force = outer.model.m * outer.model.omega**2 * outer.equilibrium.R_e
    assert np.max(np.abs(rates[15:18])) <= 1e-10 * force  # the outer root continues to an equilibrium
    z = outer.equilibrium.reference.z_e.copy()  # the guard's premise: degree 2 is not finite at the centre
    z[12:15] *= 1e-70
    with np.errstate(all="ignore"):
        assert not np.all(np.isfinite(degree2.rhs_list(z.tolist(), [0.0] * 6)))


def test_dropped_inertia_terms_move_R_e_by_about_1e_5() -> None:
    """At the paper's case the inertia term's 1/r^5 and higher parts (dropped by eqs 6-7) move R_e by
    (I / (m R_e^2)) times the relative size of the higher harmonics at R_e: about 1e-5 of R_e."""
    full = FieldModel(CFG.asteroid, CFG.spacecraft, field=Ellipsoid(94.0, AXES), inertia_term="full")
    trunc = FieldModel(CFG.asteroid, CFG.spacecraft, field=Ellipsoid(94.0, AXES), inertia_term="point_mass")
    R_full, R_trunc = (find_equilibrium(CFG, m).R_e for m in (full, trunc))
    assert 1e-6 < abs(R_full - R_trunc) / R_full < 1e-4


def test_gravity_section_and_cli(tmp_path) -> None:
    """[gravity] in a file (a .gfc beside it) gives the harmonics; --gravity switches the field; the JSON
    says how far z_e moved; a model without what it needs is one line and exit 2."""
    C = np.zeros((3, 3))
    C[0, 0], C[2, 0], C[2, 2] = 1.0, CFG.asteroid.c20, CFG.asteroid.c22
    (tmp_path / "paper.gfc").write_text(gfc_text(94.0, 500.0, C, np.zeros((3, 3))))
    paper = PAPER_CONFIG.read_text()
    text = paper[:paper.index("\n[gravity]")] + ('\n[gravity]\nmodel = "harmonics"\ninertia_term = "point_mass"\n'
                                                 'coefficients = "paper.gfc"\ndensity = 2000.0\n')
    (tmp_path / "case.toml").write_text(text)
    setup = Setup.load(tmp_path / "case.toml")
    assert isinstance(setup.model, FieldModel) and setup.model.field.kind == "harmonics"
    assert setup.equilibrium.R_e == pytest.approx(Setup.from_config(CFG).equilibrium.R_e, rel=1e-13)
    import contextlib
    import io as _io

    buf = _io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["equilibrium", "--config", str(tmp_path / "case.toml"), "--gravity", "ellipsoid", "--json"]) == 0
    data = json.loads(buf.getvalue())
    assert data["gravity"] == "ellipsoid" and data["shift"] > 60.0 and data["R_e_degree2"] < data["R_e"]
    with pytest.raises(ParameterError, match="--gravity polyhedron: gravity.model: polyhedron needs"):
        Gravity().with_model("polyhedron")
    with pytest.raises(ParameterError, match="gravity.inertia_term: degree2 is eq 7"):
        Gravity(inertia_term="full")


def test_field_cache_and_model_for() -> None:
    """One field per distinct [gravity] and asteroid (a study's setups share it); degree2 is Model itself."""
    g = Gravity(model="polyhedron", density=2000.0, mesh_frequency=4)
    assert field_of(g, CFG.asteroid) is field_of(replace(g), CFG.asteroid)
    assert type(model_for(CFG)) is Model
    assert model_for(CFG.with_(gravity=g)).field.describe()["faces"] == 320


def test_gravity_fields_example(tmp_path) -> None:
    """examples/gravity_fields.py writes the docs' table (its numbers those of the setups) and figure."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "gravity_fields.py"
    proc = subprocess.run([sys.executable, str(script), "--out", str(tmp_path)], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = {r["body"]: r for r in json.loads((tmp_path / "gravity_table.json").read_text())}
    assert set(rows) == {"paper", "bennu", "eros", "itokawa", "kleopatra"}
    ellipsoid = CFG.with_(gravity=CFG.gravity.with_model("ellipsoid"))
    assert rows["paper"]["R_e_ellipsoid"] == pytest.approx(Setup.from_config(ellipsoid).equilibrium.R_e, rel=1e-12)
    for r in rows.values():   # outward on the long axis, the polyhedron just inside the ellipsoid
        assert r["R_e_degree2"] < r["R_e_polyhedron"] < r["R_e_ellipsoid"]
    assert (tmp_path / "truncation_error.png").stat().st_size > 10_000


def test_truth_field_runs_in_process_and_is_refused_where_degree2_only() -> None:
    """simulate runs a truth field on either engine (the compiled one by default: the generated C has
    the fields, tests/test_field_kernels.py); the controller FMU's parameters, which hold eq 7's
    model only, refuse a controller designed in it instead of running degree 2 (the plant FMUs carry
    the field: tests/test_field_fmus.py)."""
    from asteroid_hover import simulate
    from asteroid_hover.core.fmu_parameters import controller_values

    setup = Setup.from_config(CFG.with_(gravity=CFG.gravity.with_model("ellipsoid")))
    res = simulate(setup, "shaping", t_end=200.0, progress=False)
    assert res.status == "ok" and res.stats["engine"] in ("compiled", "python")
    assert simulate(setup, "shaping", t_end=200.0, engine="python", progress=False).status == "ok"
    with pytest.raises(ParameterError, match="gravity.model: the controller FMU's model has the degree-2 field"):
        controller_values(setup.config, "paper")
