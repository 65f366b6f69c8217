"""The Monte Carlo's statistics (studies/montecarlo.py): the success test, the Wilson interval, the
summaries per law, each against an independent value (published, by construction, or another method)."""

from __future__ import annotations

import math
import re
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import brentq

from asteroid_hover.studies.batch import StudySpecError
from asteroid_hover.studies.montecarlo import (_DRAW_KEYS, STATION_KEEPING_KEYS, Dispersion, Noise, dispersed,
                                              draw_sample, integration_verdict, judge, station_keeping_table,
                                              summarise, summary_stats, truth_dispersed, wilson_interval)

Z95 = 1.959963984540054


# Newcombe (1998), Statistics in Medicine 17, 857-872, Table II, method 3 (score interval, no continuity correction)
@pytest.mark.parametrize("k, n, lo, hi", [(81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605),
                                          (0, 20, 0.0, 0.1611), (1, 29, 0.0061, 0.1718)])
def test_wilson_interval_published_values(k, n, lo, hi):
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=5e-5)


@pytest.mark.parametrize("k, n", [(1, 10), (7, 10), (9, 10), (3, 1000), (500, 1000), (2, 3)])
def test_wilson_interval_inverts_the_score_test(k, n):
    """The ends are the proportions p where the score statistic |k/n - p| / sqrt(p (1 - p) / n) is z."""
    score = lambda p: abs(k / n - p) - Z95 * math.sqrt(p * (1 - p) / n)  # noqa: E731
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(brentq(score, 1e-15, k / n), rel=1e-10)
    assert hi == pytest.approx(brentq(score, k / n, 1 - 1e-15), rel=1e-10)
    wider = wilson_interval(k, n, z=2.5758293035489)  # 99 %
    assert wider[0] < lo and hi < wider[1]


def test_wilson_interval_at_the_ends():
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0
    assert all(math.isnan(x) for x in wilson_interval(0, 0))


def test_summary_stats_of_a_known_sample():
    """0, 1, ..., 100 in a shuffled order with non-finite values that do not count: the percentiles
    (linear interpolation) are 5, 50, 95 exactly."""
    x = np.r_[np.random.default_rng(1).permutation(np.arange(101.0)), np.nan, np.inf, -np.inf]
    assert summary_stats(x) == {"n": 101, "min": 0.0, "p5": 5.0, "median": 50.0, "p95": 95.0, "max": 100.0,
                                "mean": 50.0}
    assert summary_stats(np.array([np.nan])) == {"n": 0}
    assert summary_stats([2.0]) == {"n": 1, "min": 2.0, "p5": 2.0, "median": 2.0, "p95": 2.0, "max": 2.0,
                                    "mean": 2.0}


SPEC = {"position_bound_m": 1.0, "attitude_bound_deg": 2.0, "deadline_s": 6.0}
T = np.arange(11.0)


@pytest.mark.parametrize("pos, att, success, conv", [
    # in bounds throughout: converged at the first sample
    ([0.5] * 11, [1.0] * 11, True, 0.0),
    # position out until t = 3 (the bound itself is in): converged at 4, in time for the deadline 6
    ([3, 3, 2, 1.5, 1.0, 1, 1, 1, 1, 1, 1], [1.0] * 11, True, 4.0),
    # attitude out at t = 6, the deadline sample itself: fails; converged at 7
    ([0.5] * 11, [1, 1, 1, 1, 1, 1, 2.5, 1, 1, 1, 1], False, 7.0),
    # out at t = 5 only, before the deadline: succeeds, converged at 6
    ([0.5] * 5 + [1.1] + [0.5] * 5, [1.0] * 11, True, 6.0),
    # out at the last sample: fails, never converged
    ([0.5] * 10 + [1.01], [1.0] * 11, False, math.nan),
])
def test_judge(pos, att, success, conv):
    ok, t_conv = judge(T, np.array(pos, float), np.array(att, float), SPEC)
    assert ok is success
    assert (math.isnan(t_conv) and math.isnan(conv)) or t_conv == conv


def test_judge_counts_a_sample_at_the_deadline_within_round_off():
    t = np.array([0.0, 6.0 * (1 - 1e-12), 7.0])  # the deadline sample a little early
    assert judge(t, np.array([0.5, 1.5, 0.5]), np.zeros(3), SPEC) == (False, 7.0)


def _table() -> pd.DataFrame:
    """Law A: 6 cases, 1 error, 5 ran (one integration failure, two stiff fallbacks, successes 3 of
    them, one success unknown); law B: 2 cases, both errors."""
    rows = [
        # law, status, success, integration, method, conv, dv, F, T, pos, att, station-keeping scale
        ("A", "ok", True, "ok", "DOP853", 100.0, 1.0, 0.10, 0.01, 0.5, 0.1, 1.0),
        ("A", "ok", True, "ok", "DOP853+Radau", 300.0, 2.0, 0.20, 0.02, 0.6, 0.2, 2.0),
        ("A", "ok", False, "failed", "DOP853", np.nan, 8.0, 0.90, 0.09, 50.0, 9.0, 3.0),
        ("A", "ok", True, "ok", "DOP853", 200.0, 3.0, 0.30, 0.03, 0.7, 0.3, 4.0),
        ("A", "ok", None, "ok", "DOP853+BDF", np.nan, 5.0, 0.50, 0.05, 2.0, 0.5, 5.0),
        ("A", "error", None, None, None, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan),
        ("B", "error", None, None, None, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan),
        ("B", "error", None, None, None, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan),
    ]
    columns = ["law", "status", "success", "integration", "method", "convergence_time_s", "delta_v_m_s",
               "peak_force_N", "peak_torque_Nm", "final_position_error_m", "final_attitude_error_deg", "_sk"]
    table = pd.DataFrame(rows, columns=columns)
    for j, key in enumerate(STATION_KEEPING_KEYS):
        table[key] = table["_sk"] * (j + 1)
    return table.drop(columns="_sk")


def test_integration_verdict_tells_a_diverged_run_from_a_numerical_failure():
    """A run whose integration stopped after the spacecraft had left its commanded point by more than the body's
    circumscribing radius is "diverged" (the law failed first), its message saying where it was and then why the
    integration stopped; one that stopped near its point is "failed" with the engine's message; "ok" stays."""
    why = "Radau IIA: step size collapsed to 9.59e-07 s at t = 126854.259 s (below min_step = 1e-06 s)"
    assert integration_verdict("ok", "", 3e5, 1e5, 290.0) == ("ok", "")
    assert integration_verdict("failed", why, 1.2e5, 290.0, 290.0) == ("failed", why)   # at the radius: not beyond
    verdict, message = integration_verdict("failed", why, 126500.0, 29483.4, 290.0)
    assert verdict == "diverged" and message.endswith(why)
    assert message.startswith("diverged: 2.948e+04 m from the commanded point at t = 126500 s") and "290 m" in message
    table = pd.DataFrame({"law": ["A"] * 4, "status": ["ok"] * 4, "success": [True, False, False, False],
                          "integration": ["ok", "failed", "diverged", "diverged"], "method": ["dop853/radau"] * 4,
                          "convergence_time_s": [1e4, np.nan, np.nan, np.nan], "delta_v_m_s": [1.0, 2.0, 3.0, 4.0],
                          "peak_force_N": [0.1] * 4, "peak_torque_Nm": [0.1] * 4,
                          "final_position_error_m": [1.0, 2.0, 3e4, 4e4], "final_attitude_error_deg": [0.1] * 4})
    a = summarise(table, SimpleNamespace(laws=("A",), truth=False))["A"]
    assert (a["cases"], a["successes"], a["integration_failures"], a["diverged"], a["errors"]) == (4, 1, 1, 2, 0)


def test_summarise_counts_and_distributions_per_law():
    out = summarise(_table(), SimpleNamespace(laws=("A", "B"), truth=True))
    a, b = out["A"], out["B"]
    assert (a["cases"], a["errors"], a["integration_failures"], a["stiff_fallbacks"], a["successes"]) == (6, 1, 1, 2, 3)
    assert a["diverged"] == 0  # of the five that ran, one failed and none diverged
    assert a["success_rate"] == 0.5 and a["wilson95"] == list(wilson_interval(3, 6))
    assert a["convergence_time_s"] == summary_stats([100.0, 300.0, 200.0])  # the successes' only
    assert a["delta_v_m_s"] == summary_stats([1.0, 2.0, 8.0, 3.0, 5.0])  # every case that ran
    assert a["delta_v_m_s_successes"] == summary_stats([1.0, 2.0, 3.0])
    assert a["peak_force_N"]["max"] == 0.9 and a["peak_torque_Nm"]["min"] == 0.01
    assert a["final_position_error_m"]["median"] == 0.7 and a["final_attitude_error_deg"]["n"] == 5
    for j, key in enumerate(STATION_KEEPING_KEYS):
        assert a["station_keeping"][key] == summary_stats(np.array([1.0, 2.0, 3.0, 4.0, 5.0]) * (j + 1))
    # nothing ran: counts only, and the rate and interval of 0 of 2
    assert (b["cases"], b["errors"], b["integration_failures"], b["stiff_fallbacks"], b["successes"]) == (2, 2, 0, 0, 0)
    assert b["diverged"] == 0
    assert b["success_rate"] == 0.0 and b["wilson95"] == list(wilson_interval(0, 2))
    for key in ("convergence_time_s", "delta_v_m_s", "delta_v_m_s_successes", "peak_force_N", "peak_torque_Nm",
                "final_position_error_m", "final_attitude_error_deg"):
        assert b[key] == {"n": 0}, key
    assert all(b["station_keeping"][key] == {"n": 0} for key in STATION_KEEPING_KEYS)


def test_summarise_without_truth_or_cases():
    table = _table()
    out = summarise(table, SimpleNamespace(laws=("A", "C"), truth=None))
    assert "station_keeping" not in out["A"] and out["A"]["successes"] == 3
    c = out["C"]  # a law with no case at all
    assert c["cases"] == 0 and math.isnan(c["success_rate"]) and all(math.isnan(x) for x in c["wilson95"])
    # without a success column no case counts as a success
    out = summarise(table.drop(columns="success"), SimpleNamespace(laws=("A",), truth=None))
    assert out["A"]["successes"] == 0 and out["A"]["convergence_time_s"] == {"n": 0}


def test_station_keeping_table_rows_are_the_summaries():
    per_law = summarise(_table(), SimpleNamespace(laws=("A", "B"), truth=True))
    table = station_keeping_table(per_law).set_index("law")
    a = table.loc["A"]
    assert (a["cases"], a["successes"], a["success_rate"]) == (6, 3, 0.5)
    assert (a["wilson95_low"], a["wilson95_high"]) == wilson_interval(3, 6)
    for j, key in enumerate(STATION_KEEPING_KEYS):  # the values 1..5 times (j + 1)
        assert (a[f"{key}_median"], a[f"{key}_p95"], a[f"{key}_max"]) == pytest.approx(
            (3.0 * (j + 1), 4.8 * (j + 1), 5.0 * (j + 1)), rel=1e-12)
    b = table.loc["B"]  # nothing ran: no figure
    assert b["cases"] == 2 and all(math.isnan(b[f"{key}_max"]) for key in STATION_KEEPING_KEYS)


@pytest.fixture(scope="module")
def paper_setup():
    from asteroid_hover.core.params import load_config
    from asteroid_hover.core.setup import Setup
    from conftest import PAPER

    cfg = load_config(PAPER)
    return cfg, Setup.from_config(cfg)


@pytest.mark.parametrize("key", _DRAW_KEYS)
def test_a_truth_case_is_dispersed_as_the_eq7_case(paper_setup, key):
    """truth_dispersed (a truth study's plant, here degree 2 with SRP) and dispersed (eq 7's plant)
    disperse the same parameters and the same insertion: two paths, the same case."""
    from asteroid_hover.core.environment.build import parse_truth, truth_config

    cfg, setup = paper_setup
    p = dict.fromkeys(_DRAW_KEYS, 0.0)
    p[key] = 0.125
    truth_plant, z_truth = truth_dispersed(truth_config(cfg, parse_truth("srp"), "degree2"), setup.model,
                                           setup.z_e, p)
    plant, z = dispersed(cfg, setup.model, setup.z_e, p)
    for name in ("mu", "c20", "c22", "omega"):
        assert getattr(truth_plant.asteroid, name) == getattr(plant.asteroid, name), name
    assert truth_plant.m == plant.m and np.array_equal(truth_plant.inertia, plant.inertia)
    np.testing.assert_array_equal(z_truth, z)
    # the insertion moves with the pose and rate errors, and with the mass and Izz (the momenta
    # P = m v and Pi = I w; at eq 14's equilibrium w = omega e_z, so Ixx and Iyy do not enter)
    moved = z != setup.z_e
    assert moved.any() == key.endswith(("_m", "_deg", "_rad_s", "_m_s", "mass_err", "izz_err"))


FIELDS_OF_KEYS = {"dx_m": "position_m", "dy_m": "position_m", "dz_m": "position_m", "rx_deg": "attitude_deg",
                  "ry_deg": "attitude_deg", "rz_deg": "attitude_deg", "wx_rad_s": "rate_rad_s",
                  "wy_rad_s": "rate_rad_s", "wz_rad_s": "rate_rad_s", "vx_m_s": "velocity_m_s",
                  "vy_m_s": "velocity_m_s", "vz_m_s": "velocity_m_s", "mu_err": "mu", "c20_err": "c20",
                  "c22_err": "c22", "omega_err": "omega", "mass_err": "mass", "ixx_err": "inertia",
                  "iyy_err": "inertia", "izz_err": "inertia"}


@pytest.mark.parametrize("field", sorted(set(FIELDS_OF_KEYS.values())))
def test_each_dispersion_scales_its_own_draws(field):
    """Doubling one dispersion doubles exactly the draws of its keys; the spacecraft's draws come last,
    so the others do not depend on whether the spacecraft is dispersed (draw_sample's docstring)."""
    base = Dispersion()
    doubled = replace(base, **{field: 2 * getattr(base, field)})
    for i in range(3):
        a, b = draw_sample(base, 29, i), draw_sample(doubled, 29, i)
        assert list(a) == list(_DRAW_KEYS)
        for key in _DRAW_KEYS:
            assert b[key] == (2 * a[key] if FIELDS_OF_KEYS[key] == field else a[key]), key
    rigid = draw_sample(replace(base, mass=0.0, inertia=0.0), 29, 0)
    normal = draw_sample(base, 29, 0)
    assert all(rigid[k] == normal[k] for k in _DRAW_KEYS[:16]) and all(rigid[k] == 0.0 for k in _DRAW_KEYS[16:])


def test_draws_are_standard_normal_or_uniform_times_the_dispersion():
    """Over 2000 samples: each key's draws over its dispersion have mean 0 and variance 1 (normal), or
    lie in [-1, 1] with variance 1/3 (uniform), within 5 standard errors; samples differ by index."""
    n = 2000
    for dist, var in (("normal", 1.0), ("uniform", 1.0 / 3.0)):
        d = Dispersion(distribution=dist)
        scale = np.array([getattr(d, FIELDS_OF_KEYS[k]) for k in _DRAW_KEYS])
        x = np.array([list(draw_sample(d, 7, i).values()) for i in range(n)]) / scale
        assert np.all(np.abs(x.mean(axis=0)) < 5 * math.sqrt(var / n))
        assert np.all(np.abs(x.var(axis=0) - var) < 5 * var * math.sqrt(2.0 / n) * (1 if dist == "normal" else 0.6))
        if dist == "uniform":
            assert np.all(np.abs(x) <= 1.0)
    assert draw_sample(Dispersion(), 7, 0) != draw_sample(Dispersion(), 7, 1)
    assert draw_sample(Dispersion(), 7, 0) != draw_sample(Dispersion(), 8, 0)


@pytest.mark.parametrize("field", ["position_m", "attitude_deg", "rate_rad_s", "velocity_m_s", "mu", "c20", "c22",
                                   "omega", "mass", "inertia"])
def test_a_bad_dispersion_names_its_field_and_rule(field):
    for bad in (-1e-3, math.nan, math.inf, "0.1", True):
        with pytest.raises(StudySpecError, match=rf"^monte-carlo: dispersion {field} must be a finite number >= 0"):
            Dispersion(**{field: bad})
    limit = {"position_m": 1e6, "attitude_deg": 180.0, "rate_rad_s": 1.0, "velocity_m_s": 1e3}.get(field, 1e3)
    Dispersion(**{field: limit} if field not in ("mu", "omega", "mass", "inertia") else {field: 0.29})
    if field not in ("mu", "omega", "mass", "inertia"):
        rule = rf"^monte-carlo: dispersion {field} must be <= {re.escape(f'{limit:g}')} "
        with pytest.raises(StudySpecError, match=rule):
            Dispersion(**{field: 1.5 * limit})


@pytest.mark.parametrize("field", ["mu", "omega", "mass", "inertia"])
def test_a_dispersion_that_could_make_a_parameter_non_positive(field):
    """A relative error of 0.3 (normal: 3.3 sigma below 1 is -0.0) or 1.0 (uniform) could give a
    non-positive parameter; just below is accepted."""
    rule = rf"^monte-carlo: dispersion {field} = 0.3 would give non-positive {field}"
    with pytest.raises(StudySpecError, match=rule):
        Dispersion(**{field: 0.3})
    Dispersion(**{field: 0.95, "distribution": "uniform"})
    with pytest.raises(StudySpecError, match=rf"dispersion {field} = 1.0 would give non-positive"):
        Dispersion(**{field: 1.0, "distribution": "uniform"})
    with pytest.raises(StudySpecError, match=r"^monte-carlo: distribution must be 'normal' or 'uniform', got 'gauss'"):
        Dispersion(distribution="gauss")


@pytest.mark.parametrize("field", ["position_m", "velocity_m_s", "attitude_deg", "rate_rad_s"])
def test_a_bad_noise_names_its_field_and_rule(field):
    Noise(**{field: 0.0})
    for bad in (-1e-9, math.nan, math.inf, "1", True):
        with pytest.raises(StudySpecError, match=rf"^monte-carlo: noise {field} must be a finite number >= 0, got "):
            Noise(**{field: bad})


def test_the_noise_sample_step_and_sigma():
    for bad in (0.0, -1.0, math.nan, math.inf, "50", True):
        with pytest.raises(StudySpecError, match=r"^monte-carlo: noise sample_step_s must be finite and > 0, got "):
            Noise(sample_step_s=bad)
    n = Noise(position_m=1.0, velocity_m_s=2.0, attitude_deg=180.0, rate_rad_s=3.0, sample_step_s=1e-3)
    np.testing.assert_array_equal(n.sigma, np.repeat([1.0, 2.0, math.pi, 3.0], 3))  # degrees to radians
    assert not n.is_zero and Noise(0.0, 0.0, 0.0, 0.0).is_zero


def test_summarise_a_study_where_every_case_failed():
    """Failed cases are records without results: a table of law, status and error only."""
    table = pd.DataFrame({"law": ["A", "A"], "status": ["error", "error"], "error": ["x", "y"]})
    a = summarise(table, SimpleNamespace(laws=("A",), truth=True))["A"]
    assert (a["cases"], a["errors"], a["successes"], a["integration_failures"], a["stiff_fallbacks"]) == (2, 2, 0, 0, 0)
    for key in ("convergence_time_s", "delta_v_m_s", "delta_v_m_s_successes", "peak_force_N", "peak_torque_Nm",
                "final_position_error_m", "final_attitude_error_deg"):
        assert a[key] == {"n": 0}, key
    assert a["station_keeping"] == {key: {"n": 0} for key in STATION_KEEPING_KEYS}


def test_the_plant_is_dispersed_in_mass_and_each_moment_and_the_insertion_in_rates(paper_setup):
    cfg, setup = paper_setup
    base = dict.fromkeys(_DRAW_KEYS, 0.0)
    for key, value in (("mass_err", 0.1), ("ixx_err", 0.1), ("iyy_err", -0.05), ("izz_err", 0.2)):
        plant, _ = dispersed(cfg, setup.model, setup.z_e, {**base, key: value})
        scale = dict.fromkeys(("mass_err", "ixx_err", "iyy_err", "izz_err"), 1.0)
        scale[key] = 1.0 + value
        assert plant.m == pytest.approx(cfg.spacecraft.mass * scale["mass_err"], rel=1e-15)
        np.testing.assert_allclose(plant.inertia, np.array(cfg.spacecraft.inertia)
                                   * [scale["ixx_err"], scale["iyy_err"], scale["izz_err"]], rtol=1e-15)
    # a rate and a velocity error add to the insertion's angular velocity I^-1 Pi and velocity P/m
    w, v = np.array([1e-5, -2e-5, 3e-5]), np.array([1e-3, 2e-3, -3e-3])
    p = {**base, "wx_rad_s": w[0], "wy_rad_s": w[1], "wz_rad_s": w[2], "vx_m_s": v[0], "vy_m_s": v[1], "vz_m_s": v[2],
         "mass_err": 0.1, "izz_err": 0.2}
    plant, z = dispersed(cfg, setup.model, setup.z_e, p)
    z_e, inertia = setup.z_e, np.asarray(setup.model.inertia)
    np.testing.assert_allclose(z[0:3] / plant.inertia - z_e[0:3] / inertia, w, rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(z[15:18] / plant.m - z_e[15:18] / setup.model.m, v, rtol=1e-9, atol=1e-15)


def test_noise_keys_of_a_study_are_distinct():
    from asteroid_hover.studies.montecarlo import noise_key

    keys = [noise_key(3, i) for i in range(2000)]
    assert len(set(keys)) == 2000 and all(0 <= k < 2**63 for k in keys)
    assert noise_key(3, 0) != noise_key(4, 0)


def test_judge_at_the_bounds_and_the_deadline_tolerance():
    """A sample exactly at a bound is in bounds; a sample 1e-10 of the deadline before it counts as late."""
    t = np.array([0.0, 6.0 - 6e-10, 7.0])
    assert judge(t, np.array([5.0, 1.0, 1.0]), np.array([0.0, 2.0, 2.0]), SPEC) == (True, 6.0 - 6e-10)
    assert judge(t, np.array([5.0, 1.5, 1.0]), np.zeros(3), SPEC) == (False, 7.0)


def test_the_eq7_dispersion_refuses_a_truth_config(paper_setup):
    from asteroid_hover.core.environment.build import parse_truth, truth_config
    from asteroid_hover.core.params import ParameterError

    cfg, setup = paper_setup
    p = dict.fromkeys(_DRAW_KEYS, 0.0)
    rule = (r"^srp\.enabled, tide\.enabled: the forces of a truth environment need the study's truth "
            r"\(--truth srp,tide\); the dispersed plants here are eq 7's$")
    with pytest.raises(ParameterError, match=rule):
        dispersed(truth_config(cfg, parse_truth("srp"), "degree2"), setup.model, setup.z_e, p)


def test_wilson_interval_ends_are_exact_for_every_n():
    """No successes: the lower end is 0 exactly; all successes: the upper end is 1 exactly
    (the formula gives them only up to round-off)."""
    for n in range(1, 200):
        assert wilson_interval(0, n)[0] == 0.0 and wilson_interval(n, n)[1] == 1.0, n
        lo, hi = wilson_interval(1, n)
        assert 0.0 <= lo < hi <= 1.0


def test_a_samples_draws_are_independent_across_keys():
    """Over 2000 samples the draws of different keys are uncorrelated (|r| within 5 standard
    errors, 1/sqrt(n)): each key has its own draw, not one draw for all."""
    n = 2000
    for dist in ("normal", "uniform"):
        x = np.array([list(draw_sample(Dispersion(distribution=dist), 11, i).values()) for i in range(n)])
        r = np.corrcoef(x, rowvar=False)
        off = r[~np.eye(len(_DRAW_KEYS), dtype=bool)]
        assert np.all(np.abs(off) < 5.0 / math.sqrt(n)), (dist, float(np.abs(off).max()))


def test_the_default_dispersion_limit_is_a_closed_bound():
    Dispersion(c20=1e3, c22=1e3)
    for field in ("c20", "c22"):
        with pytest.raises(StudySpecError, match=rf"^monte-carlo: dispersion {field} must be <= 1000 "):
            Dispersion(**{field: float(np.nextafter(1e3, np.inf))})


def test_the_monte_carlo_refuses_a_truth_field_naming_it():
    from asteroid_hover.core.params import ParameterError, load_config
    from asteroid_hover.io import config_path

    paper = load_config(config_path("paper"))
    truth = paper.with_(gravity=replace(paper.gravity, model="ellipsoid"))
    with pytest.raises(ParameterError, match=r"^gravity.model: the Monte Carlo disperses the degree-2 field "
                                             r"\(eq 7\) only, got ellipsoid"):
        dispersed(truth, None, np.zeros(18), draw_sample(Dispersion(), 1, 0))


def test_a_truth_field_keeps_its_own_c20_and_c22(paper_setup):
    """C20 and C22 are dispersed for a degree-2 truth only: an ellipsoid truth's field is its shape (its
    semi-axes fixed), so its plant keeps the nominal harmonics while GM and the spin are dispersed."""
    from asteroid_hover.core.environment.build import parse_truth, truth_config

    cfg, setup = paper_setup
    truth = truth_config(cfg, parse_truth("ellipsoid"), "degree2")
    assert truth.gravity.truth
    p = dict.fromkeys(_DRAW_KEYS, 0.0) | {"c20_err": 0.125, "c22_err": 0.125, "mu_err": 0.125, "omega_err": 0.125}
    plant, _ = truth_dispersed(truth, setup.model, setup.z_e, p)
    a = plant.asteroid
    assert (a.c20, a.c22) == (cfg.asteroid.c20, cfg.asteroid.c22)
    assert (a.mu, a.omega) == (cfg.asteroid.mu * 1.125, cfg.asteroid.omega * 1.125)
