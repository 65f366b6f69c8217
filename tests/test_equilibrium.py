"""Relative equilibria (eqs 12-17) on the u and v axes, with either sign."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from asteroid_hover.core.dynamics import Model, casimir_gradients
from asteroid_hover.core.equilibrium import find_equilibrium, radial_roots
from asteroid_hover.core.params import RULES, Config, EquilibriumChoice, ParameterError, Spacecraft



def _with(cfg: Config, axis: str = "u", root: str | int = "outer", **asteroid: float) -> Config:
    return cfg.with_(asteroid=replace(cfg.asteroid, **asteroid), equilibrium=EquilibriumChoice(axis, root))


def _bracket(cfg: Config, axis: str) -> float:
    """The curly bracket of eq 16 [m^2]; on the v axis Ixx and Iyy swap and tau2 changes sign."""
    a, s = cfg.asteroid, cfg.spacecraft
    Ixx, Iyy, Izz = s.inertia
    m = s.mass
    if axis.endswith("u"):
        return 2 * Ixx / m - Iyy / m - Izz / m + a.tau0 - 6 * a.tau2
    return 2 * Iyy / m - Ixx / m - Izz / m + a.tau0 + 6 * a.tau2


def _eq16(cfg: Config, axis: str, r: np.ndarray) -> np.ndarray:
    """Eq 16 as a residual: omega^2 R - mu/R^2 + 3 mu/(2 R^4) {bracket} [m/s^2]."""
    a = cfg.asteroid
    return a.omega**2 * r - (a.mu / r**2 - 1.5 * a.mu / r**4 * _bracket(cfg, axis))


def _grad_F(cfg: Config, eq) -> tuple[np.ndarray, float]:
    """grad F(z_e) = grad H - K mu (eq 12) and the size of grad H."""
    model = Model(cfg.asteroid, cfg.spacecraft)
    g = model.hamiltonian_gradient(eq.z_e)
    return g - casimir_gradients(eq.z_e) @ eq.multipliers, float(np.abs(g).max())


# ------------------------------------------------------------------ the paper's case
def test_paper_radius(cfg: Config) -> None:
    eq = find_equilibrium(cfg)
    assert eq.roots == (eq.R_e,)
    assert round(eq.R_e, 3) == 1156.518   # the paper prints 1156.5 m
    # R_e solves eq 16 (typed above) to round-off: terms are ~ omega^2 R_e ~ 1e-4 m/s^2.
    assert abs(_eq16(cfg, "u", eq.R_e)) < 1e-14 * cfg.asteroid.omega**2 * eq.R_e


def test_paper_state_and_multipliers(cfg: Config) -> None:
    eq = find_equilibrium(cfg)
    a, s = cfg.asteroid, cfg.spacecraft
    w, m, Re, Izz = a.omega, s.mass, eq.R_e, s.inertia[2]
    expected = np.zeros(18)
    expected[0:3] = [0.0, 0.0, w * Izz]                 # eq 15
    expected[3:12] = np.eye(3).ravel()                  # eq 14
    expected[12:15] = [Re, 0.0, 0.0]
    expected[15:18] = [0.0, m * w * Re, 0.0]            # eq 15
    np.testing.assert_allclose(eq.z_e, expected, rtol=1e-15, atol=0.0)
    mu17 = [-6 * a.mu * m * a.tau2 / Re**3, 0.0, -w**2 * Izz - m * w**2 * Re**2, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(eq.multipliers, mu17, rtol=1e-12, atol=1e-12 * np.abs(mu17).max())


def test_paper_gradient_of_F_vanishes(cfg: Config) -> None:
    eq = find_equilibrium(cfg)
    gF, size = _grad_F(cfg, eq)
    assert np.abs(gF).max() <= 8 * np.finfo(float).eps * size  # round-off of grad H (~ 566 J)
    assert eq.gradient_residual <= 8 * np.finfo(float).eps


# ------------------------------------------------------------------ other axes
@pytest.mark.parametrize("axis", ["u", "-u"])
def test_u_axis_either_sign(cfg: Config, axis: str) -> None:
    eq = find_equilibrium(_with(cfg, axis))
    assert eq.R_e == find_equilibrium(cfg).R_e        # eq 7 is even in R
    np.testing.assert_allclose(eq.z_e[12:15], eq.R_e * eq.direction, rtol=1e-15)
    gF, size = _grad_F(cfg, eq)
    assert np.abs(gF).max() <= 8 * np.finfo(float).eps * size


@pytest.mark.parametrize("axis", ["v", "-v"])
def test_v_axis_two_roots(cfg: Config, axis: str) -> None:
    # With C22 = 0.05 the v-axis balance has an inner and an outer root (r^-3 - a r^-5 = omega^2/mu).
    c = _with(cfg, axis, c22=0.05)
    roots = radial_roots(Model(c.asteroid, c.spacecraft), axis)
    assert len(roots) == 2
    for k, root in enumerate(roots):
        eq = find_equilibrium(_with(cfg, axis, root=k, c22=0.05))
        assert eq.R_e == root and eq.roots == tuple(roots)
        assert abs(_eq16(c, axis, root)) < 1e-13 * c.asteroid.mu / root**2
        gF, size = _grad_F(c, eq)
        assert np.abs(gF).max() <= 8 * np.finfo(float).eps * size
    assert find_equilibrium(c).R_e == roots[-1]       # "outer" by default


def test_roots_match_an_independent_scan(cfg: Config) -> None:
    # Sign changes of eq 16 on a fine grid, counted independently of radial_roots.
    for c22, axis in ((0.2, "u"), (0.2, "v"), (0.05, "v"), (0.05, "u"), (-0.2, "v")):
        c = _with(cfg, axis, c22=c22)
        r = np.geomspace(10.0, 1e6, 200001)
        f = _eq16(c, axis, r)
        brackets = np.flatnonzero(np.sign(f[:-1]) != np.sign(f[1:]))
        roots = radial_roots(Model(c.asteroid, c.spacecraft), axis)
        assert len(roots) == len(brackets)
        for i, root in zip(brackets, roots):
            assert r[i] <= root <= r[i + 1]



def test_two_close_roots_are_both_found(cfg: Config) -> None:
    """With C22 = -0.185 the u-axis balance peaks just above omega^2/mu: its two roots lie 15 % apart
    (about 40 steps of the bracketing grid). Both are found, and they are the positive real roots of
    eq 16 times r^4, the quintic omega^2 r^5 - mu r^2 + 1.5 mu {bracket} = 0 (numpy's companion-matrix
    roots, an independent path)."""
    c = _with(cfg, "u", c22=-0.185)
    a = c.asteroid
    quintic = np.roots([a.omega**2, 0.0, 0.0, -a.mu, 0.0, 1.5 * a.mu * _bracket(c, "u")])
    expected = np.sort(quintic[(np.abs(quintic.imag) < 1e-9 * np.abs(quintic)) & (quintic.real > 0)].real)
    roots = radial_roots(Model(a, c.spacecraft), "u")
    assert len(expected) == 2 and 1.1 < expected[1] / expected[0] < 1.2
    np.testing.assert_allclose(roots, expected, rtol=1e-12)  # eigenvalues of well-separated roots: ~eps

def test_root_index_out_of_range(cfg: Config) -> None:
    with pytest.raises(ParameterError, match=r"equilibrium\.root: index 1 out of range"):
        find_equilibrium(_with(cfg, "u", root=1))


# ------------------------------------------------------------------ no equilibrium
def _has_no_root(cfg: Config, axis: str) -> bool:
    """Eq 16 reads omega^2/mu = r^-3 - c r^-5 with c = 1.5 {bracket}.  For c > 0 the right side
    peaks at r^2 = 5c/3 with the value 0.4 (5c/3)^(-3/2); below omega^2/mu eq 16 has no root."""
    c = 1.5 * _bracket(cfg, axis)
    return c > 0 and 0.4 * (5 * c / 3) ** -1.5 < cfg.asteroid.omega**2 / cfg.asteroid.mu


def test_paper_spacecraft_has_no_v_axis_equilibrium(cfg: Config) -> None:
    assert _has_no_root(cfg, "v")
    with pytest.raises(ParameterError, match="no relative equilibrium on the v axis") as info:
        find_equilibrium(_with(cfg, "v"))
    assert str(info.value).startswith("equilibrium.axis:")


def test_negative_tau2_leaves_no_u_axis_equilibrium(cfg: Config) -> None:
    # Scanning C22 down from the paper's 0.2 in steps of 0.01: from C22 = -0.19 (tau2 = -47500 m^2)
    # on, the bracket of eq 16 is so large that gravity never balances the centrifugal term on u.
    scan = np.round(np.arange(0.2, -1.0, -0.01), 2)
    first = next(c22 for c22 in scan if _has_no_root(_with(cfg, "u", c22=c22), "u"))
    assert first == -0.19
    just_before = _with(cfg, "u", c22=-0.18)
    assert len(radial_roots(Model(just_before.asteroid, just_before.spacecraft), "u")) == 2
    for c22 in (first, -0.5, -1.0):
        with pytest.raises(ParameterError, match="no relative equilibrium on the u axis"):
            find_equilibrium(_with(cfg, "u", c22=c22))


# ------------------------------------------------------------------ the whole validated range


def test_every_validated_config_has_a_finite_equilibrium(cfg: Config) -> None:
    """Across params.RULES' whole box (log-uniform, and each bound itself), z_e and mu stay finite.

    The roots lie on the grid (1e-3 to 1e3 times (mu/omega^2)^(1/3)) and every term of z_e and
    grad H is a product of bounded parameters there, so nothing overflows: this is why
    ``find_equilibrium`` needs no finiteness check of its own. A widened rule that breaks it fails here.
    """
    rng = np.random.default_rng(29)
    rules = {name: (RULES[name].low, RULES[name].high) for name in
             ("asteroid.mu", "asteroid.omega", "asteroid.radius", "spacecraft.mass", "spacecraft.inertia")}
    rules["asteroid.mu"] = (1e-300, rules["asteroid.mu"][1])  # the rule's low end is open at 0

    def draw(field: str, signed: bool = False) -> float:
        low, high = rules.get(field, (1e-300, 100.0))  # C20, C22: |c| up to the rule's 100
        r = rng.random()
        x = low if r < 0.1 else high if r < 0.2 else float(np.exp(rng.uniform(np.log(low), np.log(high))))
        return x * rng.choice([-1.0, 1.0]) if signed else x

    found = 0
    for _ in range(400):
        i1 = draw("spacecraft.inertia") / 2.0
        inertia = rng.permutation([i1, i1 * rng.uniform(0.5, 1.0), 1.9 * i1 * rng.uniform(0.5, 0.99)])
        try:
            case = cfg.with_(
                asteroid=replace(cfg.asteroid, mu=draw("asteroid.mu"), omega=draw("asteroid.omega"),
                                 radius=draw("asteroid.radius"), c20=draw("c20", True), c22=draw("c22", True)),
                spacecraft=Spacecraft(draw("spacecraft.mass"), tuple(float(x) for x in inertia)),
                equilibrium=EquilibriumChoice(str(rng.choice(["u", "-u", "v", "-v"])), "outer"))
        except ParameterError:
            continue  # outside the rules (e.g. no homogeneous body of that density)
        try:
            eq = find_equilibrium(case, Model(case.asteroid, case.spacecraft))  # eq 7 (degree 2)
        except ParameterError as err:
            assert str(err).startswith("equilibrium.axis: no relative equilibrium"), err
            continue
        found += 1
        assert np.all(np.isfinite(eq.z_e)) and np.all(np.isfinite(eq.multipliers)), case
    assert found >= 20


@pytest.mark.parametrize("axis", ["u", "-u", "v", "-v"])
def test_a_point_mass_asteroid_has_its_root_at_the_synchronous_radius(cfg: Config, axis: str) -> None:
    """Kepler's third law: for a point-mass asteroid (C20 = C22 = 0) and a spacecraft whose inertia terms
    are negligible (I/m = 1e-12 m^2), eq 16's only root is (mu / omega^2)^(1/3) on every axis; with the
    Earth's mu and sidereal rate it is the geostationary radius, 42 164.17 km."""
    from asteroid_hover.core.equilibrium import synchronous_radius

    point = Spacecraft(1.0, (1e-12, 1e-12, 1e-12))
    for mu, omega in ((cfg.asteroid.mu, cfg.asteroid.omega), (3.986004418e14, 7.2921159e-5)):
        model = Model(replace(cfg.asteroid, mu=mu, omega=omega, c20=0.0, c22=0.0), point)
        r_sync = (mu / omega**2) ** (1.0 / 3.0)
        roots = radial_roots(model, axis)
        assert len(roots) == 1 and roots[0] == pytest.approx(r_sync, rel=1e-12)
        assert synchronous_radius(model) == pytest.approx(roots[0], rel=1e-12)
    assert roots[0] == pytest.approx(42_164.17e3, rel=1e-6)


def test_inside_the_body_is_below_the_body_radius_and_refused_unless_allowed(cfg: Config) -> None:
    """R_e at the body radius itself is outside (no message); one ulp beyond it, inside: refused by
    default, the warning returned when allowed; the message gives R_e / body radius."""
    from asteroid_hover.core.equilibrium import check_outside_body, inside_body_message

    eq = find_equilibrium(cfg)
    at = cfg.with_(asteroid=replace(cfg.asteroid, body_radius=eq.R_e))
    assert inside_body_message(at, eq) is None and check_outside_body(at, eq) is None
    beyond = cfg.with_(asteroid=replace(cfg.asteroid, body_radius=float(np.nextafter(eq.R_e, np.inf))))
    message = inside_body_message(beyond, eq)
    assert message is not None and "INSIDE the body" in message and "R_e / body radius = 1)" in message
    twice = cfg.with_(asteroid=replace(cfg.asteroid, body_radius=2.0 * eq.R_e))
    assert "R_e / body radius = 0.5)" in inside_body_message(twice, eq)
    with pytest.raises(ParameterError, match=r"^equilibrium: the relative equilibrium .* INSIDE the body"):
        check_outside_body(twice, eq)
    assert check_outside_body(twice, eq, allow=True) == inside_body_message(twice, eq)


def test_a_truth_fields_equilibrium_is_judged_by_its_field(cfg: Config) -> None:
    """A continued equilibrium (a truth field) is not compared with the body radius: the field says where
    it holds (``field_validity``), and only that is reported."""
    from asteroid_hover.core.equilibrium import check_outside_body, inside_body_message

    eq = find_equilibrium(cfg)
    deep = cfg.with_(asteroid=replace(cfg.asteroid, body_radius=2.0 * eq.R_e))
    valid = replace(eq, reference=eq, field_validity=None)
    assert inside_body_message(deep, valid) is None and check_outside_body(deep, valid) is None
    invalid = replace(valid, field_validity="inside the Brillouin sphere")
    message = inside_body_message(cfg, invalid)
    assert message is not None and message.endswith("is not valid: inside the Brillouin sphere")
    with pytest.raises(ParameterError, match="inside the Brillouin sphere"):
        check_outside_body(cfg, invalid)


def test_a_truth_field_continues_the_chosen_axis_not_the_configs(cfg: Config) -> None:
    """find_equilibrium(config, field model, choice) continues the degree-2 equilibrium of ``choice``:
    on -u the continued R_e points the other way from the config's u one (a field of degree 2 written as
    harmonics: the continuation keeps the degree-2 equilibrium)."""
    from asteroid_hover.core.gravity.harmonics import Harmonics
    from asteroid_hover.core.gravity.mutual import FieldModel

    C = np.zeros((3, 3))
    C[0, 0], C[2, 0], C[2, 2] = 1.0, cfg.asteroid.c20, cfg.asteroid.c22
    field = FieldModel(cfg.asteroid, cfg.spacecraft, field=Harmonics(cfg.asteroid.mu, cfg.asteroid.radius, C,
                                                                      np.zeros((3, 3))))
    assert cfg.equilibrium.axis == "u"
    for axis in ("u", "-u"):
        eq = find_equilibrium(cfg, field, EquilibriumChoice(axis, "outer"))
        assert eq.axis == axis and eq.reference.axis == axis
        assert np.sign(eq.position[0]) == (1.0 if axis == "u" else -1.0)
        assert eq.reference.R_e == find_equilibrium(cfg, Model(cfg.asteroid, cfg.spacecraft),
                                                     EquilibriumChoice(axis, "outer")).R_e


def test_a_continued_equilibrium_says_where_its_field_does_not_hold(cfg: Config) -> None:
    """The same degree-2 field written with a reference radius of 1.5 R_e (C_2m scaled by (R / R')^2):
    the equilibrium does not move, but it now lies inside the series' Brillouin sphere, and says so."""
    from asteroid_hover.core.gravity.harmonics import Harmonics
    from asteroid_hover.core.gravity.mutual import FieldModel

    a = cfg.asteroid
    found = []
    for radius in (a.radius, 1.5 * find_equilibrium(cfg).R_e):
        C = np.zeros((3, 3))
        C[0, 0], C[2, 0], C[2, 2] = 1.0, a.c20 * (a.radius / radius) ** 2, a.c22 * (a.radius / radius) ** 2
        found.append(find_equilibrium(cfg, FieldModel(a, cfg.spacecraft,
                                                      field=Harmonics(a.mu, radius, C, np.zeros((3, 3))))))
    outside, inside = found
    assert inside.R_e == pytest.approx(outside.R_e, rel=1e-10)  # the continuation's xtol is 1e-13 on R / R_e
    assert outside.field_validity is None and "inside the Brillouin sphere" in inside.field_validity


def test_a_continuation_started_at_the_centre_fails_with_the_fields_rule(cfg: Config) -> None:
    """A continuation whose first trial pose is the asteroid's centre (R = 0, where degree 2's plain-float
    rates divide by zero) fails as a failed solve does: a ParameterError naming gravity.model and the
    singular pose, never an arithmetic exception."""
    from asteroid_hover.core.equilibrium import continue_equilibrium
    from asteroid_hover.core.gravity.harmonics import Harmonics
    from asteroid_hover.core.gravity.mutual import FieldModel

    a = cfg.asteroid
    C = np.zeros((3, 3))
    C[0, 0], C[2, 0], C[2, 2] = 1.0, a.c20, a.c22
    field = FieldModel(a, cfg.spacecraft, field=Harmonics(a.mu, a.radius, C, np.zeros((3, 3))))
    eq = find_equilibrium(cfg)
    z_e = eq.z_e.copy()
    z_e[12:15] = 0.0
    with pytest.raises(ParameterError, match=r"^gravity.model: .* does not continue .*ends 0 of the way: the solve "
                                             r"reached a trial pose at \|R\| = 0 m, where the potential is singular"):
        continue_equilibrium(field, replace(eq, z_e=z_e))


def test_a_field_without_an_equilibrium_near_degree_2s_is_refused(cfg: Config) -> None:
    """The paper's u-axis equilibrium (C22 = 0.2) continued into the degree-2 harmonics with C22 = -0.5,
    for which eq 16 has no u-axis root at all (test_negative_tau2_leaves_no_u_axis_equilibrium): the
    homotopy meets the fold where the branch ends, its solves there fail, and the continuation is refused
    saying how far it got, instead of accepting a failed solve as a point of the branch."""
    from asteroid_hover.core.equilibrium import continue_equilibrium
    from asteroid_hover.core.gravity.harmonics import Harmonics
    from asteroid_hover.core.gravity.mutual import FieldModel

    a = cfg.asteroid
    assert radial_roots(Model(replace(a, c22=-0.5), cfg.spacecraft), "u") == []
    C = np.zeros((3, 3))
    C[0, 0], C[2, 0], C[2, 2] = 1.0, a.c20, -0.5
    field = FieldModel(a, cfg.spacecraft, field=Harmonics(a.mu, a.radius, C, np.zeros((3, 3))))
    with pytest.raises(ParameterError, match=r"^gravity.model: the u-axis equilibrium of degree 2 \(R_e = 1156.52 m\) "
                                             r"does not continue into the harmonics field \(it ends 0\.\d+ of the way"):
        continue_equilibrium(field, find_equilibrium(cfg))
