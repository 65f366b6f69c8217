"""Parameter files and their validation (issue 2, "Parameters")."""

from __future__ import annotations

import copy
from dataclasses import replace
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from asteroid_hover.core.params import (
    Config,
    ParameterError,
    Shaping,
    Spacecraft,
    config_from_dict,
    load_config,
)

PAPER = Path(__file__).resolve().parents[1] / "models" / "paper.toml"


@pytest.fixture(scope="module")
def paper_dict() -> dict[str, Any]:
    """The parsed paper file, to be copied and modified by the tests."""
    with PAPER.open("rb") as fh:
        return tomllib.load(fh)


def _modified(base: dict[str, Any], section: str, **changes: Any) -> dict[str, Any]:
    """A deep copy of ``base`` with keys of one section replaced (None deletes a key)."""
    data = copy.deepcopy(base)
    table = data.setdefault(section, {})
    for key, value in changes.items():
        if value is None:
            table.pop(key, None)
        else:
            table[key] = value
    return data


# ------------------------------------------------------------------ the paper's file
def test_paper_file_holds_eqs_62_to_67() -> None:
    cfg = load_config(PAPER)
    a, s = cfg.asteroid, cfg.spacecraft
    assert (a.mu, a.c20, a.c22, a.radius, a.omega) == (94.0, -0.2, 0.2, 500.0, 2.9089e-4)
    assert a.tau0 == pytest.approx(-50000.0, rel=1e-15)  # eq 63
    assert a.tau2 == pytest.approx(50000.0, rel=1e-15)
    assert s.mass == 5000.0
    assert s.inertia == pytest.approx((2.5e5, 1.25e5, 2e5), rel=1e-15)
    assert cfg.equilibrium.axis == "u"
    # eq 66 on the diagonal of W (eqs 45-48), nothing else.
    expected = np.zeros((12, 12))
    for k, eta in {2: 1e-4, 3: 1e-4, 6: 1e-4, 10: 0.01, 11: 1e-4, 12: 1e-4}.items():
        expected[k - 1, k - 1] = eta
    np.testing.assert_array_equal(cfg.shaping.W, expected)
    assert cfg.initial.rotation_deg == (0.0, 0.0, 10.0)
    assert cfg.initial.position_offset == (0.0, 0.03, 0.03)


def test_from_sigma_gives_the_inertia_of_eq_65() -> None:
    s = Spacecraft.from_sigma(5000.0, 50.0, 0.3, -0.4)
    Ixx, Iyy, Izz = s.inertia
    assert Ixx == pytest.approx(2.5e5, rel=1e-15)
    assert Iyy == pytest.approx(1.25e5, rel=1e-15)
    assert Izz == pytest.approx(2e5, rel=1e-15)
    # and eq 65 read forwards
    assert (Izz - Iyy) / Ixx == pytest.approx(0.3, rel=1e-14)
    assert (Izz - Ixx) / Iyy == pytest.approx(-0.4, rel=1e-14)


def test_inertia_form_equals_sigma_form(paper_dict: dict[str, Any]) -> None:
    data = _modified(paper_dict, "spacecraft", ixx_per_mass=None, sigma_x=None, sigma_y=None,
                     inertia=[250000.0, 125000.0, 200000.0])
    from_inertia, from_sigma = config_from_dict(data).spacecraft, load_config(PAPER).spacecraft
    assert from_inertia.mass == from_sigma.mass
    # eq 65 solved in floating point: Iyy = Ixx (1 - sigma_x)/(1 - sigma_y) is off by an ulp.
    assert from_inertia.inertia == pytest.approx(from_sigma.inertia, rel=1e-15)


def test_configs_compare_by_value() -> None:
    assert load_config(PAPER) == load_config(PAPER)
    assert load_config(PAPER) != load_config(PAPER).with_(shaping=Shaping())


def test_missing_sections_take_documented_defaults() -> None:
    cfg = config_from_dict({})
    assert cfg == Config(source="<dict>")
    assert cfg.asteroid.mu == 94.0 and cfg.spacecraft.inertia == (250000.0, 125000.0, 200000.0)
    assert cfg.shaping.is_zero
    assert cfg.dissipation.law == "none"


def test_W_blocks_fill_the_symmetric_matrix_of_eq_39(paper_dict: dict[str, Any]) -> None:
    W_aR = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]]
    data = _modified(paper_dict, "shaping", W_aR=W_aR)
    W = config_from_dict(data).shaping.W
    # eq 39: W_aR sits in the (R, alpha) block, its transpose in (alpha, R).
    np.testing.assert_array_equal(W[9:12, 0:3], W_aR)
    np.testing.assert_array_equal(W[0:3, 9:12], np.transpose(W_aR))
    np.testing.assert_array_equal(W, W.T)


# ------------------------------------------------------------------ validation errors
# (section, changes, words the message must contain: the field and the rule)
_INVALID = [
    ("asteroid", {"mu": 0.0}, ["asteroid.mu", "> 0"]),
    ("asteroid", {"mu": -94.0}, ["asteroid.mu", "> 0"]),
    ("asteroid", {"omega": 0.0}, ["asteroid.omega", "> 0"]),
    ("asteroid", {"radius": -500.0}, ["asteroid.radius", "> 0"]),
    ("spacecraft", {"mass": 0.0}, ["spacecraft.mass", "> 0"]),
    ("spacecraft", {"mass": -1.0}, ["spacecraft.mass", "> 0"]),
    ("asteroid", {"mu": float("inf")}, ["asteroid.mu", "finite"]),
    ("asteroid", {"c20": float("nan")}, ["asteroid.c20", "finite"]),
    ("asteroid", {"c22": "big"}, ["asteroid.c22", "number"]),
    ("shaping", {"eta10": float("inf")}, ["shaping.eta10", "finite"]),
    ("asteroid", {"density": 2000.0}, ["asteroid.density", "unknown key"]),
    ("spacecraft", {"Ixx": 1.0}, ["spacecraft.Ixx", "unknown key"]),
    ("shaping", {"eta13": 1.0}, ["shaping.eta13", "unknown key"]),
    ("dissipation", {"damping": 1.0}, ["dissipation.damping", "unknown key"]),
    ("equilibrium", {"index": 0}, ["equilibrium.index", "unknown key", "(allowed: axis, root)"]),
    ("initial", {"offset": 1.0}, ["initial.offset", "unknown key"]),
    ("spacecraft", {"inertia": [1.0, 1.0, 1.0]}, ["spacecraft.ixx_per_mass", "either inertia"]),  # the first of 3
    ("spacecraft", {"inertia": [1.0, 1.0, 1.0], "ixx_per_mass": None, "sigma_x": None},
     ["spacecraft.sigma_y", "either inertia"]),
    ("spacecraft", {"sigma_x": None, "sigma_y": None}, ["spacecraft.sigma_x", "required"]),
    ("spacecraft", {"sigma_y": None}, ["spacecraft.sigma_y", "required"]),
    # Iyy = Ixx (1 - 2)/(1 + 0.4) < 0
    ("spacecraft", {"sigma_x": 2.0}, ["spacecraft.sigma_x, sigma_y", "non-physical"]),
    # positive moments, but Ixx > Iyy + Izz (sigma_y < -1)
    ("spacecraft", {"sigma_y": -1.5}, ["spacecraft.sigma_x, sigma_y", "non-physical", "triangle"]),
    ("spacecraft", {"sigma_y": 1.0}, ["spacecraft.sigma_y", "differ from 1"]),
    ("spacecraft", {"ixx_per_mass": 0.0}, ["spacecraft.ixx_per_mass", "> 0"]),
    ("equilibrium", {"axis": "w"}, ["equilibrium.axis", "one of"]),
    ("equilibrium", {"root": "inner"}, ["equilibrium.root"]),
    ("equilibrium", {"root": True}, ["equilibrium.root", "integer"]),  # a TOML boolean is no index
    ("shaping", {"W_aa": [[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "eta2": None, "eta3": None},
     ["shaping.W_aa", "symmetric"]),
    ("shaping", {"W_RR": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}, ["shaping.W_RR", "either", "eta10"]),
    ("shaping", {"W_aa": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "eta2": None},
     ["shaping.W_aa", "either W_aa or eta3"]),
    ("dissipation", {"law": "magic"}, ["dissipation.law", "one of"]),
    ("dissipation", {"eta13_base": 0.01}, ["dissipation.eta13_base", "<= 0"]),
    # the robust law's gains: the same rule data (params.RULES) as the other fields
    ("dissipation", {"robust_damping_v": [1.0, -1.0, 1.0]}, ["dissipation.robust_damping_v[2]", ">= 0"]),
    ("dissipation", {"observer_l1": 0.0}, ["dissipation.observer_l1", "> 0"]),
    ("dissipation", {"observer_l2": 1e9}, ["dissipation.observer_l2", "<= 1e+06"]),
    ("dissipation", {"dob_force": -1e-4}, ["dissipation.dob_force", "> 0"]),
    ("initial", {"state": [0.0] * 17}, ["initial.state", "18"]),
    ("initial", {"state": [0.0] * 17 + [float("nan")]}, ["initial.state[18]", "finite"]),
    ("initial", {"rate_scale": float("inf")}, ["initial.rate_scale", "finite"]),
    ("dissipation", {"eta13_growth": 0.0}, ["dissipation.eta13_growth", "> 0"]),
    ("dissipation", {"eta13_time": 0.0}, ["dissipation.eta13_time", "> 0"]),
    ("dissipation", {"epsilon": -1e-9}, ["dissipation.epsilon", ">= 0"]),
    ("dissipation", {"law": 1}, ["dissipation.law", "one of", "got 1"]),
    ("equilibrium", {"axis": 2}, ["equilibrium.axis", "one of", "got 2"]),
    ("equilibrium", {"root": 1.5}, ["equilibrium.root", "integer", "got 1.5"]),
    ("spacecraft", {"sigma_x": "0.4"}, ["spacecraft.sigma_x", "number"]),
    ("spacecraft", {"sigma_y": float("nan")}, ["spacecraft.sigma_y", "finite"]),
    ("spacecraft", {"mass": "5t"}, ["spacecraft.mass", "number", "got '5t'"]),
    ("asteroid", {"mu": 10**400}, ["asteroid.mu", "finite", "got an integer of 1329 bits"]),
    ("asteroid", {"body_radius": 0.0}, ["asteroid.body_radius", "> 0"]),
    ("asteroid", {"body_radius": 2e10}, ["asteroid.body_radius", "<= 1e+10"]),
    ("initial", {"rotation_deg": 10.0}, ["initial.rotation_deg", "a list of 3 numbers", "got 10.0"]),
    ("initial", {"position_offset": "0.03"}, ["initial.position_offset", "a list of 3 numbers"]),
    ("shaping", {"W_ab": [[1.0, 0.0, float("inf")], [0.0] * 3, [0.0] * 3]}, ["shaping.W_ab[1][3]", "finite"]),
    ("shaping", {"eta10": -2e15}, ["shaping.W (largest |entry|)", "within +-1e+15", "got 2e+15"]),
    # the truth environment's sections (docs/environment.md)
    ("sun", {"orbit": "elliptic"}, ["sun.orbit", "one of", "'elliptic'"]),
    ("sun", {"source": "spice"}, ["sun.source", "'ephemeris' or 'input'", "'spice'"]),
    ("sun", {"semi_major_axis_au": 0.0}, ["sun.semi_major_axis_au", "> 0"]),
    ("sun", {"orbit": "keplerian", "eccentricity": 1.0}, ["sun.eccentricity", ">= 0 and < 1", "got 1"]),
    ("sun", {"orbit": "keplerian", "eccentricity": -1e-9}, ["sun.eccentricity", ">= 0 and < 1"]),
    ("sun", {"eccentricity": 0.1}, ["sun.eccentricity", "circular orbit has 0", "keplerian"]),
    ("sun", {"eccentricity": "0"}, ["sun.eccentricity", "number"]),
    ("sun", {"node_deg": float("nan")}, ["sun.node_deg", "finite"]),
    ("sun", {"pole_latitude_deg": 90.5}, ["sun.pole_latitude_deg", "within +-90", "got 90.5"]),
    ("sun", {"pole_latitude_deg": -90.5}, ["sun.pole_latitude_deg", "within +-90"]),
    ("sun", {"pole_latitude_deg": "north"}, ["sun.pole_latitude_deg", "number"]),
    ("srp", {"enabled": 1}, ["srp.enabled", "true or false"]),
    ("srp", {"area_m2": 0.0}, ["srp.area_m2", "> 0"]),
    ("srp", {"reflectivity": 2.01}, ["srp.reflectivity", ">= 0 and <= 2", "got 2.01"]),
    ("srp", {"reflectivity": -0.01}, ["srp.reflectivity", ">= 0 and <= 2"]),
    ("srp", {"reflectivity": "white"}, ["srp.reflectivity", "number"]),
    ("srp", {"centre_of_pressure_m": [0.0, 0.0]}, ["srp.centre_of_pressure_m", "3 numbers"]),
    ("srp", {"flux_w_m2": -1361.0}, ["srp.flux_w_m2", "> 0"]),
    ("tide", {"enabled": "yes"}, ["tide.enabled", "true or false"]),
    ("shadow", {"enabled": 0}, ["shadow.enabled", "true or false"]),
    ("shadow", {"model": "cone"}, ["shadow.model"]),
    ("design", {"gravity": "point"}, ["design.gravity", "one of", "'point'"]),
]


@pytest.mark.parametrize(("section", "changes", "words"), _INVALID,
                         ids=[f"{s}-{'-'.join(c)}" for s, c, _ in _INVALID])
def test_invalid_values_name_the_field(paper_dict: dict[str, Any], section: str,
                                       changes: dict[str, Any], words: list[str]) -> None:
    with pytest.raises(ParameterError) as info:
        config_from_dict(_modified(paper_dict, section, **changes))
    assert str(info.value).startswith(words[0]) and "\n" not in str(info.value), str(info.value)
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize(("inertia", "words"), [
    ([250000.0, 125000.0, 400000.0], ["spacecraft.inertia", "triangle", "Izz"]),
    ([1.0, 3.0, 1.0], ["spacecraft.inertia", "triangle", "Iyy"]),
    # beyond the triangle by 1e-9 relative: far above the round-off margin (1e-12 of the sum)
    ([1.0, 2.0, 3.0 * (1 + 1e-9)], ["spacecraft.inertia", "triangle", "Izz"]),
    ([0.0, 1.0, 1.0], ["spacecraft.inertia", "Ixx", "> 0"]),
    ([1.0, float("nan"), 1.0], ["spacecraft.inertia[2]", "finite"]),
    ([1.0, 1.0], ["spacecraft.inertia", "3 numbers"]),
])
def test_invalid_inertia(paper_dict: dict[str, Any], inertia: list[float], words: list[str]) -> None:
    data = _modified(paper_dict, "spacecraft", ixx_per_mass=None, sigma_x=None, sigma_y=None, inertia=inertia)
    with pytest.raises(ParameterError) as info:
        config_from_dict(data)
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize("mass, words", [(0.0, "> 0"), (-1.0, "> 0"), (2e12, "<= 1e+12"), ("5t", "number")])
def test_an_invalid_mass_is_named_in_every_form(paper_dict: dict[str, Any], mass: Any, words: str) -> None:
    """[spacecraft] mass is checked, and named first, whether the moments are given as inertia, in the
    sigma form or left at their defaults, and when a Spacecraft is built directly."""
    forms = {"inertia": dict(ixx_per_mass=None, sigma_x=None, sigma_y=None, inertia=[2.5e5, 1.25e5, 2e5]),
             "sigma": {}, "defaults": dict(ixx_per_mass=None, sigma_x=None, sigma_y=None)}
    for name, changes in forms.items():
        with pytest.raises(ParameterError, match=r"^spacecraft.mass: must be ") as info:
            config_from_dict(_modified(paper_dict, "spacecraft", mass=mass, **changes))
        assert words in str(info.value), (name, str(info.value))
    with pytest.raises(ParameterError, match=r"^spacecraft.mass: must be "):
        Spacecraft(mass=mass)


def test_degenerate_inertia_on_the_triangle_is_accepted() -> None:
    # A flat plate: Izz = Ixx + Iyy exactly is physical (limit of the inequality).
    assert Spacecraft(mass=1.0, inertia=(1.0, 2.0, 3.0)).inertia == (1.0, 2.0, 3.0)


def test_unknown_section(paper_dict: dict[str, Any]) -> None:
    data = copy.deepcopy(paper_dict)
    data["thrusters"] = {"count": 8}
    with pytest.raises(ParameterError, match=r"^thrusters: unknown section \(allowed: ") as info:
        config_from_dict(data)
    allowed = str(info.value).split("(allowed: ")[1].rstrip(")").split(", ")
    assert set(paper_dict) | {"scenario", "design"} <= set(allowed) and "thrusters" not in allowed


def test_section_must_be_a_table(paper_dict: dict[str, Any]) -> None:
    data = copy.deepcopy(paper_dict)
    data["asteroid"] = 94.0
    with pytest.raises(ParameterError, match=r"^asteroid: must be a table"):
        config_from_dict(data)
    with pytest.raises(ParameterError, match=r"^scenario: must be a table of tables"):
        config_from_dict({**paper_dict, "scenario": 5})


def test_non_finite_numbers_in_a_toml_file(tmp_path: Path) -> None:
    # TOML has inf and nan literals; they must not get through.
    path = tmp_path / "bad.toml"
    path.write_text(PAPER.read_text().replace("omega = 2.9089e-4", "omega = inf"))
    with pytest.raises(ParameterError, match=r"asteroid\.omega: must be finite"):
        load_config(path)


def test_missing_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="cannot read"):
        load_config(tmp_path / "nowhere.toml")
    bad = tmp_path / "syntax.toml"
    bad.write_text("[asteroid\nmu = 1\n")
    with pytest.raises(ParameterError, match="invalid TOML"):
        load_config(bad)


def test_shaping_matrix_checks() -> None:
    with pytest.raises(ParameterError, match=r"^shaping\.W: must be 12x12"):
        Shaping(np.zeros((6, 6)))
    A = np.zeros((12, 12))
    A[0, 11] = 1.0
    with pytest.raises(ParameterError, match=r"^shaping\.W: must be symmetric \(eq 39\)$"):
        Shaping(A)
    A[11, 0] = np.nan
    with pytest.raises(ParameterError, match=r"^shaping\.W: entries must be finite$"):
        Shaping(A)


def test_the_symmetry_of_W_is_judged_to_1e_12_of_its_largest_entry() -> None:
    """W must be symmetric (eq 39) up to round-off: an asymmetry up to 1e-12 of max(1, max |W|) (absolute,
    no relative part) is accepted, 1.5 times that refused, for entries below 1 and for entries of 1e3."""
    for size in (0.5, 1e3):
        W = np.diag(np.full(12, size))
        margin = 1e-12 * max(1.0, size)
        for excess, ok in ((0.5 * margin, True), (1.5 * margin, False)):
            A = W.copy()
            A[0, 1], A[1, 0] = size, size + excess
            if ok:
                assert Shaping(A).W[1, 0] == size + excess, (size, excess)
            else:
                with pytest.raises(ParameterError, match=r"^shaping\.W: must be symmetric"):
                    Shaping(A)


def test_docstrings_name_every_dissipation_law():
    """Where a docstring lists the dissipation laws it lists all of them, and the robust law is
    described as what it is (observers), not as integral action."""
    from asteroid_hover.core.controllers import HoveringController
    from asteroid_hover.core.params import DISSIPATION_LAWS, Dissipation
    from asteroid_hover.core.scenarios import Scenario

    for obj in (Dissipation, Scenario, HoveringController):
        doc = obj.__doc__
        for law in DISSIPATION_LAWS:
            assert f'"{law}"' in doc, (obj.__name__, law)
        assert "integral action" not in doc, obj.__name__
    assert "observer" in Dissipation.__doc__ and "observer" in HoveringController.__doc__


# ------------------------------------------------------------------ [gravity] and the design config
def _with_gravity(base: dict[str, Any], **section: Any) -> dict[str, Any]:
    """A deep copy of ``base`` with ``[gravity]`` replaced by ``section`` (the paper's has a density)."""
    data = copy.deepcopy(base)
    data["gravity"] = section
    return data


_GRAVITY_INVALID = [
    ({"model": "sphere"}, ["gravity.model", "one of", "'sphere'"]),
    ({"model": "ellipsoid", "density": 2000.0, "inertia_term": "half"},
     ["gravity.inertia_term", "'full' or 'point_mass'", "'half'"]),
    ({"inertia_term": "full"}, ["gravity.inertia_term", "degree2 is eq 7", "model harmonics"]),
    ({"model": "ellipsoid", "semi_axes": [300.0, 200.0, 0.0]}, ["gravity.semi_axes[3]", "> 0", "got 0"]),
    ({"model": "ellipsoid", "semi_axes": [300.0, 200.0]}, ["gravity.semi_axes", "3 numbers"]),
    ({"model": "ellipsoid", "density": -1.0}, ["gravity.density", "> 0"]),
    ({"model": "ellipsoid", "density": 2000.0, "semi_axes": [3.0, 2.0, 1.0]}, ["gravity.density", "not both"]),
    ({"shape_unit": 0.0}, ["gravity.shape_unit", "> 0"]),
    ({"degree": 0}, ["gravity.degree", "integer 1..40, got 0"]),
    ({"degree": 41}, ["gravity.degree", "integer 1..40, got 41"]),
    ({"degree": True}, ["gravity.degree", "integer 1..40, got True"]),  # a TOML boolean is no integer
    ({"degree": 2.0}, ["gravity.degree", "integer 1..40, got 2.0"]),
    ({"mesh_frequency": 0}, ["gravity.mesh_frequency", "integer 1..400", "got 0"]),
    ({"mesh_frequency": 401}, ["gravity.mesh_frequency", "integer 1..400", "got 401"]),
    ({"model": "harmonics", "coefficients": 3}, ["gravity.coefficients", "a path", "got 3"]),
    ({"model": "polyhedron", "shape": ["a.obj"]}, ["gravity.shape", "a path"]),
    ({"model": "harmonics"}, ["gravity.model", "harmonics needs coefficients"]),
    ({"model": "ellipsoid"}, ["gravity.model", "ellipsoid needs semi_axes or density"]),
    ({"model": "polyhedron"}, ["gravity.model", "polyhedron needs shape", "(semi_axes or density)"]),
]


@pytest.mark.parametrize(("changes", "words"), _GRAVITY_INVALID,
                         ids=[f"gravity-{i}-{'-'.join(c)}" for i, (c, _) in enumerate(_GRAVITY_INVALID)])
def test_invalid_gravity_sections_name_the_field(paper_dict: dict[str, Any], changes: dict[str, Any],
                                                 words: list[str]) -> None:
    with pytest.raises(ParameterError) as info:
        config_from_dict(_with_gravity(paper_dict, **changes))
    assert str(info.value).startswith(words[0]), str(info.value)   # one line, the field first
    for word in words:
        assert word in str(info.value), str(info.value)


@pytest.mark.parametrize("changes", [
    {"degree": 1}, {"degree": 40}, {"mesh_frequency": 1}, {"mesh_frequency": 400},   # the rules' bounds
    {"model": "harmonics", "density": 2000.0, "inertia_term": "full"},
    {"model": "harmonics", "density": 2000.0, "inertia_term": "point_mass"},
    {"model": "ellipsoid", "semi_axes": [300.0, 200.0, 1e-9]},
    {"model": "polyhedron", "shape": "mesh.obj", "shape_unit": 1000.0},
], ids=lambda c: "-".join(f"{k}={v}" for k, v in c.items()))
def test_valid_gravity_sections_are_kept(paper_dict: dict[str, Any], changes: dict[str, Any]) -> None:
    gravity = config_from_dict(_with_gravity(paper_dict, **changes)).gravity
    for key, value in changes.items():
        got = getattr(gravity, key)
        assert (got == tuple(value) if isinstance(value, list) else got == value or key == "shape"), key
    assert gravity.inertia == ("point_mass" if gravity.model == "degree2" else changes.get("inertia_term", "full"))


def test_gravity_paths_are_taken_from_the_config_files_folder(tmp_path: Path, monkeypatch) -> None:
    """Relative ``coefficients`` and ``shape`` paths: from the config file's folder when the config
    is a file, from the working folder otherwise; absolute ones as they are."""
    sub = tmp_path / "configs"
    sub.mkdir()
    path = sub / "field.toml"
    absolute = str(tmp_path / "elsewhere" / "mesh.obj")
    path.write_text(f'[gravity]\nmodel = "harmonics"\ncoefficients = "data/f.gfc"\nshape = "{absolute}"\n')
    relative_shape = sub / "shape.toml"
    relative_shape.write_text('[gravity]\nmodel = "polyhedron"\nshape = "meshes/m.obj"\n')
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    cfg = load_config(path)
    assert cfg.source == str(path)
    assert cfg.gravity.coefficients == str(sub / "data" / "f.gfc")
    assert cfg.gravity.shape == absolute
    assert load_config(relative_shape).gravity.shape == str(sub / "meshes" / "m.obj")
    from_dict = config_from_dict(tomllib.loads(path.read_text()))
    assert from_dict.gravity.coefficients == str(work / "data" / "f.gfc") and from_dict.source == "<dict>"
    no_file = config_from_dict(tomllib.loads(path.read_text()), source=str(sub / "gone.toml"))  # not a file: cwd
    assert no_file.gravity.coefficients == str(work / "data" / "f.gfc")


def test_the_design_config_is_the_design_field_without_the_other_forces(paper_dict: dict[str, Any]) -> None:
    """``design_config``: ``[gravity]`` with ``[design] gravity``'s model and no SRP, tide or shadow
    (the rest of the config unchanged); the config itself when it has no force beyond its design field."""
    from asteroid_hover.core.params import Design, RadiationPressure, Shadow, Tide

    paper = config_from_dict(paper_dict)
    assert paper.design_config() is paper
    ellipsoid = config_from_dict(_with_gravity(paper_dict, model="ellipsoid", density=2000.0, inertia_term="full"))
    assert ellipsoid.design_config() is ellipsoid   # truth and design agree: no [design] gravity
    own = ellipsoid.with_(design=Design(gravity="ellipsoid"))
    assert own.design_config() is own
    truth = ellipsoid.with_(srp=RadiationPressure(enabled=True, area_m2=7.0), tide=Tide(enabled=True),
                            shadow=Shadow(enabled=True), design=Design(gravity="degree2"))
    design = truth.design_config()
    assert design.gravity == replace(ellipsoid.gravity, model="degree2", inertia_term=None)
    assert (design.srp, design.tide, design.shadow, design.design) == (RadiationPressure(), Tide(), Shadow(), Design())
    assert not design.forces
    for section in ("asteroid", "spacecraft", "equilibrium", "shaping", "dissipation", "initial", "sun", "source"):
        assert getattr(design, section) == getattr(truth, section), section
    forces_only = paper.with_(tide=Tide(enabled=True))   # the same field, a force beyond it
    assert forces_only.design_config().gravity == paper.gravity and not forces_only.design_config().forces
    lacking = config_from_dict(_with_gravity(paper_dict)).with_(design=Design(gravity="harmonics"))  # no file, no body
    with pytest.raises(ParameterError, match=r"^design.gravity harmonics: gravity.model: harmonics needs"):
        lacking.design_config()


def test_shown_bounds_what_an_error_message_echoes() -> None:
    from asteroid_hover.core.params import shown

    assert shown("x" * 78) == repr("x" * 78)                      # 80 characters: shown whole
    long = "x" * 79                                               # 81: cut to 60 and sized
    assert shown(long) == repr(long)[:60] + "... (a str of 79 items)"
    assert shown(2 ** 200) == "an integer of 201 bits" and shown(2 ** 199) == repr(2 ** 199)
    big = slice(10 ** 30, 10 ** 30, 10 ** 30)                       # no length: its repr's
    assert shown(big) == repr(big)[:60] + f"... ({len(repr(big))} characters)"


def test_shaping_eta_reads_the_diagonal() -> None:
    W = np.diag(np.arange(1.0, 13.0))
    W[0, 1] = W[1, 0] = 99.0
    shaping = Shaping(W)
    assert [shaping.eta(k) for k in range(1, 13)] == list(np.arange(1.0, 13.0))


def test_matrix_fields_name_the_row(paper_dict: dict[str, Any]) -> None:
    with pytest.raises(ParameterError, match=r"shaping.W_aa\[2\]\[3\]: must be finite"):
        config_from_dict(_modified(paper_dict, "shaping", W_aa=[[1.0, 0, 0], [0, 1.0, float("nan")], [0, 0, 1.0]],
                                   eta2=None, eta3=None))
    for bad in ([[1.0] * 3] * 2, 5):
        with pytest.raises(ParameterError) as info:
            config_from_dict(_modified(paper_dict, "shaping", W_aa=bad, eta2=None, eta3=None))
        assert str(info.value) == f"shaping.W_aa: must be a 3x3 list of lists, got {bad!r}"  # the value read


def test_environment_sections_accept_their_rules_bounds(paper_dict: dict[str, Any]) -> None:
    cfg = config_from_dict({**paper_dict, "sun": {"orbit": "keplerian", "eccentricity": 0.0, "pole_latitude_deg": -90},
                            "srp": {"enabled": True, "reflectivity": 0, "area_m2": 3, "flux_w_m2": 1000,
                                    "centre_of_pressure_m": [1, 2, 3]},
                            "tide": {"enabled": True}, "shadow": {"enabled": True}, "design": {"gravity": "degree2"}})
    assert (cfg.sun.eccentricity, cfg.sun.pole_latitude_deg) == (0.0, -90.0)
    assert (cfg.srp.enabled, cfg.srp.reflectivity, cfg.srp.area_m2, cfg.srp.flux_w_m2) == (True, 0.0, 3.0, 1000.0)
    assert cfg.srp.centre_of_pressure_m == (1.0, 2.0, 3.0) and cfg.tide.enabled and cfg.shadow.enabled
    assert cfg.design.gravity == "degree2"
    high = config_from_dict({**paper_dict, "sun": {"orbit": "keplerian", "eccentricity": 0.999,
                                                   "pole_latitude_deg": 90.0, "source": "input"},
                             "srp": {"reflectivity": 2.0}})
    assert (high.sun.eccentricity, high.sun.pole_latitude_deg, high.sun.source) == (0.999, 90.0, "input")
    assert high.srp.reflectivity == 2.0 and not high.srp.enabled


def test_every_W_block_sits_where_eq_39_puts_it(paper_dict: dict[str, Any]) -> None:
    """Each of the ten blocks of eq 39, given distinct entries: W_xy in the (y, x) block (rows y,
    columns x; the attitude a, b, g then the position R), its transpose in (x, y)."""
    rows = {"W_aa": (0, 0), "W_bb": (3, 3), "W_gg": (6, 6), "W_RR": (9, 9), "W_ab": (3, 0), "W_ag": (6, 0),
            "W_bg": (6, 3), "W_aR": (9, 0), "W_bR": (9, 3), "W_gR": (9, 6)}
    rng = np.random.default_rng(39)
    blocks = {}
    for name in rows:
        M = rng.uniform(1.0, 2.0, (3, 3))
        blocks[name] = (M + M.T) if name[2] == name[3] else M
    data = copy.deepcopy(paper_dict)
    data["shaping"] = {name: M.tolist() for name, M in blocks.items()}
    W = config_from_dict(data).shaping.W
    for name, (r, c) in rows.items():
        np.testing.assert_array_equal(W[r:r + 3, c:c + 3], blocks[name], err_msg=name)
        np.testing.assert_array_equal(W[c:c + 3, r:r + 3], blocks[name].T, err_msg=name)


def test_inertia_errors_name_the_moment(paper_dict: dict[str, Any]) -> None:
    base = _modified(paper_dict, "spacecraft", sigma_x=None, sigma_y=None, ixx_per_mass=None)
    for i, name in enumerate(("Ixx", "Iyy", "Izz")):
        inertia = [3.0, 4.0, 5.0]
        inertia[i] = 0.0
        with pytest.raises(ParameterError, match=rf"^spacecraft.inertia: {name} must be > 0, got 0.0"):
            config_from_dict(_modified(base, "spacecraft", inertia=inertia))
        inertia[i] = 1e-13                          # positive, below the rule's bound
        with pytest.raises(ParameterError, match=rf"^spacecraft.inertia\[{i + 1}\] \({name}\): must be >= 1e-12"):
            config_from_dict(_modified(base, "spacecraft", inertia=inertia))
        inertia = [1.0, 1.0, 1.0]
        inertia[i] = 2.0 + 1e-9                     # beyond the sum of the other two
        with pytest.raises(ParameterError, match=rf"^spacecraft.inertia: violates the triangle inequality \({name} = "):
            config_from_dict(_modified(base, "spacecraft", inertia=inertia))
    with pytest.raises(ParameterError, match=r"^spacecraft.mass \* ixx_per_mass \(= Ixx, eq 64\)"):
        config_from_dict(_modified(paper_dict, "spacecraft", mass=1e-6, ixx_per_mass=1e-12))


def test_every_rule_at_its_bounds() -> None:
    """Each range rule of :data:`RULES` at its bounds: a closed bound passes, an open one fails,
    the next double beyond either fails, a NaN fails; a failing value's error names the field and
    states the rule."""
    from asteroid_hover.core.params import RULES

    for field_, rule in RULES.items():
        assert rule.field == field_
        assert rule.passes(rule.low) is (not rule.low_open), field_
        assert rule.passes(rule.high) is (not rule.high_open), field_
        assert rule.passes(0.5 * (rule.low + rule.high)), field_
        for outside in (np.nextafter(rule.low, -np.inf), np.nextafter(rule.high, np.inf), np.nan):
            assert not rule.passes(outside), (field_, outside)
        with pytest.raises(ParameterError) as info:
            rule.check(np.nextafter(rule.high, np.inf))
        assert str(info.value).startswith(f"{field_}: must be {rule.message}, got "), str(info.value)
        with pytest.raises(ParameterError, match=r"^x\[2\]: must be "):
            rule.check(np.nan, "x[2]")


def test_read_toml_limits_at_their_bounds(tmp_path: Path) -> None:
    """A parameter file's limits (``read_toml``), each at its bound: the size (MAX_CONFIG_BYTES
    read, one more refused), the nesting depth (MAX_CONFIG_DEPTH, one more refused), a UTF-8
    byte-order mark skipped; every refusal names the file and the rule."""
    from asteroid_hover.core.params import MAX_CONFIG_BYTES, MAX_CONFIG_DEPTH, read_toml

    path = tmp_path / "p.toml"
    body, tail = b'x = 1\n', b"\ny = 12345"                        # the limit's last bytes are read too
    path.write_bytes(body + b"#" * (MAX_CONFIG_BYTES - len(body) - len(tail)) + tail)
    assert path.stat().st_size == MAX_CONFIG_BYTES and read_toml(path) == {"x": 1, "y": 12345}
    path.write_bytes(body + b"#" * (MAX_CONFIG_BYTES - len(body)) + b"\n")
    with pytest.raises(ParameterError, match=rf"^{path}: 1,000,001 bytes, more than a parameter file's limit of 1,000,000$"):
        read_toml(path)
    path.write_bytes(b"\xef\xbb\xbfx = 2\n")
    assert read_toml(path) == {"x": 2}
    # a key's table is one level, each array one more: depth = 1 + arrays
    path.write_text("x = " + "[" * (MAX_CONFIG_DEPTH - 1) + "]" * (MAX_CONFIG_DEPTH - 1) + "\n")
    assert read_toml(path)["x"] is not None
    path.write_text("x = " + "[" * (MAX_CONFIG_DEPTH - 1) + "1" + "]" * (MAX_CONFIG_DEPTH - 1) + "\n")  # a number: no level
    assert read_toml(path)["x"] is not None
    tables = ".".join(["t"] * (MAX_CONFIG_DEPTH - 1))                   # empty tables: one level each
    path.write_text(f"[{tables}]\n[u]\n")
    assert read_toml(path)["u"] == {}
    path.write_text(f"[{tables}.t]\n")
    with pytest.raises(ParameterError, match=rf"nested more than {MAX_CONFIG_DEPTH} deep"):
        read_toml(path)
    path.write_text("[t]\nx = " + "[" * (MAX_CONFIG_DEPTH - 1) + "]" * (MAX_CONFIG_DEPTH - 1) + "\n")
    with pytest.raises(ParameterError, match=rf"^{path}: tables and arrays nested more than {MAX_CONFIG_DEPTH} deep"):
        read_toml(path)
    path.write_bytes(b"x = '\xff'\n")
    with pytest.raises(ParameterError, match=rf"^{path}: not UTF-8 text \(byte 5: "):
        read_toml(path)
    with pytest.raises(ParameterError, match=rf"^{tmp_path}: not a regular file"):
        read_toml(tmp_path)
    with pytest.raises(ParameterError, match=rf"^{tmp_path / 'none.toml'}: cannot read \(No such file"):
        read_toml(tmp_path / "none.toml")


def test_with_model_keeps_the_inertia_term_but_for_degree2() -> None:
    from asteroid_hover.core.params import Gravity

    g = Gravity(model="ellipsoid", density=2000.0, inertia_term="point_mass")
    assert g.with_model("harmonics") == replace(g, model="harmonics")
    assert g.with_model("degree2") == replace(g, model="degree2", inertia_term=None)
    with pytest.raises(ParameterError, match=r"^--gravity polyhedron: gravity.model: polyhedron needs shape"):
        Gravity().with_model("polyhedron")


def test_the_spacecraft_mass_is_read_in_every_form(paper_dict: dict[str, Any]) -> None:
    """[spacecraft] mass is the config's, not the 5000 kg default, whether the moments are given as inertia,
    in the sigma form (eq 65: Ixx = m ixx_per_mass) or left at their defaults."""
    forms = {"inertia": dict(ixx_per_mass=None, sigma_x=None, sigma_y=None, inertia=[2.5e5, 1.25e5, 2e5]),
             "sigma": {}, "defaults": dict(ixx_per_mass=None, sigma_x=None, sigma_y=None)}
    for name, changes in forms.items():
        sc = config_from_dict(_modified(paper_dict, "spacecraft", mass=1234.0, **changes)).spacecraft
        assert sc.mass == 1234.0, name
    sigma = config_from_dict(_modified(paper_dict, "spacecraft", mass=1234.0)).spacecraft
    assert sigma.inertia[0] == pytest.approx(1234.0 * paper_dict["spacecraft"]["ixx_per_mass"], rel=1e-15)


def test_body_radius_defaults_to_the_radius_and_w_is_read_only(paper_dict: dict[str, Any]) -> None:
    """asteroid.body_radius is the reference radius unless given; a given one is kept. W (eq 39) cannot be
    changed in place (a controller built from it keeps its gains)."""
    a = config_from_dict(_modified(paper_dict, "asteroid", body_radius=None)).asteroid
    assert a.body_radius == a.radius
    assert config_from_dict(_modified(paper_dict, "asteroid", body_radius=321.0)).asteroid.body_radius == 321.0
    W = load_config(PAPER).shaping.W
    with pytest.raises(ValueError, match="read-only"):
        W[0, 0] = 1.0


def test_shaping_from_etas_is_the_diagonal_of_eqs_45_to_48(paper_dict: dict[str, Any]) -> None:
    """``Shaping.from_etas`` puts eta_k at W[k-1, k-1] and nothing else (eqs 45-48): the same W as the
    ``[shaping]`` table of the paper's file (eq 66); a bad gain names its field and the rule."""
    from asteroid_hover.core.params import PAPER_GAINS

    shaping = Shaping.from_etas(**{f"eta{k}": v for k, v in PAPER_GAINS.items()})
    assert shaping == load_config(PAPER).shaping
    W = Shaping.from_etas(eta1=1.0, eta12=12.0, eta7=7.0).W
    assert (W[0, 0], W[11, 11], W[6, 6]) == (1.0, 12.0, 7.0) and np.count_nonzero(W) == 3
    assert Shaping.from_etas().is_zero
    with pytest.raises(ParameterError, match=r"^shaping.eta11: must be finite"):
        Shaping.from_etas(eta11=float("nan"))
    with pytest.raises(ParameterError, match=r"^shaping.W \(largest \|entry\|\): must be within \+-1e\+15"):
        Shaping.from_etas(eta4=-2e15)


def test_off_gains_finds_every_entry_outside_the_given_diagonal_gains() -> None:
    """``off_gains(indices)`` is true exactly when W has a non-zero entry other than eta_k, k in ``indices``:
    a diagonal gain of another index, or any off-diagonal entry (which the generated laws cannot take)."""
    from asteroid_hover.core.params import GAIN_INDICES, LOOP_GAIN_INDICES

    paper = Shaping.from_etas(eta2=1e-4, eta3=1e-4, eta6=1e-4, eta10=1e-2, eta11=1e-4, eta12=1e-4)
    assert not paper.off_gains(GAIN_INDICES) and not paper.off_gains(LOOP_GAIN_INDICES)
    assert not Shaping().off_gains(())
    with_eta5 = Shaping.from_etas(eta2=1e-4, eta5=5e-3)
    assert with_eta5.off_gains(GAIN_INDICES) and not with_eta5.off_gains(LOOP_GAIN_INDICES)
    for i, j in [(0, 1), (11, 10), (2, 9)]:          # (d alpha, d alpha), (d R, d R), (d alpha_z, d R_x)
        W = paper.W.copy()
        W[i, j] = W[j, i] = 1e-9
        assert Shaping(W).off_gains(LOOP_GAIN_INDICES), (i, j)
    # an index's own diagonal entry is inside even when the rest of its row is not
    only = np.zeros((12, 12))
    only[9, 9] = 1.0
    assert not Shaping(only).off_gains((10,)) and Shaping(only).off_gains((11,))


def test_shaping_repr_names_the_non_zero_gains_and_equal_gains_hash_alike() -> None:
    """The repr lists the non-zero diagonal gains by name (eta_k, k = 1..12) and says when W has
    off-diagonal terms; equal Shapings (read twice from a file, or built from gains) are equal and hash
    alike, so that a set or a dict keyed by the gains holds each gain set once."""
    assert repr(Shaping()) == "Shaping()"
    assert repr(Shaping.from_etas(eta1=2.0, eta12=0.5)) == "Shaping(eta1=2, eta12=0.5)"
    W = np.diag(np.arange(1.0, 13.0))
    W[3, 4] = W[4, 3] = 0.25
    assert repr(Shaping(W)) == ("Shaping(" + ", ".join(f"eta{k}={k}" for k in range(1, 13)) + ", off-diagonal W)")
    a, b = load_config(PAPER), load_config(PAPER)
    assert a.shaping is not b.shaping and hash(a.shaping) == hash(b.shaping)
    gains = Shaping.from_etas(eta2=1e-4, eta3=1e-4, eta6=1e-4, eta10=1e-2, eta11=1e-4, eta12=1e-4)
    assert {a.shaping: "file"}[gains] == "file"
    other = Shaping.from_etas(eta2=1e-4)
    assert other != a.shaping and len({a.shaping, b.shaping, gains, other}) == 2


def test_a_rules_message_states_the_bounds_it_applies() -> None:
    """Every kind of range rule ``_rule`` makes (either end open or closed, a symmetric closed range, with
    and without a unit): its message, read back as ">= a and <= b" (">" / "<" for an open end) or
    "within +-b", states exactly the bounds that ``passes`` applies at its edges, and the unit in
    parentheses when one is given. A rule given no ``high_open`` is closed at its high end."""
    import re

    from asteroid_hover.core.params import _rule

    form = re.compile(r"(?:within \+-(?P<sym>\S+)|(?P<lo>>=?) (?P<a>\S+) and (?P<hi><=?) (?P<b>\S+))"
                      r"(?: \((?P<why>[^)]+)\))?")
    for low, high in ((-2.5, 2.5), (0.0, 1e6), (1e-12, 1e3), (-1e15, 0.0)):
        for low_open in (False, True):
            for high_open in (False, True):
                for why in ("", "m/s"):
                    args = (why,) if why else ()
                    rule = _rule("s.k", low, high, low_open, *args, **({"high_open": True} if high_open else {}))
                    assert (rule.field, rule.low, rule.high, rule.low_open, rule.high_open) == \
                        ("s.k", low, high, low_open, high_open)
                    said = form.fullmatch(rule.message)
                    assert said is not None, rule.message
                    assert (said["why"] or "") == why, rule.message
                    if said["sym"] is not None:
                        a, b, closed_low, closed_high = -float(said["sym"]), float(said["sym"]), True, True
                    else:
                        a, b = float(said["a"]), float(said["b"])
                        closed_low, closed_high = said["lo"] == ">=", said["hi"] == "<="
                    assert (a, b) == (low, high), rule.message
                    assert rule.passes(low) is closed_low and rule.passes(high) is closed_high, rule.message
                    assert not rule.passes(np.nextafter(low, -np.inf)) and not rule.passes(np.nextafter(high, np.inf))
                    # the short form exactly for a closed range symmetric about 0
                    assert (said["sym"] is not None) is (low == -high and not low_open and not high_open)


def test_validated_numbers_are_floats_and_lists_tuples_in_every_section(paper_dict: dict[str, Any]) -> None:
    """The values a section keeps are the converted ones: TOML integers and numpy integers become floats,
    lists tuples of floats, numpy booleans bools, whatever produced them (a study's grid gives numpy
    scalars; a plain JSON writer takes no numpy integer or boolean)."""
    import json

    data = copy.deepcopy(paper_dict)
    data["spacecraft"] = {"mass": np.int64(5000), "inertia": [250000, np.int64(125000), 200000]}
    data["dissipation"] = {**data.get("dissipation", {}), "eta13_base": -1, "eta13_growth": np.int64(2),
                           "eta13_time": 10000, "epsilon": 0}
    data["initial"] = {"rate_scale": np.int64(1), "state": [0] * 18}
    data["gravity"] = {"model": "ellipsoid", "density": np.int64(2000), "shape_unit": 1}
    data["sun"] = {"orbit": "keplerian", "semi_major_axis_au": np.int64(2), "eccentricity": 0, "pole_latitude_deg": 90}
    data["srp"] = {"enabled": np.True_, "area_m2": np.int64(50), "reflectivity": 1, "flux_w_m2": 1361}
    data["tide"] = {"enabled": np.False_}
    data["shadow"] = {"enabled": np.True_}
    cfg = config_from_dict(data)
    numbers = {"spacecraft": ["mass"], "dissipation": ["eta13_base", "eta13_growth", "eta13_time", "epsilon"],
               "initial": ["rate_scale"], "gravity": ["density", "shape_unit"],
               "sun": ["semi_major_axis_au", "eccentricity", "pole_latitude_deg"],
               "srp": ["area_m2", "reflectivity", "flux_w_m2"]}
    for section, keys in numbers.items():
        for key in keys:
            value = getattr(getattr(cfg, section), key)
            assert type(value) is float and value == float(data[section][key]), (section, key, value)
    for section, key in (("spacecraft", "inertia"), ("initial", "state")):
        value = getattr(getattr(cfg, section), key)
        assert type(value) is tuple and all(type(x) is float for x in value), (section, key)
    for section in ("srp", "tide", "shadow"):
        assert type(getattr(cfg, section).enabled) is bool, section
    json.dumps({s: vars(getattr(cfg, s)) for s in ("spacecraft", "dissipation", "initial", "sun", "srp", "tide")})
    assert Shaping(np.eye(12, dtype=np.int64)).W.dtype == np.float64


def test_the_spacecraft_mass_defaults_to_5000_kg_in_every_form(paper_dict: dict[str, Any]) -> None:
    """A [spacecraft] table without ``mass`` takes the documented 5000 kg (eq 64), whether its moments are
    given as inertia, in the sigma form or left at their defaults."""
    forms = {"inertia": dict(ixx_per_mass=None, sigma_x=None, sigma_y=None, inertia=[2.5e5, 1.25e5, 2e5]),
             "sigma": {}, "defaults": dict(ixx_per_mass=None, sigma_x=None, sigma_y=None)}
    for name, changes in forms.items():
        assert config_from_dict(_modified(paper_dict, "spacecraft", mass=None, **changes)).spacecraft.mass == 5000.0


def test_the_triangle_inequality_allows_round_off_and_no_more() -> None:
    """The triangle inequality of the moments has a round-off margin of 1e-12 of their sum: a flat plate
    whose Izz exceeds Ixx + Iyy by 1e-14 relative (as eq 65 solved in floating point gives) is accepted at
    any scale, Izz exactly at the margin too, and the next double beyond it is refused, naming Izz."""
    for scale in (1e-6, 1.0, 1e5, 1e20):
        Ixx, Iyy = 1.0 * scale, 2.0 * scale
        assert Spacecraft(1.0, (Ixx, Iyy, 3.0 * scale * (1 + 1e-14))).inertia[2] > Ixx + Iyy
        with pytest.raises(ParameterError, match=r"^spacecraft.inertia: violates the triangle inequality \(Izz = "):
            Spacecraft(1.0, (Ixx, Iyy, 3.0 * scale * (1 + 1e-11)))
    # (1e5, 2e5, Izz) with Izz equal, in floating point, to Ixx + Iyy + 1e-12 (Ixx + Iyy + Izz)
    edge = (1e5, 2e5, 300000.0000006)
    assert edge[2] == (sum(edge) - edge[2]) + 1e-12 * sum(edge)
    assert Spacecraft(1.0, edge).inertia == edge
    beyond = (1e5, 2e5, float(np.nextafter(edge[2], np.inf)))
    assert beyond[2] > (sum(beyond) - beyond[2]) + 1e-12 * sum(beyond)
    with pytest.raises(ParameterError, match=r"triangle inequality \(Izz = "):
        Spacecraft(1.0, beyond)


def test_distinct_gains_hash_apart() -> None:
    """Shapings with different W hash differently (bytes' 64-bit hash: a collision has probability ~1e-19),
    so a set or a dict of gain sets spreads them; W's layout only, not its identity, decides."""
    W = np.zeros((12, 12))
    hashes = set()
    for k in range(12):
        W[k, k] = 1.0 + k
        hashes.add(hash(Shaping(W)))
    assert len(hashes) == 12 and hash(Shaping(W)) == hash(Shaping(W.copy()))
