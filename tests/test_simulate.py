"""In-process closed-loop simulator, its integrator, result files and the ``simulate`` CLI.

Shortened horizons (the full-horizon runs are ``benchmarks/bench_scenarios.py``).
The shaping case is Hamiltonian and phase-sensitive: only envelopes and conserved
quantities are checked, never final states.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from asteroid_hover.cli import simulate as cli_simulate
from asteroid_hover.cli.main import main as cli_main
from asteroid_hover import io as fileio_module
from asteroid_hover.core.components import STATE_SCALE
from asteroid_hover.core.dynamics import STATE_NAMES, Model, casimir_residual
from asteroid_hover.core.equilibrium import find_equilibrium
from asteroid_hover.core.integrator import DOP853, IntegrationError
from asteroid_hover.core.params import Config, ParameterError
from asteroid_hover.io import atomic_write_text
from asteroid_hover.core.scenarios import initial_state
from asteroid_hover.sim.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "models" / "paper.toml"

SUMMARY_KEYS = (
    "status", "t_end", "final_position_error_m", "final_attitude_error_deg", "max_position_error_m",
    "max_attitude_error_deg", "initial_energy_error_J", "final_energy_error_J", "max_casimir_drift",
    "peak_torque_Nm", "peak_force_N", "delta_v_m_s", "wall_s",
)


@pytest.fixture(scope="module")
def exact_cfg(cfg: Config) -> Config:
    """The paper's law exactly as printed (no regularisation)."""
    return cfg.with_(dissipation=replace(cfg.dissipation, epsilon=0.0))


@pytest.fixture(scope="module")
def shaping_run(cfg):
    return simulate(cfg, "shaping", t_end=2e4, progress=False)


@pytest.fixture(scope="module")
def exact_run(exact_cfg):
    return simulate(exact_cfg, "full", t_end=2e4, progress=False)


def _non_increasing(E: np.ndarray, rel: float = 1e-9) -> bool:
    return bool(np.all(np.diff(E) <= rel * abs(E[0])))


# ------------------------------------------------------------------ scenarios
def test_uncontrolled_diverges(cfg):
    res = simulate(cfg, "uncontrolled", progress=False)
    assert res.status == "ok"
    assert res.t[-1] == pytest.approx(3e4)
    assert res.position_error.max() > 1e3  # |R - R_e| beyond 1 km within 3e4 s
    assert np.all(res.u == 0.0)
    assert res.casimir_drift.max() < 1e-11
    # Uncontrolled: H itself (F with the multipliers) is conserved: to ~1e-10 at the step ends (43 steps of
    # ~700 s at rtol 1e-11), to 3e-8 at the output times between them (the dense output's interpolant).
    assert res.summary()["max_relative_energy_change"] < 1e-7


def test_shaping_bounded_and_conservative(shaping_run):
    res = shaping_run
    s = res.summary()
    assert s["status"] == "ok" and s["t_end"] == pytest.approx(2e4)
    assert s["max_position_error_m"] < 200.0
    assert s["max_attitude_error_deg"] < 15.0
    E = res.energy_error
    assert np.max(np.abs(E - E[0])) <= 1e-8 * abs(E[0])  # a Hamiltonian system: F_C conserved
    assert s["max_relative_energy_change"] < 1e-8
    assert s["max_casimir_drift"] < 1e-11
    # It does not converge either: the libration keeps its energy.
    assert s["final_energy_error_J"] > 0.9 * s["initial_energy_error_J"]
    assert s["rhs_evaluations"] > 0 and s["wall_s"] > 0.0


def test_full_law_regularised_energy_non_increasing(cfg):
    res = simulate(cfg, "full", t_end=2e4, progress=False)
    s = res.summary()
    assert res.controller.dissipation.law == "paper" and res.controller.dissipation.epsilon > 0.0
    assert s["status"] == "ok"
    E = res.energy_error
    assert _non_increasing(E)
    assert s["energy_non_increasing"]
    assert E[-1] < 0.25 * E[0]
    assert s["max_casimir_drift"] < 1e-11
    assert s["max_position_error_m"] < 200.0


def test_damping_law_converges(cfg):
    res = simulate(cfg, "damping", t_end=2e4, progress=False)
    s = res.summary()
    assert s["status"] == "ok"
    E = res.energy_error
    assert _non_increasing(E)
    i = np.searchsorted(res.t, 1e4)
    assert E[i] < 0.5 * E[0] and E[-1] < 0.5 * E[i]  # decays, and keeps decaying
    assert E[-1] < 0.2 * E[0]
    assert s["final_position_error_m"] < 0.2 * s["max_position_error_m"]
    assert s["max_casimir_drift"] < 1e-11


def test_exact_paper_law_stops_with_clear_status(exact_run):
    """epsilon = 0: the discontinuous law collapses the step; the run fails fast and says why."""
    res = exact_run
    s = res.summary()
    assert s["status"] == "failed"
    assert "step size collapsed" in s["message"]
    assert "not smooth" in s["message"]
    assert 1e4 < s["t_end"] < 2e4  # the collapse comes at about 18,400 s
    assert s["t_end_requested"] == 2e4
    # detected, not crawled through: ~1e5 evaluations (2x a smooth run of the whole horizon), not
    # the millions a step creeping through the switch would take (its wall time: benchmarks/bench_wall.py)
    assert s["rhs_evaluations"] < 5e5
    # Up to the collapse the record is valid and the energy decreased.
    E = res.energy_error
    assert np.all(np.isfinite(res.z)) and E[-1] < E[0]
    assert s["max_casimir_drift"] < 1e-11


def test_sampled_zoh_pumps_energy_predictor_corrector_does_not(cfg):
    """Potential shaping sampled at h = 5 s: ZOH (a delay of h/2) grows F_C, predictor-corrector keeps it."""
    runs = {c: simulate(cfg, "shaping", t_end=1000.0, sample_step=5.0, coupling=c, progress=False)
            for c in ("zoh-gauss-seidel", "zoh-jacobi", "predictor-corrector")}
    growth = {c: r.energy_error[-1] / r.energy_error[0] - 1.0 for c, r in runs.items()}
    assert all(r.status == "ok" and r.t[-1] == pytest.approx(1000.0) for r in runs.values())
    assert growth["zoh-gauss-seidel"] > 0.05
    assert growth["zoh-jacobi"] > 2.0 * growth["zoh-gauss-seidel"]  # a delay of 3h/2
    pc = runs["predictor-corrector"].energy_error
    assert np.max(np.abs(pc - pc[0])) < 1e-3 * pc[0]
    assert runs["predictor-corrector"].summary()["max_casimir_drift"] < 1e-11
    assert runs["predictor-corrector"].stats["rollbacks"] == 200


def test_predictor_corrector_is_second_order(cfg):
    """Predictor-corrector converges to the continuous-time loop like h^2 (damping law, 200 s)."""
    kw = dict(t_end=200.0, output_step=5.0, progress=False)
    cont = simulate(cfg, "damping", **kw)
    err = {}
    for h in (1.0, 0.5):
        samp = simulate(cfg, "damping", sample_step=h, coupling="predictor-corrector", **kw)
        np.testing.assert_allclose(samp.t, cont.t)
        err[h] = np.max(np.abs(samp.z[:, 12:15] - cont.z[:, 12:15]))  # m
        assert samp.summary()["delta_v_m_s"] == pytest.approx(cont.summary()["delta_v_m_s"], rel=1e-2)
    assert err[1.0] < 2e-2
    assert 3.0 < err[1.0] / err[0.5] < 5.0


# ------------------------------------------------------------------ output files
def test_csv_columns_and_json_keys(shaping_run, tmp_path):
    paths = shaping_run.write(tmp_path / "out", figures=False)
    assert set(paths) == {"csv", "json"}
    summary = json.loads(paths["json"].read_text())
    for key in SUMMARY_KEYS:
        assert key in summary, key
    assert summary["status"] == "ok"
    assert summary["t_end"] == pytest.approx(2e4)
    assert isinstance(summary["wall_s"], float)
    lines = paths["csv"].read_text().splitlines()
    labels = [h.strip('"') for h in lines[0].split(",")]
    assert all(label.endswith("]") and " [" in label for label in labels)  # every column names its unit
    header = [label.rsplit(" [", 1)[0] for label in labels]
    assert labels[0] == "time [s]" and labels[13] == "R[1] [m]" and labels[22] == "F[1] [N]"
    expected = [f"{b}[{i}]" for b in ("Pi", "alpha", "beta", "gamma", "R", "P") for i in (1, 2, 3)]
    assert header[1:19] == expected == list(STATE_NAMES)
    assert header[19:25] == ["T[1]", "T[2]", "T[3]", "F[1]", "F[2]", "F[3]"]
    assert {"energy_error", "casimir_residual", "position_error", "attitude_error_deg"} <= set(header)
    assert len(lines) == 1 + shaping_run.t.size
    data = np.loadtxt(paths["csv"], delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data[:, 0], shaping_run.t)  # %.17g round-trips exactly
    np.testing.assert_array_equal(data[:, 1:19], shaping_run.z)
    assert not list((tmp_path / "out").glob(".*tmp"))


def test_figures_written(cfg, tmp_path):
    res = simulate(cfg, "damping", t_end=400.0, progress=False)
    paths = res.write(tmp_path, figures=True)
    pngs = [p for k, p in paths.items() if str(p).endswith(".png")]
    assert len(pngs) >= 3
    for p in pngs:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_atomic_write_leaves_no_partial_file(tmp_path, monkeypatch):
    target = tmp_path / "summary.json"
    atomic_write_text(target, "old\n")

    def broken_fsync(fd):
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(fileio_module.os, "fsync", broken_fsync)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_text(target, "new content that must not appear\n")
    assert target.read_text() == "old\n"  # the old file is intact
    fresh = tmp_path / "fresh.csv"
    with pytest.raises(OSError):
        atomic_write_text(fresh, "x" * 100_000)
    assert not fresh.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]  # no temporary left


def test_result_write_failure_leaves_no_partial_file(shaping_run, tmp_path, monkeypatch):
    out = tmp_path / "run"
    original = fileio_module.os.replace

    def fail_on_json(src, dst):
        if str(dst).endswith("summary.json"):
            raise OSError("rename failed (simulated)")
        return original(src, dst)

    monkeypatch.setattr(fileio_module.os, "replace", fail_on_json)
    with pytest.raises(OSError, match="rename failed"):
        shaping_run.write(out, figures=False)
    assert sorted(p.name for p in out.iterdir()) == ["timeseries.csv"]  # complete CSV, no JSON, no temporaries
    assert len((out / "timeseries.csv").read_text().splitlines()) == 1 + shaping_run.t.size


# ------------------------------------------------------------------ integrator
@pytest.fixture(scope="module")
def uncontrolled(cfg):
    model = Model(cfg.asteroid, cfg.spacecraft)
    z0 = initial_state(cfg, find_equilibrium(cfg, model))
    return model, z0


def test_dop853_matches_scipy(uncontrolled):
    model, z0 = uncontrolled
    rtol, atol = 1e-10, 1e-10 * STATE_SCALE

    def fun(t, y):
        return model.rhs_list(y.tolist(), [0.0] * 6)

    ode = DOP853(fun, rtol=rtol, atol=atol, beta=0.0)   # scipy's step-size controller
    y = ode.integrate(0.0, z0, 3000.0)
    ref = solve_ivp(fun, (0.0, 3000.0), z0, method="DOP853", rtol=rtol, atol=atol)
    assert ref.success
    assert np.max(np.abs(y - ref.y[:, -1]) / STATE_SCALE) < 1e-9
    assert abs(ode.nfev - ref.nfev) <= 0.1 * ref.nfev  # the same method, the same step control
    assert casimir_residual(y) < 1e-12


def test_dop853_restart_replays_bit_identically(uncontrolled):
    model, z0 = uncontrolled

    def fun(t, y):
        return model.rhs_list(y.tolist(), [0.0] * 6)

    ode = DOP853(fun, rtol=1e-10, atol=1e-10 * STATE_SCALE)
    y1 = ode.integrate(0.0, z0, 500.0)
    saved = json.loads(json.dumps(ode.get_state()))  # JSON-serialisable
    nfev_0 = ode.nfev
    ya = ode.integrate(500.0, y1, 1500.0)
    ya = ode.integrate(1500.0, ya, 2000.0)
    nfev_a = ode.nfev - nfev_0  # the counters are statistics: they are not rolled back
    fresh = DOP853(fun, rtol=1e-10, atol=1e-10 * STATE_SCALE)
    fresh.set_state(saved)
    yb = fresh.integrate(500.0, y1, 1500.0)
    yb = fresh.integrate(1500.0, yb, 2000.0)
    assert np.array_equal(ya, yb)
    assert fresh.nfev == nfev_a and fresh.get_state() == ode.get_state()


def test_dop853_batch(uncontrolled):
    """An (N, n) batch shares the step; each row matches its own integration to the tolerance."""
    model, z0 = uncontrolled
    Z0 = np.vstack([z0, z0 + 1e-3 * STATE_SCALE * np.r_[np.zeros(12), np.ones(6)]])

    def fun(t, y):
        return model.vector_field(y)

    y = DOP853(fun, rtol=1e-10, atol=1e-10 * STATE_SCALE).integrate(0.0, Z0, 1000.0)
    for row, start in zip(y, Z0):
        one = DOP853(fun, rtol=1e-10, atol=1e-10 * STATE_SCALE).integrate(0.0, start, 1000.0)
        assert np.max(np.abs(row - one) / STATE_SCALE) < 1e-8


def test_dop853_collapse_raises_quickly():
    """A discontinuous right-hand side (x' = -sign(x)) collapses the step: IntegrationError, fast."""
    calls = []
    ode = DOP853(lambda t, y: calls.append(t) or -np.sign(y), rtol=1e-10, atol=1e-12)
    with pytest.raises(IntegrationError, match="collapsed") as exc:
        ode.integrate(0.0, np.array([1.0]), 3.0)
    assert exc.value.kind == "collapse"
    assert len(calls) < 1e5  # detected after a bounded number of steps (the wall time: benchmarks/bench_wall.py)


def test_dop853_step_budget():
    ode = DOP853(lambda t, y: -np.sign(y), rtol=1e-10, atol=1e-12, min_step=0.0, max_steps=500)
    with pytest.raises(IntegrationError, match="more than 500 steps") as exc:
        ode.integrate(0.0, np.array([1.0]), 3.0)
    assert exc.value.kind == "budget"


def test_dop853_non_finite():
    ode = DOP853(lambda t, y: y * np.inf, rtol=1e-8, atol=1e-8)
    with pytest.raises(IntegrationError, match="non-finite") as exc:
        ode.integrate(0.0, np.array([1.0]), 1.0)
    assert exc.value.kind == "non-finite"
    with pytest.raises(ValueError, match="kind: must be one of collapse, budget, non-finite"):
        IntegrationError("why", "collapsed")


def test_dop853_bad_arguments():
    with pytest.raises(ValueError, match="rtol"):
        DOP853(lambda t, y: y, rtol=0.0, atol=1e-8)
    with pytest.raises(ValueError, match="atol"):
        DOP853(lambda t, y: y, rtol=1e-8, atol=-1.0)
    with pytest.raises(ValueError, match="before"):
        DOP853(lambda t, y: y, rtol=1e-8, atol=1e-8).integrate(1.0, np.array([1.0]), 0.0)


# ------------------------------------------------------------------ CLI
def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="asteroid-hover")
    cli_simulate.register(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


def test_cli_simulate_writes_outputs(tmp_path, capsys):
    out = tmp_path / "shaping"
    args = _parse(["simulate", "--config", str(PAPER), "--scenario", "shaping", "--t-end", "2000",
                   "--out", str(out), "--no-figures", "--quiet"])
    assert args.func is cli_simulate.run
    assert cli_simulate.run(args) == 0
    printed = capsys.readouterr().out
    assert "Scenario shaping" in printed and "max |R - R_e|" in printed and "m" in printed
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "timeseries.csv"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["t_end"] == pytest.approx(2000.0)


def test_cli_simulate_sampled(tmp_path):
    out = tmp_path / "s"
    args = _parse(["simulate", "--config", str(PAPER), "--scenario", "damping", "--t-end", "200",
                   "--sample-step", "10", "--coupling", "zoh-gauss-seidel", "--output-step", "50",
                   "--out", str(out), "--no-figures", "--quiet"])
    assert cli_simulate.run(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["coupling"] == "zoh-gauss-seidel" and summary["mode"] == "sampled"
    data = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 0], [0.0, 50.0, 100.0, 150.0, 200.0])


def test_cli_simulate_default_out_dir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = _parse(["simulate", "--config", str(PAPER), "--scenario", "uncontrolled", "--t-end", "100",
                   "--no-figures", "--quiet"])
    assert cli_simulate.run(args) == 0
    # in-process results beside, never over, the FMU co-simulation's build/results/<scenario>
    summary = json.loads((tmp_path / "build" / "results" / "in-process" / "uncontrolled" / "summary.json").read_text())
    assert summary["engine"] in ("compiled", "python")  # in-process (the co-simulation's is fmpy)


@pytest.mark.parametrize("argv, match", [
    (["--scenario", "shaping", "--t-end", "-5"], "--t-end"),  # the option typed, not the table key
    (["--scenario", "shaping", "--sample-step", "0"], "--sample-step"),
    (["--scenario", "nonsense"], "unknown scenario"),
    (["--scenario", "shaping", "--coupling", "zoh-jacobi"], "--sample-step"),
    (["--scenario", "shaping", "--rtol", "2"], "--rtol"),
])
def test_cli_simulate_bad_input_exits_2(tmp_path, capsys, argv, match):
    # Through the entry point: only main turns bad input into exit status 2 (argparse, for an
    # option whose type checks it: --rtol).
    try:
        code = cli_main(["simulate", "--config", str(PAPER), "--out", str(tmp_path / "x"), "--no-figures",
                         "--quiet", *argv])
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("asteroid-hover") and ": error:" in err and match in err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_cli_simulate_missing_config_exits_2(tmp_path, capsys):
    assert cli_main(["simulate", "--config", str(tmp_path / "none.toml"), "--scenario", "shaping", "--quiet"]) == 2
    assert capsys.readouterr().err.startswith("asteroid-hover: error:")


def test_cli_simulate_failed_run_exits_1(exact_run, tmp_path, capsys, monkeypatch):
    """A failed run: exit 1, the reason printed, the samples up to the failure written."""
    res = exact_run
    monkeypatch.setattr(cli_simulate, "simulate", lambda *a, **k: res)
    out = tmp_path / "full"
    args = _parse(["simulate", "--config", str(PAPER), "--scenario", "full", "--out", str(out),
                   "--no-figures", "--quiet"])
    assert cli_simulate.run(args) == 1
    captured = capsys.readouterr()
    assert "failed" in captured.out
    assert "step size collapsed" in captured.err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["t_end"] < 2e4


def test_cli_bad_coupling_is_a_usage_error():
    with pytest.raises(SystemExit) as exc:
        _parse(["simulate", "--config", str(PAPER), "--scenario", "shaping", "--coupling", "magic"])
    assert exc.value.code == 2


def test_parameter_error_from_scenario(cfg):
    with pytest.raises(ParameterError, match="coupling"):
        simulate(cfg, "shaping", t_end=100.0, sample_step=1.0, coupling="magic", progress=False)


def test_the_relay_hint_follows_the_failures_cause_not_its_words(cfg, exact_cfg, exact_run):
    """The paper's law's epsilon hint is chosen by the typed cause (a stalled step: collapse or
    budget), whatever the message says: a message that merely contains "collapsed" gets none."""
    from types import SimpleNamespace

    from asteroid_hover.core.scenarios import get_scenario

    paper, damping = get_scenario(cfg, "full"), get_scenario(cfg, "damping")
    assert paper.law == "paper" and damping.law != "paper"
    hint = cli_simulate._hint
    # the real failure (epsilon = 0: the law exactly as printed), the compiled engine's status code
    assert exact_run.status == "failed" and exact_run.cause == "collapse" and exact_run.stats["engine"] == "compiled"
    assert "[dissipation] epsilon = 0 times omega_T" in hint(exact_run, paper, exact_cfg)
    python = simulate(exact_cfg, "full", t_end=2e4, progress=False, engine="python")
    assert python.status == "failed" and python.cause == "budget"  # the Python DOP853's: its step budget
    assert hint(python, paper, exact_cfg) == hint(exact_run, paper, exact_cfg)
    for cause, message in (("collapse", "the plant stopped"), ("budget", "more than 2000 steps")):
        assert "a larger epsilon smooths it" in hint(SimpleNamespace(cause=cause, message=message), paper, cfg)
        assert hint(SimpleNamespace(cause=cause, message=message), damping, cfg) == ""
    for cause in (None, "non-finite"):
        words = SimpleNamespace(cause=cause, message="controller failed: its estimate collapsed to 0")
        assert hint(words, paper, cfg) == ""


def test_a_relay_like_paper_law_names_epsilon(tmp_path, capsys):
    """Eros with the paper's gains: F_C's error (839 J) times eta13 saturates v/|v| above
    epsilon omega_T = 3e-10 rad/s, the law switches like a relay at t = 0 and the step collapses.
    The failure names the setting that smooths it, and that setting does: epsilon = 1e-3 runs."""
    out = tmp_path / "eros"
    assert cli_main(["simulate", "--config", "eros", "--scenario", "full", "--t-end", "2000", "--no-figures",
                     "--quiet", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "collapsed" in err[0] and "[dissipation] epsilon = 1e-06" in err[0], err
    smooth = tmp_path / "eros_smooth.toml"
    text = (fileio_module.PRESET_DIR / "eros.toml").read_text()
    smooth.write_text(text.replace("epsilon = 1e-6", "epsilon = 1e-3", 1))
    assert "epsilon = 1e-3" in smooth.read_text()
    assert cli_main(["simulate", "--config", str(smooth), "--scenario", "full", "--t-end", "2000", "--no-figures",
                     "--quiet", "--out", str(tmp_path / "smooth")]) == 0
