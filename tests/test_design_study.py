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
from asteroid_hover.analysis.linear import LinearAnalysis
from asteroid_hover.analysis.verdicts import EC_CERTIFIED, LINEARLY_UNSTABLE, SPECTRALLY_STABLE
from asteroid_hover.core.equilibrium import find_equilibrium, radial_roots
from asteroid_hover.core.dynamics import Model
from asteroid_hover.core.params import PAPER_GAINS, config_from_dict, load_config
from asteroid_hover.studies import design
from asteroid_hover.studies.batch import StudySpecError
from asteroid_hover.studies.design import (
    _base_value, _map_point, apply_overrides, gain_pair_chunk, gain_pair_study, grid_cases, load_base, natural_stability, parse_grid,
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
    assert _base_value(cfg, "sigma_x") == pytest.approx(sx, rel=1e-14)
    assert _base_value(cfg, "sigma_y") == pytest.approx(sy, rel=1e-14)
    assert _base_value(cfg, "ixx_per_mass") == pytest.approx(inertia[0] / m, rel=1e-14)
    assert _base_value(cfg, "mass") == m
    assert _base_value(cfg, "omega") == cfg.asteroid.omega
    assert _base_value(cfg, "eta10") == PAPER_GAINS[10] == cfg.shaping.eta(10)
    assert _base_value(cfg, "sigma_x", base) == pytest.approx(sx, rel=1e-14)  # not in the base: eq 65 again
    assert _base_value(cfg, "omega", {"asteroid": {"omega": 1e-3}}) == 1e-3  # the base's own entry first
    assert _base_value(cfg, "mass", {"asteroid": {}}) == m  # a base without the section: the config's


def test_overrides_of_a_section_the_base_lacks():
    """A gain of a base without ``[shaping]`` is set in a new section (the other gains 0); the
    config says it comes from a study case unless told."""
    base = deepcopy(load_base(PAPER))
    del base["shaping"]
    cfg = apply_overrides(base, {"eta10": 0.02})
    assert cfg.shaping.eta(10) == 0.02 and cfg.shaping.eta(11) == 0.0
    assert cfg.source == "<study case>" and apply_overrides(base, {}, source="x.toml").source == "x.toml"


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
    assert got["energy_casimir"] == ec.status and got["energy_casimir_margin"] == ec.margin
    # the stability analysis's own path (LinearAnalysis, the `stability` command's)
    case = LinearAnalysis(cfg).case("shaping" if shaped else "uncontrolled")
    assert got["linear_verdict"] == case.linear_verdict and got["verdict"] == case.verdict[0]
    assert got["max_real_part"] == pytest.approx(case.max_real_part, rel=1e-9, abs=1e-12 * np.abs(
        case.eigenvalues_reduced).max())
    if not shaped:
        A, _ = model.jacobian(eq.z_e)
        full = np.linalg.eigvals(A).real.max()
        assert got["max_real_part"] == pytest.approx(full, rel=1e-6)
        assert got["linear_verdict"] == LINEARLY_UNSTABLE and got["region"] == LINEARLY_UNSTABLE
        assert got["n_nonpositive"] > 0 and not got["energy_casimir_stable"]
    else:
        assert got["energy_casimir_stable"] and got["region"] == EC_CERTIFIED and got["n_nonpositive"] == 0
        # no dissipation: the certified loop's spectrum lies on the imaginary axis within its bounds
        assert got["linear_verdict"] == SPECTRALLY_STABLE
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
                        ("sigma_x=,", "grid sigma_x: empty grid (no values)"),
                        ("omega=1e-3:0:3:log", "a log grid needs START, STOP > 0"),
                        ("sigma_x=0:1:3=4", "grid sigma_x: the number of points must be an integer, got '3=4'"),
                        ("sigma_x=0.1=0.2", "grid sigma_x: cannot read '0.1=0.2'"),
                        ("sigma_z=1", "unknown parameter 'sigma_z' (known: mu, c20, c22, radius, omega, mass,")):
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
    with pytest.raises(StudySpecError, match="^grid: no parameter to vary$"):
        grid_cases({})
    with pytest.raises(StudySpecError, match="^grid omega: duplicate values$"):
        grid_cases({"omega": [1e-4, 1e-4]})
    with pytest.raises(StudySpecError, match="^grid mass: value -1.0"):  # checked after a sigma axis too
        grid_cases({"sigma_x": [0.1], "mass": [-1.0]}, base)
    with pytest.raises(StudySpecError, match="^grid: a parameter is given twice$"):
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
    assert study.name == "gain-study" and study.runner is gain_pair_chunk
    assert len(gain_pair_study(base, [("eta2", "eta3")], n=2).cases) == 9  # n = 2 is allowed
    for kwargs, words in (({"n": 1}, "gain-study: --points must be >= 2, got 1"),
                          ({"decades": (1.0, 1.0)}, "gain-study: the decade range must increase"),
                          ({"pairs": []}, "gain-study: no gain pair given"),
                          ({"pairs": [("mu", "eta2")]}, "unknown parameter 'mu' (known: eta2, eta3,"),
                          ({"pairs": [("eta2", "shaping.eta2")]}, "gain-study: a pair needs two different gains, got eta2:eta2"),
                          ({"pairs": [("eta2", "eta4")]}, "unknown parameter 'eta4'"),
                          ({"n": 5}, f"gain-study: 1 pair(s) of 6 x 6 points are more than a study's limit of {limit}")):
        args = {"pairs": [("eta2", "eta3")], "n": 3, **kwargs}
        with pytest.raises(StudySpecError) as err:
            gain_pair_study(base, **args)
        assert str(err.value).startswith(words), (kwargs, str(err.value))


def test_gain_pair_default_points():
    """The documented default: 41 values per gain, plus 0."""
    assert len(gain_pair_study(load_base(PAPER), [("eta2", "eta3")]).cases) == 42 * 42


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


def test_preset_report_of_the_folder_a_rootless_axis_and_no_gains(tmp_path):
    """Without paths, every preset of the folder; an axis where eq 16 has no root gives one row
    saying so; a file without gains has no shaped verdict."""
    from asteroid_hover.io import PRESET_DIR

    rows = preset_report(axes=("u",))
    assert [r["preset"] for r in rows] == sorted(p.stem for p in PRESET_DIR.glob("*.toml"))
    assert all(r["ec_stable_with_shaping"] is True for r in rows)
    text = PAPER.read_text()
    start = text.index("[shaping]")
    (tmp_path / "bare.toml").write_text(text[:start] + text[text.index("[dissipation]"):])
    assert load_config(tmp_path / "bare.toml").shaping.is_zero
    rows = preset_report([tmp_path / "bare.toml", PAPER], axes=("v", "u"))
    assert [(r["preset"], r["axis"], r["root"]) for r in rows] == [("bare", "v", None), ("bare", "u", 0),
                                                                   ("paper", "v", None), ("paper", "u", 0)]
    assert rows[0]["region"] == "no equilibrium" and np.isnan(rows[0]["R_e"]) and not radial_roots(
        Model(load_config(PAPER).asteroid, load_config(PAPER).spacecraft), "v")
    assert set(rows[0]) == {"preset", "axis", "root", "R_e", "region"}
    bare = rows[1]
    assert bare["ec_stable_with_shaping"] is bare["energy_casimir_with_shaping"] is None
    assert bare["linear_verdict_with_shaping"] is None and rows[3]["ec_stable_with_shaping"] is True


@pytest.mark.parametrize("gravity", ["ellipsoid", "harmonics"])
def test_preset_report_continues_each_root_into_a_field(gravity):
    """With ``gravity``, each degree-2 root is continued into that field: the row is the field's
    equilibrium (the core's, found directly), its degree-2 start and the shift between them, and
    the field's validity there (Eros's outer v root lies inside the harmonics' Brillouin sphere);
    a root that does not continue is reported with the core's reason."""
    from dataclasses import replace

    from asteroid_hover.core.params import EquilibriumChoice, ParameterError
    from asteroid_hover.core.setup import Setup

    path = ROOT / "models" / "asteroids" / "eros.toml"
    cfg = load_config(path)
    field = cfg.with_(gravity=cfg.gravity.with_model(gravity, "test"))
    rows = preset_report([path], axes=("u", "v"), gravity=gravity)
    model = Model(cfg.asteroid, cfg.spacecraft)
    expected = [(a, i, R) for a in ("u", "v") for i, R in enumerate(radial_roots(model, a))]
    assert [(r["axis"], r["root"]) for r in rows] == [(a, i) for a, i, _ in expected]
    continued = 0
    for r, (axis, i, R2) in zip(rows, expected):
        assert r["gravity"] == gravity and r["R_e_degree2"] == pytest.approx(R2, rel=1e-12)
        choice = replace(field, equilibrium=EquilibriumChoice(axis=axis, root=i))
        try:
            eq = Setup.from_config(choice).equilibrium
        except ParameterError as exc:
            assert r["region"] == "not continued" and np.isnan(r["R_e"]) and r["field_validity"] == str(exc)
            continue
        continued += 1
        assert r["R_e"] == pytest.approx(eq.R_e, rel=1e-12) and r["shift"] == pytest.approx(eq.R_e - R2, rel=1e-9)
        assert r["inside_body"] is (eq.field_validity is not None) and r["field_validity"] == eq.field_validity
        assert r["region"] == natural_stability(Setup.from_config(choice))["region"]
    assert continued >= 2
    if gravity == "harmonics":
        assert any(r["field_validity"] is not None and r["region"] != "not continued" for r in rows)
    with pytest.raises(ParameterError, match=r"^--gravity \(eros\) nosuch: gravity.model: must be one of"):
        preset_report([path], gravity="nosuch")


def test_preset_report_without_presets(tmp_path, monkeypatch):
    """An empty preset folder is an error naming it."""
    monkeypatch.setattr(design, "PRESET_DIR", tmp_path)
    with pytest.raises(StudySpecError, match=f"^presets: no parameter files found in {tmp_path}$"):
        preset_report()
