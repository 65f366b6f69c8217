"""The design study's computations (issue 29, round five) against their definitions and the core.

Each test compares the study with an independent path: eq 65's definition of sigma_x, sigma_y,
the full 18-state linearisation instead of the reduced one, the energy-Casimir analysis and the
equilibrium search called directly, a grid's closed form.
"""

from __future__ import annotations

from copy import deepcopy
from pathlib import Path

import numpy as np
import pytest

from asteroid_hover.analysis.energy_casimir import analyse
from asteroid_hover.analysis.verdicts import EC_CERTIFIED, LINEARLY_UNSTABLE
from asteroid_hover.core.equilibrium import find_equilibrium, radial_roots
from asteroid_hover.core.dynamics import Model
from asteroid_hover.core.params import PAPER_GAINS, config_from_dict, load_config
from asteroid_hover.studies import design
from asteroid_hover.studies.batch import StudySpecError
from asteroid_hover.studies.design import (
    _base_value, _map_point, apply_overrides, gain_pair_study, grid_cases, load_base, natural_stability, parse_grid,
    preset_report,
)

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "models" / "paper.toml"


def _sigma(inertia):
    """eq 65: sigma_x = (Izz - Iyy) / Ixx, sigma_y = (Izz - Ixx) / Iyy."""
    ixx, iyy, izz = inertia
    return (izz - iyy) / ixx, (izz - ixx) / iyy


def _inertia_base(mass: float | None):
    """The paper's base with its spacecraft given by the inertia (and ``mass``, or none: the default)."""
    base = deepcopy(load_base(PAPER))
    inertia = config_from_dict(base).spacecraft.inertia
    sc = base["spacecraft"]
    for key in ("ixx_per_mass", "sigma_x", "sigma_y", "mass"):
        sc.pop(key, None)
    sc["inertia"] = list(inertia)
    if mass is not None:
        sc["mass"] = mass
    return base, inertia


@pytest.mark.parametrize("mass", [None, 2000.0])
def test_sigma_overrides_obey_eq_65(mass):
    """A sigma override of an inertia base sets that ratio of eq 65 and keeps the other and Ixx / m,
    with the base's own mass or the default one; ixx_per_mass scales all three moments."""
    base, inertia = _inertia_base(mass)
    m = config_from_dict(base).spacecraft.mass
    sx, sy = _sigma(inertia)
    for name, value in (("sigma_x", sx), ("sigma_y", sy)):
        np.testing.assert_allclose(apply_overrides(base, {name: value}).spacecraft.inertia, inertia, rtol=1e-12)
    got = apply_overrides(base, {"sigma_x": 0.5 * sx}).spacecraft
    assert got.mass == m
    assert _sigma(got.inertia) == pytest.approx((0.5 * sx, sy), rel=1e-12)
    assert got.inertia[0] == pytest.approx(inertia[0], rel=1e-12)
    scaled = apply_overrides(base, {"ixx_per_mass": 3.0 * inertia[0] / m}).spacecraft.inertia
    np.testing.assert_allclose(scaled, 3.0 * np.asarray(inertia), rtol=1e-12)
    # the base-point values the map reports: eq 65 of the inertia, Ixx / m, the asteroid's and the gains'
    cfg = config_from_dict(base)
    assert _base_value(cfg, "sigma_x") == pytest.approx(sx, rel=1e-15)
    assert _base_value(cfg, "sigma_y") == pytest.approx(sy, rel=1e-15)
    assert _base_value(cfg, "ixx_per_mass") == pytest.approx(inertia[0] / m, rel=1e-15)
    assert _base_value(cfg, "mass") == m
    assert _base_value(cfg, "omega") == cfg.asteroid.omega
    assert _base_value(cfg, "eta10") == PAPER_GAINS[10] == cfg.shaping.eta(10)
    assert _base_value(cfg, "sigma_x", base) == pytest.approx(sx, rel=1e-15)  # not in the base: eq 65 again
    assert _base_value(cfg, "omega", {"asteroid": {"omega": 1e-3}}) == 1e-3  # the base's own entry first


@pytest.mark.parametrize("axis, shaped", [("u", False), ("-u", False), ("u", True)])
def test_natural_stability_agrees_with_the_core(axis, shaped):
    """The study's verdicts are the core's: the equilibrium and its roots, the energy-Casimir
    analysis, and the largest real part, here from the full 18-state Jacobian (the reduction
    removes only the six Casimir directions, whose eigenvalues are 0)."""
    base = deepcopy(load_base(PAPER))
    base["equilibrium"] = {"axis": axis}
    cfg = config_from_dict(base)
    shaping = cfg.shaping if shaped else None
    got = natural_stability(cfg, shaping)
    model = Model(cfg.asteroid, cfg.spacecraft)
    eq = find_equilibrium(cfg)
    ec = analyse(model, eq, shaping)
    assert got["R_e"] == eq.R_e and got["n_roots"] == len(radial_roots(model, axis))
    assert got["energy_casimir_stable"] is bool(ec.stable)
    assert got["violated"] == " ".join(ec.violated)
    assert got["min_tangent_eigenvalue"] == min(ec.tangent_eigenvalues)
    assert got["n_nonpositive"] == int(np.sum(ec.tangent_eigenvalues <= 0))  # decided far from round-off
    if not shaped:
        A, _ = model.jacobian(eq.z_e)
        full = np.linalg.eigvals(A).real.max()
        assert got["max_real_part"] == pytest.approx(full, rel=1e-6)
        assert got["linear_verdict"] == LINEARLY_UNSTABLE and got["region"] == LINEARLY_UNSTABLE
        assert got["n_nonpositive"] > 0 and not got["energy_casimir_stable"]
    else:
        assert got["energy_casimir_stable"] and got["region"] == EC_CERTIFIED and got["n_nonpositive"] == 0
        assert got["max_real_part"] <= 1e-9 * np.sqrt(cfg.asteroid.mu / eq.R_e ** 3)


def test_map_points_without_a_body_or_an_equilibrium():
    """A sigma pair without a rigid body is non-physical; an axis without a root of eq 16 has no equilibrium;
    both with the core's message, and a physical point with an empty note."""
    base = deepcopy(load_base(PAPER))
    rec = _map_point({"sigma_y": 1.0}, {"base": base})
    assert rec == {"region": "non-physical", "note": "spacecraft.sigma_y: must differ from 1 (eq 65 has no solution)"}
    base["equilibrium"] = {"axis": "v"}
    rec = _map_point({"c22": 0.2, "omega": 6e-4}, {"base": base})
    assert rec["region"] == "no equilibrium" and rec["note"].startswith("equilibrium.axis: no relative equilibrium")
    assert set(rec) == {"region", "note"}
    rec = _map_point({"c22": 0.05, "omega": 6e-4}, {"base": base})
    assert rec["note"] == "" and rec["region"] == LINEARLY_UNSTABLE


#: A study's case limit in these tests (the rules read the module's limit when they run).
LIMIT = 32


@pytest.fixture
def limit(monkeypatch):
    monkeypatch.setattr(design, "MAX_CASES", LIMIT)
    return LIMIT


def test_parse_grid_forms_and_rules(limit):
    """Linear and geometric ranges (their closed forms), value lists, dotted names, and each rule."""
    assert parse_grid("omega=1e-4:1e-2:3:log") == ("omega", pytest.approx([1e-4, 1e-3, 1e-2], rel=1e-14))
    assert parse_grid(" sigma_x = 0:1:3:lin ") == ("sigma_x", [0.0, 0.5, 1.0])
    assert parse_grid("spacecraft.sigma_y=0.25, -0.5,") == ("sigma_y", [0.25, -0.5])
    assert parse_grid("mu=94:94:1") == ("mu", [94.0])
    for spec, words in (("sigma_x", "expected NAME=START:STOP:N"),
                        ("sigma_x=0:1:2.5", "the number of points must be an integer, got '2.5'"),
                        ("sigma_x=0:1:-1", "empty grid (N = -1; need N >= 1)"),
                        (f"sigma_x=0:1:{limit + 1}", f"N = {limit + 1} points, more than a study's limit of {limit}"),
                        ("omega=0:1e-3:3:log", "a log grid needs START, STOP > 0"),
                        ("omega=1e-3:-1:3:log", "a log grid needs START, STOP > 0"),
                        ("sigma_x=a:1:3", "grid sigma_x: cannot read 'a'"),
                        ("sigma_x=0.1,x", "grid sigma_x: cannot read 'x' in '0.1,x'"),
                        ("sigma_x=0.1,0.1", "grid sigma_x: duplicate values"),
                        ("sigma_x=0.1,inf", "grid sigma_x: values must be finite, got inf"),
                        ("sigma_x=,", "grid sigma_x: empty grid (no values)")):
        with pytest.raises(StudySpecError) as err:
            parse_grid(spec)
        assert words in str(err.value), (spec, str(err.value))
    assert len(parse_grid(f"sigma_x=0:1:{limit}")[1]) == limit  # the limit itself is allowed


def test_grid_cases_order_and_rules(limit):
    """The Cartesian product, first axis slowest; a parameter given twice (short and dotted), a
    product over the limit, and a value the base's rules refuse are errors; sigma values pass on
    to the study (a sigma pair is judged as a pair)."""
    base = load_base(PAPER)
    cases = grid_cases({"asteroid.omega": [1e-4, 2e-4], "sigma_x": [0.1, 0.2, 5.0]}, base)
    assert cases == [{"omega": o, "sigma_x": s} for o in (1e-4, 2e-4) for s in (0.1, 0.2, 5.0)]
    with pytest.raises(StudySpecError, match="a parameter is given twice"):
        grid_cases({"omega": [1e-4], "asteroid.omega": [2e-4]})
    with pytest.raises(StudySpecError, match=f"grid: 4 x 9 = 36 points, more than a study's limit of {limit}"):
        grid_cases({"mu": [1, 2, 3, 4], "omega": list(range(1, 10))})
    assert len(grid_cases({"mu": [1, 2, 3, 4], "omega": list(range(1, 9))})) == limit
    with pytest.raises(StudySpecError, match=r"grid mass: value -1.0 is invalid: spacecraft.mass"):
        grid_cases({"mass": [1.0, -1.0]}, base)
    assert grid_cases({"sigma_y": [1.0]}, base) == [{"sigma_y": 1.0}]


def test_gain_pair_grid_is_zero_and_decades_of_the_reference(limit):
    """Each gain of a pair runs over 0 and n values, geometric from 10^d0 to 10^d1 times its base
    value, or the paper's when the base has none; the pairs in order, the other gains untouched."""
    base = deepcopy(load_base(PAPER))
    base["shaping"]["eta10"] = -0.02  # a negative base value: its magnitude is the reference
    del base["shaping"]["eta11"]  # none: the paper's value
    study = gain_pair_study(base, [("eta10", "eta11"), ("shaping.eta2", "eta3")], n=3, decades=(-2.0, 1.0))
    assert len(study.cases) == 2 * 4 * 4 == limit  # the limit itself is allowed
    first = study.cases[:16]
    assert {c["pair"] for c in first} == {"eta10:eta11"} and {c["pair"] for c in study.cases[16:]} == {"eta2:eta3"}
    assert set(first[0]) == {"pair", "eta10", "eta11"}
    e10 = sorted({c["eta10"] for c in first})
    e11 = sorted({c["eta11"] for c in first})
    assert e10 == pytest.approx([0.0, 0.02e-2, 0.02 * 10 ** -0.5, 0.2], rel=1e-12)
    assert e11 == pytest.approx([0.0] + [PAPER_GAINS[11] * 10 ** e for e in (-2.0, -0.5, 1.0)], rel=1e-12)
    assert [c["eta10"] for c in first[:4]] == [0.0] * 4  # first gain slowest
    assert study.context["base"] == base and study.context["study"] == "gain-pairs"
    for kwargs, words in (({"n": 1}, "--points must be >= 2, got 1"),
                          ({"decades": (1.0, 1.0)}, "the decade range must increase"),
                          ({"pairs": []}, "no gain pair given"),
                          ({"pairs": [("eta2", "shaping.eta2")]}, "a pair needs two different gains, got eta2:eta2"),
                          ({"pairs": [("eta2", "eta4")]}, "unknown parameter 'eta4'"),
                          ({"n": 5}, f"1 pair(s) of 6 x 6 points are more than a study's limit of {limit}")):
        args = {"pairs": [("eta2", "eta3")], "n": 3, **kwargs}
        with pytest.raises(StudySpecError) as err:
            gain_pair_study(base, **args)
        assert words in str(err.value), (kwargs, str(err.value))


def test_preset_rows_are_the_core_at_each_root():
    """Each preset row is natural_stability of that root, R_e over the body's radius its ratio,
    and the shaped verdict natural_stability with the preset's gains."""
    path = ROOT / "models" / "asteroids" / "eros.toml"
    cfg = load_config(path)
    rows = preset_report([path], axes=("u", "v"))
    model = Model(cfg.asteroid, cfg.spacecraft)
    for axis in ("u", "v"):
        roots = radial_roots(model, axis)
        mine = [r for r in rows if r["axis"] == axis]
        assert [r["root"] for r in mine] == list(range(len(roots))) and roots
        for r, R in zip(mine, roots):
            assert r["preset"] == "eros" and r["R_e"] == pytest.approx(R, rel=1e-12)
            assert r["R_e_over_body_radius"] == pytest.approx(R / cfg.asteroid.body_radius, rel=1e-12)
            assert r["inside_body"] is bool(R < cfg.asteroid.body_radius)
            c = config_from_dict({**load_base(path), "equilibrium": {"axis": axis, "root": r["root"]}})
            natural, shaped = natural_stability(c), natural_stability(c, c.shaping)
            assert r["region"] == natural["region"] and r["max_real_part"] == natural["max_real_part"]
            assert r["ec_stable_with_shaping"] is shaped["energy_casimir_stable"]
            assert r["energy_casimir_with_shaping"] == shaped["energy_casimir"]
            assert r["linear_verdict_with_shaping"] == shaped["linear_verdict"]
