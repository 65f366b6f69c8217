"""The Monte Carlo with issue 18's dispersions (spacecraft mass and inertia, measurement noise,
actuator limits): a small seeded run, and the saturation traces of its cases.

The run is short (3e4 s instead of 2e5 s) with the success bounds of the full study
(5 m / 1 deg) from 2.8e4 s on: the robust law converges in 1.9e4-2.6e4 s on the first
samples of seed 1 (docs/studies.md), while the damping law, hovering with the nominal
omega_T, keeps a drift against the true asteroid.  Everything else is the default: the
noise levels and their 50 s sample, the spacecraft dispersions, the actuator limits, the
engine (the compiled core when it builds: about 0.1 s of CPU per case here; the Python
ensemble takes about 10 s).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from asteroid_hover.core.setup import Setup
from asteroid_hover.studies.montecarlo import (DEFAULT_MAX_FORCE, DEFAULT_MAX_TORQUE, MIN_STEP, MonteCarloSpec, Noise,
                                               draw_sample, monte_carlo_chunk, run_monte_carlo)
from asteroid_hover.studies.design import load_base
from asteroid_hover.studies.saturation import observer_errors, saturation_metrics, trace_case

PAPER = Path(__file__).resolve().parents[1] / "models" / "paper.toml"


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> tuple[dict, pd.DataFrame]:
    out = tmp_path_factory.mktemp("mc")
    spec = MonteCarloSpec(n=4, laws=("robust", "damping"), deadline_s=2.8e4, horizon_s=3e4)
    summary = run_monte_carlo(PAPER, spec, out, backend="serial", progress=False, figures=False)
    return summary, pd.read_csv(out / "table.csv"), json.loads((out / "summary.json").read_text())


def test_robust_law_succeeds_where_the_damping_law_fails(small):
    summary, table, _ = small
    assert (table["status"] == "ok").all() and (table["integration"] == "ok").all()
    robust, damping = (table[table["law"] == law].set_index("sample") for law in ("robust", "damping"))
    assert robust["success"].all()
    assert (~damping["success"]).sum() >= 2
    # the damping law's failures are its attitude drift against the true asteroid, beyond 1 deg
    assert (damping.loc[~damping["success"], "final_attitude_error_deg"] > 1.0).all()
    assert summary["laws"]["robust"]["successes"] == 4


def test_noise_saturation_and_dispersions_are_recorded(small):
    summary, table, stored = small
    spec = stored["spec"]
    assert spec["noise"] == {k: getattr(Noise(), k) for k in spec["noise"]}
    assert (spec["noise"]["position_m"], spec["noise"]["attitude_deg"]) == (1.0, 0.05)
    assert stored["engine"] == spec["engine"] in ("compiled", "python")
    assert stored["engines"] == {spec["engine"]: len(table)} and set(table["engine"]) == {spec["engine"]}
    # the method, its smallest step and the step budget that ran it (resolved: part of the fingerprint)
    assert spec["min_step_s"] == MIN_STEP[spec["method"]] and spec["max_steps"] >= 6000
    assert (spec["max_torque"], spec["max_force"]) == (DEFAULT_MAX_TORQUE, DEFAULT_MAX_FORCE)
    assert spec["dispersion"]["mass"] == spec["dispersion"]["inertia"] == 0.02
    # the plants are dispersed (mass, inertia), and the torque limit binds in every run
    assert (table[["mass_err", "ixx_err", "iyy_err", "izz_err"]].abs() > 0).all().all()
    assert np.allclose(table["peak_torque_Nm"], DEFAULT_MAX_TORQUE, rtol=1e-12)
    assert (table["peak_force_N"] <= DEFAULT_MAX_FORCE * (1 + 1e-12)).all()


def test_trace_agrees_with_the_ensemble_and_the_observers_do_not_wind_up(tmp_path):
    """trace_case (one case, every controller sample recorded; compiled, and the Python loop
    integrating each sample interval alone) reproduces the Monte Carlo's run of the same sample
    (same noise), and the robust law's estimates after the saturated transient are those of the
    same case with unlimited actuators."""
    spec = MonteCarloSpec(n=1, laws=("robust",), deadline_s=3e3, horizon_s=3e3)
    base = load_base(PAPER)
    setup = Setup.load(PAPER)
    sd = spec.as_dict()
    (rec,) = monte_carlo_chunk([{"law": "robust", "sample": 0, **draw_sample(spec.dispersion, spec.seed, 0)}],
                               spec.context(base))
    z_e = setup.equilibrium.z_e
    traces = {engine: trace_case(setup, sd, "robust", 0, limited=True, engine=engine)
              for engine in ("compiled", "python")}
    assert traces["python"]["method"] == "python"
    for tr in traces.values():
        pos = np.linalg.norm(tr["z"][-1, 12:15] - z_e[12:15])
        # the same loop at rtol 1e-6: agreement far below the 1 m noise
        assert pos == pytest.approx(rec["result"]["final_position_error_m"], rel=1e-4)
    limited = traces["python"]
    m = saturation_metrics(limited, sd)
    assert m["torque_saturated_episodes"] >= 1 and m["torque_saturated_first_end_s"] > 0
    assert m["peak_command_torque_Nm"] > 10 * DEFAULT_MAX_TORQUE  # the limit binds, hard
    free = trace_case(setup, sd, "robust", 0, limited=False, engine="python")
    a, b = observer_errors(limited), observer_errors(free)
    k = int(np.searchsorted(limited["t"], m["torque_saturated_first_end_s"]))
    # the omega_T observer does not see the control (its estimate differs by what the attitude
    # trajectories differ); the disturbance estimates are within a factor 3 of the unlimited
    # run's once the transient saturation is over (a windup would leave them off by what the
    # saturated integration had gathered)
    np.testing.assert_allclose(a["omega"][k:], b["omega"][k:], rtol=0, atol=1e-2 * np.max(np.abs(b["omega"])))
    for name in ("torque", "force"):
        assert np.max(a[name][k:]) <= 3 * np.max(b[name][k:])


def test_saturation_command(tmp_path, capsys):
    """``asteroid-hover saturation``: per law the saturating cases, the times, the engine, the figure."""
    from asteroid_hover.cli.main import main

    out = tmp_path / "sat"
    assert main(["saturation", "-n", "2", "--laws", "robust,damping", "--horizon", "3000", "--deadline", "3000",
                 "--backend", "serial", "--out", str(out), "--quiet"]) == 0
    assert "|T| saturates in 2/2 cases" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["engine"] in ("compiled", "python") and summary["samples"] == [0, 1]
    for law in ("robust", "damping"):
        s = summary["laws"][law]
        assert s["cases"] == 2 and s["errors"] == 0 and s["torque_saturating_cases"] == 2
        assert 0 < s["torque_saturated_time_s"]["median"] < 3000
    assert "torque_estimate_error_after_transient" in summary["laws"]["robust"]
    assert (out / "saturation.png").stat().st_size > 0
