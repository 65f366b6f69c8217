"""Gains within the actuator limits (analysis.limited_gains, `linear --design-gains --within-limits`)."""

from __future__ import annotations

import dataclasses
import numpy as np
import pytest

from asteroid_hover.analysis.limited_gains import INSERTION_KEYS, limited_gains, unstable_mode_demand
from asteroid_hover.analysis.linear import LinearAnalysis
from asteroid_hover.cli.main import main
from asteroid_hover.core.params import ParameterError
from asteroid_hover.core.setup import Setup, dispersed_state
from asteroid_hover.io import config_path

SMALL = (1.0, 0.2, 1e-6, 1e-4)      # insertion sigmas small enough for the paper's shaping at its asteroid


@pytest.fixture(scope="module")
def paper() -> Setup:
    return Setup.load(config_path("paper"))


@pytest.fixture(scope="module")
def paper_design(paper):
    return limited_gains(paper, 0.2, 2.0, SMALL, around="equilibrium")


def _commands(setup: Setup, design, z_nom: np.ndarray, sigma, n_sigma: float, n: int, seed: int) -> np.ndarray:
    """|T|, |F| (n, 2) the robust law of ``design`` commands (unsaturated) at its first measurement, for
    insertions drawn on and inside the sphere |zeta| = n_sigma."""
    config = dataclasses.replace(setup.config, shaping=design.shaping, dissipation=dataclasses.replace(
        setup.config.dissipation, **design.robust.dissipation()))
    ctrl = dataclasses.replace(setup, config=config).controller("robust")
    rng = np.random.default_rng(seed)
    zeta = rng.standard_normal((n, 12))
    zeta *= n_sigma / np.linalg.norm(zeta, axis=1)[:, None] * np.r_[np.ones(n // 2), rng.uniform(0, 1, n - n // 2)][:, None]
    s = np.repeat(np.asarray(sigma, float), 3)
    out = []
    for row in zeta:
        z0 = dispersed_state(setup.model, setup.model, z_nom, dict(zip(INSERTION_KEYS, row * s)))
        u = np.array(ctrl.unsaturated_control_components(0.0, list(z0), xc=list(ctrl.initial_state(z0))))
        out.append([np.linalg.norm(u[:3]), np.linalg.norm(u[3:])])
    return np.array(out)


def test_the_design_is_within_the_limits_and_stable(paper_design):
    d = paper_design
    assert d.within_limits and d.raised == ()
    assert d.bound[0] <= 0.2 and d.bound[1] <= 2.0
    assert d.verdicts["energy_casimir"] == "energy-Casimir certified"
    for case in ("damping", "robust"):
        assert d.verdicts[case]["verdict"] == "asymptotically stable"
        assert d.verdicts[case]["max_real_part"] < 0


def test_the_bound_holds_on_a_sampled_dispersion(paper, paper_design):
    u = _commands(paper, paper_design, paper.z_e, SMALL, 3.0, 200, seed=7)
    assert np.all(u[:, 0] <= paper_design.bound[0]) and np.all(u[:, 1] <= paper_design.bound[1])
    assert np.all(u[:, 0] <= 0.2) and np.all(u[:, 1] <= 2.0)


def test_eros_eq67_insertion_needs_more_than_the_limits():
    """At Eros's eq 67 insertion (0.03 R_e = 550 m lateral offsets at R_e = 18.3 km) the radial stiffness
    eq 61 needs (eta10) commands the torque eta10 dR_1 (R x e_1): the bound is far beyond 0.2 N m, and
    it bounds the law's own command on sampled insertions."""
    eros = Setup.load(config_path("eros"))
    sigma = (10.0, 2.0, 1e-5, 1e-3)
    d = limited_gains(eros, 0.2, 2.0, sigma)
    assert not d.within_limits and "eta10" in d.raised
    assert d.bound[0] > 10 * 0.2
    assert d.verdicts["energy_casimir"] == "energy-Casimir certified"
    u = _commands(eros, d, eros.z0, sigma, 3.0, 100, seed=3)
    assert np.all(u[:, 0] <= d.bound[0]) and np.all(u[:, 1] <= d.bound[1])


def test_unstable_mode_demand_is_the_linearisations_and_linear_in_the_offset():
    """The fastest mode is the uncontrolled loop's max Re (an independent path: LinearAnalysis); the
    demand is 0 at z_e and doubles with the insertion's offset; eq 67 at Eros needs a fair share."""
    eros = Setup.load(config_path("eros"))
    modes = unstable_mode_demand(eros, eros.z0, 0.2, 2.0)
    assert len(modes) == 3
    rate = LinearAnalysis(eros).case("uncontrolled").max_real_part
    assert max(m["rate"] for m in modes) == pytest.approx(rate, rel=1e-9)
    assert all(m["need"] == 0.0 for m in unstable_mode_demand(eros, eros.z_e, 0.2, 2.0))
    doubled = unstable_mode_demand(eros, eros.z_e + 2 * (eros.z0 - eros.z_e), 0.2, 2.0)
    for a, b in zip(modes, doubled):
        assert b["need"] == pytest.approx(2 * a["need"], rel=1e-9)
    assert modes[0]["ratio"] > 0.1


@pytest.mark.parametrize("kwargs,field", [
    (dict(max_torque=-1.0), "max_torque"), (dict(max_force=float("inf")), "max_force"),
    (dict(sigma=(1.0, 2.0, -1.0, 0.0)), "sigma rate"), (dict(sigma=(1.0, 2.0)), "sigma"),
    (dict(margin=1.5), "margin"), (dict(around="z_e"), "around"), (dict(ec_factor=1.0), "ec_factor"),
])
def test_bad_input_names_the_field(paper, kwargs, field):
    args = dict(max_torque=0.2, max_force=2.0, sigma=SMALL) | kwargs
    with pytest.raises(ParameterError, match=f"^{field}: "):
        limited_gains(paper, **args)


@pytest.mark.parametrize("extra,field", [
    (["--design-gains", "--within-limits", "--max-torque", "0"], "max_torque"),
    (["--within-limits"], "--within-limits"),
    (["--design-gains", "--within-limits", "--insertion-sigma", "1,2"], "--insertion-sigma"),
])
def test_cli_bad_input_one_line_exit_2(extra, field, capsys):
    try:
        code = main(["linear", "--config", "paper", *extra])
    except SystemExit as exc:  # argparse's refusal
        code = exc.code
    assert code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and field in lines[0]


def test_cli_prints_the_design(capsys):
    code = main(["linear", "--config", "paper", "--design-gains", "--within-limits", "--around", "equilibrium",
                 "--insertion-sigma", ",".join(map(str, SMALL))])
    out = capsys.readouterr().out
    assert code == 0 and "within the limits" in out and "[shaping]" in out and "robust_damping_w = " in out
