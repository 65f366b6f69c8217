"""Studies in the truth environment: the Monte Carlo with --truth, station keeping, the CLI.

* a truth Monte Carlo runs the design controller (eq 7, its z_e the commanded point) on the
  truth plants (SRP and the tide on), judges success against the commanded point and reports
  the station keeping per case and per law; its cases agree with single runs of the same plant;
* the spec without a truth keeps its fingerprint (its finished cases resume);
* station keeping by hand on a run; ``station-keeping`` and ``monte-carlo --truth`` on the CLI.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from asteroid_hover.cli.main import main
from asteroid_hover.core.environment.build import parse_truth, truth_config
from asteroid_hover.core.environment.plant import ForcedModel
from asteroid_hover.core.params import ParameterError, load_config
from asteroid_hover.core.scenarios import get_scenario
from asteroid_hover.core.setup import Setup
from asteroid_hover.io import PAPER_CONFIG
from asteroid_hover.sim.simulate import simulate_continuous
from asteroid_hover.sim.stationkeeping import result_station_keeping
from asteroid_hover.studies.batch import StudySpecError
from asteroid_hover.studies.montecarlo import (STATION_KEEPING_KEYS, Dispersion, MonteCarloSpec, draw_sample, nominal_controller,
                                               run_monte_carlo, truth_dispersed)

CFG = load_config(PAPER_CONFIG)
TRUTH = ("srp", "tide")
# the spacecraft undispersed and no noise: the controller reads the plant's state (no sensor model)
SMALL = dict(n=2, laws=("damping", "robust"), truth=TRUTH, horizon_s=3000.0, deadline_s=1500.0,
             output_step_s=500.0, noise=None, engine="python", dispersion=Dispersion(mass=0.0, inertia=0.0))


def test_truth_config_and_items():
    cfg = truth_config(CFG, parse_truth("ellipsoid,srp,tide,shadow"), "degree2")
    assert cfg.gravity.model == "ellipsoid" and cfg.gravity.density is None    # the shape fixed by its axes
    assert cfg.gravity.semi_axes == pytest.approx((1039.0, 281.9, 574.0), abs=0.5)
    assert cfg.srp.enabled and cfg.tide.enabled and cfg.shadow.enabled and cfg.design.gravity == "degree2"
    for bad, rule in (("srp,bogus", "neither a gravity field"), ("ellipsoid,harmonics", "two gravity fields"),
                      ("shadow", "name srp too"), ("srp,srp", "twice")):
        with pytest.raises(ParameterError, match=rule):
            parse_truth(bad)
    with pytest.raises(StudySpecError, match="monte-carlo: truth"):
        MonteCarloSpec(truth=("tide", "shadow"))


def test_spec_without_truth_keeps_its_fingerprint():
    d = MonteCarloSpec().as_dict()
    assert "truth" not in d and "design" not in d
    assert MonteCarloSpec(truth=TRUTH).as_dict()["truth"] == list(TRUTH)


def test_truth_monte_carlo_judges_the_commanded_point_and_keeps_station(tmp_path):
    spec = MonteCarloSpec(**SMALL)
    summary = run_monte_carlo(PAPER_CONFIG, spec, tmp_path, backend="serial", progress=False)
    assert summary["engines"] == {"python": 4}
    for name in ("station_keeping.csv", "station_keeping.png", "distributions.png"):
        assert (tmp_path / name).is_file()
    for law in spec.laws:
        s = summary["laws"][law]
        assert s["errors"] == 0 and s["integration_failures"] == 0
        assert set(s["station_keeping"]) == set(STATION_KEEPING_KEYS)
    import pandas as pd
    table = pd.read_csv(tmp_path / "table.csv")
    assert set(STATION_KEEPING_KEYS) <= set(table.columns)
    # case 1 of the damping law again, alone: the design controller on its truth plant
    cfg = truth_config(CFG, TRUTH, "degree2")
    setup = Setup.from_config(cfg)
    ctx = {"epsilon": spec.epsilon, "max_torque": spec.max_torque, "max_force": spec.max_force, "around": "initial"}
    ctrl, z_nom = nominal_controller(setup, ctx, "damping")
    plant, z0 = truth_dispersed(cfg, setup.model, z_nom, draw_sample(spec.dispersion, spec.seed, 1))
    assert isinstance(plant, ForcedModel)
    np.testing.assert_array_equal(ctrl.equilibrium.z_e, Setup.from_config(CFG).z_e)   # the commanded point
    scen = replace(get_scenario(cfg, "damping"), t_end=spec.horizon_s, output_step=spec.output_step_s)
    run = simulate_continuous(ctrl, z0, scen, rtol=spec.rtol, plant=plant)
    row = table[(table["law"] == "damping") & (table["sample"] == 1)].iloc[0]
    pos = np.linalg.norm(run.z[-1, 12:15] - ctrl.equilibrium.z_e[12:15])
    assert row["final_position_error_m"] == pytest.approx(pos, rel=1e-6)
    sk = result_station_keeping(run, spec.deadline_s, mass=plant.m)
    for key in ("position_error_mean_m", "position_error_max_m", "attitude_error_max_deg"):
        assert row[key] == pytest.approx(sk[key], rel=1e-6)
    # the delta-v per day: exact integrals (study) against the trapezoid rule on 500 s samples (run)
    assert row["delta_v_per_day_m_s"] == pytest.approx(sk["delta_v_per_day_m_s"], rel=0.05)


def test_station_keeping_of_a_saturated_run():
    """Limits far below what the loop asks: |F| at its limit on every sample, delta-v per day = limit / m."""
    setup = Setup.from_config(truth_config(CFG, TRUTH, "degree2"))
    ctrl = replace(setup.controller("damping"), max_force=1e-3)
    scen = replace(get_scenario(setup.config, "damping"), t_end=4000.0, output_step=100.0)
    run = simulate_continuous(ctrl, setup.z0, scen, plant=setup.truth)
    sk = result_station_keeping(run, 2000.0)
    assert sk["saturated_force_fraction"] == 1.0 and sk["peak_force_ratio"] == pytest.approx(1.0, rel=1e-9)
    assert sk["delta_v_per_day_m_s"] == pytest.approx(1e-3 / setup.model.m * 86400.0, rel=1e-9)
    assert sk["window_start_s"] == 2000.0 and sk["window_end_s"] == 4000.0


def test_cli_station_keeping_and_monte_carlo_truth(tmp_path, capsys):
    assert main(["station-keeping", "--config", "paper", "--truth", "srp,tide", "--laws", "damping",
                 "--horizon", "4000", "--no-floquet", "--json", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["laws"]["damping"]["status"] == "ok" and out["design"] == "degree2"
    assert (tmp_path / "station_keeping.json").is_file()
    assert main(["station-keeping", "--config", "paper", "--truth", "tide,shadow"]) == 2
    assert "shadow acts on srp" in capsys.readouterr().err
    assert main(["station-keeping", "--config", "paper", "--laws", "damping", "--settle", "5000",
                 "--horizon", "4000"]) == 2
    assert "--settle" in capsys.readouterr().err
    assert main(["monte-carlo", "--config", "paper", "--truth", "srp,tide", "-n", "1", "--laws", "damping",
                 "--deadline", "1000", "--horizon", "2000", "--no-noise", "--engine", "python", "--no-figures",
                 "--backend", "serial", "--out", str(tmp_path / "mc")]) == 0
    text = capsys.readouterr().out
    assert "station keeping (medians)" in text
    summary = json.loads((tmp_path / "mc" / "summary.json").read_text())
    assert summary["spec"]["truth"] == ["srp", "tide"] and summary["spec"]["design"] == "degree2"
    # the compiled engine runs a truth field with the forces too (tests/test_forces_compiled.py)
    assert main(["monte-carlo", "--config", "paper", "--truth", "ellipsoid,srp", "-n", "1", "--laws", "damping",
                 "--deadline", "1000", "--horizon", "2000", "--engine", "compiled", "--no-figures",
                 "--backend", "serial", "--out", str(tmp_path / "mc2")]) == 0
    summary = json.loads((tmp_path / "mc2" / "summary.json").read_text())
    assert summary["spec"]["truth"] == ["ellipsoid", "srp"] and summary["spec"]["engine"] == "compiled"


def test_report_truth_section():
    from types import SimpleNamespace

    from asteroid_hover.report.data import truth_environment
    from asteroid_hover.report.document import _section_truth
    from asteroid_hover.report.markup import Doc

    setup = Setup.from_config(truth_config(CFG, ("srp", "tide"), "degree2"))
    t = truth_environment(setup, laws=("damping",))
    # the SRP force at 1 AU: flux / c C_r A (A/m = 0.01 for the 5000 kg spacecraft)
    assert t["srp_force_N"] == pytest.approx(1361.0 / 299792458.0 * 1.3 * 50.0, rel=1e-12)
    assert t["sun_distance_au"] == pytest.approx(1.0, rel=1e-12) and t["field_minus_design_N"] == 0.0
    assert t["floquet"]["damping"]["stable"]
    doc = Doc("t")
    _section_truth(doc, SimpleNamespace(truth=t, docs_dir=None))
    text = doc.markdown()
    assert "Truth environment" in text and "max \\|Floquet multiplier\\|" in text and "floquet: monodromy" in text
    # no truth environment: no section (the paper's report is unchanged)
    assert Setup.from_config(CFG).truth is None


def test_bennu_escape_of_the_paper_gains_is_held_by_the_transported_gains():
    """Sample 7 of the seed-1 Monte Carlo at Bennu (26 m insertion error, 17 m of it outward), on the
    design model itself (no model error, no noise, no SRP): the robust law with eq 66's shaping leaves
    (|R - R_e| beyond 1 km: the escapes of docs/studies.md), with Bennu's transported shaping it holds
    the point within the success bounds (5 m, 1 deg) after 1e5 s.  The limits 0.2 N m and 2 N bind in
    both; lifting them does not save eq 66's gains (docs/control_laws.md section 6.7)."""
    from asteroid_hover.io import config_path
    from asteroid_hover.sim.ensemble import PlantBatch, run_closed_loop
    from asteroid_hover.studies.montecarlo import dispersed

    cfg = load_config(config_path("bennu"))
    p = {k: 0.0 if k.endswith("_err") else v for k, v in draw_sample(Dispersion(), 1, 7).items()}
    spec = dict(epsilon=None, max_torque=0.2, max_force=2.0, around="initial")
    worst = {}
    for name, shaping in (("eq66", CFG.shaping), ("transported", cfg.shaping)):
        setup = Setup.from_config(replace(cfg, shaping=shaping))
        ctrl, z_nom = nominal_controller(setup, spec, "robust")
        plant, z0 = dispersed(setup.config, setup.model, z_nom, p)
        res = run_closed_loop(PlantBatch([plant]), ctrl, z0[None], 1.5e5, 500.0, rtol=1e-8, engine="compiled",
                              max_steps=10**7)
        assert res.status[0] == "ok"
        late = res.t >= 1e5
        worst[name] = (np.max(res.position_error[0][late]), np.max(res.attitude_error_deg[0][late]))
    assert worst["eq66"][0] > 1e3
    assert worst["transported"][0] < 5.0 and worst["transported"][1] < 1.0


def test_bennu_roll_of_the_six_gains_is_separated_by_the_presets_roll_gains():
    """Sample 99 of the seed-1 Monte Carlo at Bennu, on the design model (no model error, no noise), the
    compiled engine: the robust law with the six transported gains (eta5 = eta9 = 0) holds the point rolled
    by 180 deg about R_e (one of the 19 failures of docs/studies.md); Bennu's preset, which adds
    roll_separating_gains' eta5 = eta9 (docs/control_laws.md 6.7), holds z_e within the success bounds
    (5 m, 1 deg) after 1e5 s."""
    from asteroid_hover.core.params import GAIN_INDICES, Shaping
    from asteroid_hover.io import config_path
    from asteroid_hover.sim.ensemble import PlantBatch, run_closed_loop
    from asteroid_hover.studies.montecarlo import dispersed

    cfg = load_config(config_path("bennu"))
    j = [k - 1 for k in GAIN_INDICES]
    six = np.zeros((12, 12))
    six[j, j] = np.diag(cfg.shaping.W)[j]
    assert cfg.shaping.eta(5) == cfg.shaping.eta(9) > 0
    p = {k: 0.0 if k.endswith("_err") else v for k, v in draw_sample(Dispersion(), 1, 99).items()}
    spec = dict(epsilon=0.01, max_torque=0.2, max_force=2.0, around="initial")
    late = {}
    for name, c in (("six", replace(cfg, shaping=Shaping(six))), ("preset", cfg)):
        setup = Setup.from_config(c)
        ctrl, z_nom = nominal_controller(setup, spec, "robust")
        plant, z0 = dispersed(setup.config, setup.model, z_nom, p)
        res = run_closed_loop(PlantBatch([plant]), ctrl, z0[None], 1.5e5, 500.0, rtol=1e-6, engine="compiled",
                              method="dop853", max_steps=10**7)
        assert res.status[0] == "ok"
        after = res.t >= 1e5
        late[name] = (np.max(res.position_error[0][after]), res.attitude_error_deg[0][after])
    assert late["six"][0] < 5.0 and np.min(late["six"][1]) > 179.0
    assert late["preset"][0] < 5.0 and np.max(late["preset"][1]) < 1.0


def test_controller_fmu_takes_bennus_roll_gains():
    """The controller FMU's parameters are the compiled loop's gains (params.LOOP_GAIN_INDICES: eq 48's six
    and the roll gains eta5, eta9): Bennu's preset maps to them and back (the same W); a W with another
    entry is refused by name (tests/test_cosim.py co-simulates the preset)."""
    from asteroid_hover.core.fmu_parameters import GAIN_PARAMETERS, controller_config, controller_values
    from asteroid_hover.core.params import LOOP_GAIN_INDICES, Shaping
    from asteroid_hover.io import config_path

    cfg = load_config(config_path("bennu"))
    values = controller_values(cfg, "robust")
    assert list(GAIN_PARAMETERS) == [f"eta{k}" for k in LOOP_GAIN_INDICES]
    assert values["eta5"] == values["eta9"] == cfg.shaping.eta(5) > 0.0
    assert controller_config(values).shaping == cfg.shaping
    W = np.array(cfg.shaping.W)
    W[0, 0] = 1e-3   # eta1: not a parameter of the FMU
    with pytest.raises(ParameterError, match="^shaping: the controller FMU takes only eta2, eta3, eta6, eta10, "
                                             "eta11, eta12, eta5, eta9 "):
        controller_values(replace(cfg, shaping=Shaping(W)), "robust")


def test_bennu_paper_law_sample_83_leaves_and_is_never_a_numerical_failure():
    """Sample 83 of the paper's law at Bennu (ellipsoid field, SRP, tide; the 2/100 row of docs/studies.md, the
    truth default auto-radau) leaves Bennu: past the synchronous radius, dissipating the relative energy with the
    force at its limit drives it outwards, and the dissipation's gain |eta13(t) (F_C - F_C(z_e))| grows as
    1.6^(t/1e4) and with the distance.  Where it goes is chaotic (the step sequences, and so the run, differ
    between OpenBLAS kernels and integrator versions: 0.9 km, 1.7 km and 30 km from the commanded point were
    seen), so only what holds on every path is asserted: it ends beyond the body's circumscribing radius (290 m),
    and its row is never a numerical "failed": either the integration reached the horizon, or it stopped out
    there and the row says "diverged", naming the stiff method whose step collapsed, not the explicit one."""
    from asteroid_hover.io import config_path
    from asteroid_hover.studies.design import load_base
    from asteroid_hover.studies.montecarlo import monte_carlo_chunk, resolved

    spec = resolved(MonteCarloSpec(n=100, laws=("paper",), truth=("ellipsoid", "srp", "tide"), deadline_s=2.5e5,
                                   horizon_s=3e5))
    assert spec.method == "auto-radau"
    params = {"law": "paper", "sample": 83, **draw_sample(spec.dispersion, spec.seed, 83)}
    row = monte_carlo_chunk([params], spec.context(load_base(config_path("bennu"))))[0]
    r = row["result"]
    assert row["status"] == "ok" and not r["success"]
    assert r["max_position_error_m"] > 290.0                  # it left (Bennu's circumscribing radius)
    assert r["integration"] in ("ok", "diverged"), r["integration_message"]
    if r["integration"] == "diverged":
        assert r["integration_message"].startswith("diverged: ")
        assert "Radau IIA: step size collapsed" in r["integration_message"] and "explicit" not in r["integration_message"]
