"""Design studies (issue 7): batch backends, resume, stability map, gain study, Monte Carlo, ensembles."""

from __future__ import annotations

import json
import os
import signal
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from asteroid_hover.studies.batch import Study, StudySpecError, case_id, echo_chunk, load_records, run_study
from asteroid_hover.core.controllers import make_controller
from asteroid_hover.core.dynamics import Model
from asteroid_hover.sim.ensemble import PlantBatch, reference_solve_ivp, run_closed_loop
from asteroid_hover.core.equilibrium import find_equilibrium
from asteroid_hover.studies.montecarlo import Dispersion, MonteCarloSpec, run_monte_carlo, wilson_interval
from asteroid_hover.core.params import ParameterError, load_config
from asteroid_hover.core.scenarios import initial_state
from asteroid_hover.sim.simulate import simulate
from asteroid_hover.studies.design import (
    apply_overrides, grid_cases, load_base, parse_grid, preset_report, run_stability_map, stability_map_study,
)

ROOT = Path(__file__).resolve().parents[1]


def cli(argv: list[str]) -> int:
    """The study subcommands as ``asteroid-hover`` runs them (the CLI's entry point and its error rule)."""
    from asteroid_hover.cli.main import main

    return main(argv)


PAPER = ROOT / "models" / "paper.toml"


# ----------------------------------------------------------------------------- stability map
@pytest.fixture(scope="module")
def paper_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("map")
    grid = {"sigma_x": np.linspace(-1, 1, 21).round(12).tolist(), "sigma_y": np.linspace(-1, 1, 21).round(12).tolist()}
    summary = run_stability_map(PAPER, grid, out, backend="serial", progress=False)
    return out, summary


def test_stability_map_of_the_paper_case(paper_map):
    out, summary = paper_map
    table = pd.read_csv(out / "table.csv")
    assert len(table) == 21 * 21
    for col in ("sigma_x", "sigma_y", "energy_casimir_stable", "max_real_part", "region"):
        assert col in table.columns
    assert (table["status"] == "ok").all()
    # The paper's spacecraft (0.3, -0.4) is in the unstable region (grid point and base point).
    row = table[(table["sigma_x"] == 0.3) & (table["sigma_y"] == -0.4)].iloc[0]
    assert row["region"] == "linearly unstable" and row["max_real_part"] == pytest.approx(3.375e-4, rel=1e-3)
    assert summary["base_point"]["region"] == "linearly unstable"
    # sigma_y = 1 has no rigid body (eq 65); the natural equilibrium is never energy-Casimir stable here.
    assert (table.loc[table["sigma_y"] == 1.0, "region"] == "non-physical").all()
    assert summary["regions"]["energy-Casimir certified"] == 0
    phys = table[table["region"] != "non-physical"]
    assert (phys["region"] == "linearly unstable").all() and (phys["max_real_part"] > 0).all()
    for name in ("map.png", "summary.json", "results.jsonl", "study.json"):
        assert (out / name).stat().st_size > 0
    # The Parquet copy holds the same table with its types: the verdict stays a (nullable:
    # no verdict for a non-physical body) boolean instead of CSV text.
    pq = pd.read_parquet(out / "table.parquet")
    assert list(pq.columns) == list(table.columns) and len(pq) == len(table)
    assert pd.api.types.is_bool_dtype(pq["energy_casimir_stable"])
    assert pq["energy_casimir_stable"].isna().sum() == (table["region"] == "non-physical").sum()
    pd.testing.assert_frame_equal(pq[["sigma_x", "sigma_y", "max_real_part", "region"]],
                                  table[["sigma_x", "sigma_y", "max_real_part", "region"]], check_dtype=False)


def test_stability_map_regions_over_asteroid_parameters(tmp_path):
    # On the v axis with a fast-spinning body (small omega -> no root, large omega -> equilibria), the
    # map must contain several regions, and every row must have a region.
    grid = {"c22": [0.05, 0.2], "omega": [2.9089e-4, 6e-4]}
    summary = run_stability_map(PAPER, grid, tmp_path, backend="serial", progress=False, axis="v", figures=False)
    table = pd.read_csv(tmp_path / "table.csv")
    assert set(table["region"]) <= {"energy-Casimir certified", "spectrally stable (marginal), not certified", "linearly unstable", "non-physical",
                                    "no equilibrium"}
    assert summary["cases"] == 4 and summary["errors"] == 0


# ----------------------------------------------------------------------------- backends
def _small_map(tmp: Path, name: str, **kw):
    grid = {"sigma_x": [-0.5, 0.0, 0.3, 0.6], "sigma_y": [-0.4, 0.0, 0.5]}
    run_stability_map(PAPER, grid, tmp / name, progress=False, figures=False, **kw)
    return pd.read_csv(tmp / name / "table.csv")


def test_local_and_dask_give_the_same_table(tmp_path):
    distributed = pytest.importorskip("distributed")
    local = _small_map(tmp_path, "local", backend="local", workers=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
            distributed.Client(cl) as client:
        dask = _small_map(tmp_path, "dask", client=client)
    pd.testing.assert_frame_equal(local, dask)
    assert (local["status"] == "ok").all() and len(local) == 12


def test_killed_dask_worker_every_case_done_exactly_once(tmp_path):
    distributed = pytest.importorskip("distributed")
    cases = [{"x": float(i)} for i in range(24)]
    study = Study("kill", echo_chunk, cases, context={"sleep_s": 0.25}, chunk_size=1)
    killed = []
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
            distributed.Client(cl) as client:
        pids = client.run(os.getpid)

        def kill_one(rec):
            if not killed and len(load_records(tmp_path / "results.jsonl")) >= 4:
                pid = next(iter(pids.values()))
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

        run = run_study(study, tmp_path, client=client, progress=False, on_record=kill_one)
    assert killed
    table = run.table
    assert (table["status"] == "ok").all() and len(table) == 24
    assert table["y"].tolist() == [x * x for x in range(24)]
    lines = (tmp_path / "results.jsonl").read_text().splitlines()
    counts = Counter(json.loads(line)["case_id"] for line in lines)
    assert len(counts) == 24 and set(counts.values()) == {1}          # recorded exactly once
    assert {case_id(c) for c in cases} == set(counts)
    assert killed[0] in {r["result"]["pid"] for r in run.records.values()}  # the killed worker had done work
    assert len({r["result"]["pid"] for r in run.records.values()}) >= 2


def test_resume_after_interruption_skips_finished_cases(tmp_path):
    cases = [{"x": float(i)} for i in range(10)]
    study = Study("resume", echo_chunk, cases, chunk_size=1)

    class Stop(Exception):
        pass

    def stop_after_four(rec, seen=[]):  # noqa: B006 - a counter
        seen.append(rec["case_id"])
        if len(seen) == 4:
            raise Stop

    with pytest.raises(Stop):
        run_study(study, tmp_path, backend="serial", progress=False, on_record=stop_after_four)
    assert len(load_records(tmp_path / "results.jsonl")) == 4
    with open(tmp_path / "results.jsonl", "a") as fh:   # a torn line, as from a kill mid-write
        fh.write('{"case_id": "abc", "sta')
    run = run_study(study, tmp_path, backend="local", workers=2, progress=False)
    assert run.stats["done_before"] == 4 and run.stats["executed"] == 6
    assert (run.table["status"] == "ok").all()
    counts = Counter(json.loads(line)["case_id"] for line in (tmp_path / "results.jsonl").read_text().splitlines())
    assert set(counts.values()) == {1} and len(counts) == 10
    again = run_study(study, tmp_path, backend="serial", progress=False)
    assert again.stats["executed"] == 0 and again.stats["done_before"] == 10
    # A different study may not resume into the same folder.
    with pytest.raises(StudySpecError, match="different study"):
        run_study(Study("resume", echo_chunk, cases, context={"sleep_s": 0.0}), tmp_path, backend="serial")


def test_ctrl_c_in_a_local_study_leaves_no_pool_thread_or_worker(tmp_path):
    """Ctrl-C (here raised by the record callback, in the main thread, as a signal's is) stops
    the pool before it propagates: no worker process and no pool manager thread outlive it. A
    manager thread still running at exit closes its wake-up pipe while the interpreter's exit
    handler writes to it ("Bad file descriptor" after Ctrl-C, CPython gh-125451)."""
    import multiprocessing
    import threading

    before = set(threading.enumerate())
    study = Study("ctrl-c", echo_chunk, [{"x": float(i), "sleep_s": 0.2} for i in range(40)], chunk_size=1)

    def ctrl_c(rec):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(study, tmp_path, backend="local", workers=2, progress=False, on_record=ctrl_c)
    assert len(load_records(tmp_path / "results.jsonl")) >= 1
    assert not [t for t in threading.enumerate() if t not in before and t.is_alive() and not t.daemon]
    assert not multiprocessing.active_children()


def test_a_chunks_records_share_one_fsync(tmp_path, monkeypatch):
    """Each record is one line of results.jsonl, and the records of a chunk, arriving together,
    are synced together: one fsync of the store per chunk (at 5 ms a sync, one per case bounded a
    study at 200 cases a second)."""
    import os

    synced = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(os.fstat(fd).st_ino), real(fd))[1])
    run = run_study(Study("sync", echo_chunk, [{"x": float(i)} for i in range(10)], chunk_size=4), tmp_path,
                    backend="serial", progress=False)
    assert run.stats["executed"] == 10 and (run.table["status"] == "ok").all()
    assert synced.count((tmp_path / "results.jsonl").stat().st_ino) == 3
    assert len(load_records(tmp_path / "results.jsonl")) == 10


def test_a_failing_case_is_recorded_and_the_study_goes_on(tmp_path):
    cases = [{"x": 1.0}, {"x": 2.0, "fail": True}, {"x": 3.0}]
    run = run_study(Study("fail", echo_chunk, cases, chunk_size=2), tmp_path, backend="local", workers=2,
                    progress=False)
    assert run.table["status"].tolist() == ["ok", "error", "ok"]
    assert "asked to fail" in run.table["error"][1]
    assert run.table["y"][2] == 9.0


# ----------------------------------------------------------------------------- bad specifications
def test_bad_specifications_fail_before_any_work(tmp_path, capsys):
    with pytest.raises(StudySpecError, match="empty grid"):
        parse_grid("sigma_x=-1:1:0")
    with pytest.raises(StudySpecError, match="empty grid"):
        grid_cases({"sigma_x": []})
    with pytest.raises(StudySpecError, match="unknown parameter 'sigma_z'"):
        parse_grid("sigma_z=0:1:3")
    with pytest.raises(StudySpecError, match="no parameter"):
        grid_cases({})
    with pytest.raises(StudySpecError, match="omega"):
        grid_cases({"omega": [1e-4, -1e-4]}, load_base(PAPER))
    with pytest.raises(StudySpecError, match="unknown parameter 'eta10'"):
        stability_map_study(load_base(PAPER), {"eta10": [1.0]})
    with pytest.raises(StudySpecError, match="position_m must be a finite number >= 0"):
        Dispersion(position_m=-1.0)
    with pytest.raises(StudySpecError, match="N must be"):
        MonteCarloSpec(n=0)
    with pytest.raises(StudySpecError, match="unknown law"):
        MonteCarloSpec(laws=("pid",))
    assert issubclass(StudySpecError, ParameterError)
    # Through the CLI: exit status 2, one line, and no output folder (nothing ran).
    for argv in (["map-stability", "--grid", "sigma_x=1:2:0"], ["map-stability", "--grid", "foo=0:1:2"],
                 ["monte-carlo", "--position", "-5"], ["monte-carlo", "--c22-error", "-0.1"],
                 ["gain-study", "--pairs", "eta10:eta99"]):
        out = tmp_path / argv[0] / str(len(list(tmp_path.iterdir())))
        assert cli([*argv, "--out", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert err.startswith("asteroid-hover: error: ") and err.count("\n") == 1
        assert not out.exists()


# ----------------------------------------------------------------------------- ensembles
@pytest.fixture(scope="module")
def paper():
    cfg = load_config(PAPER)
    model = Model(cfg.asteroid, cfg.spacecraft)
    return cfg, model, find_equilibrium(cfg, model)


@pytest.mark.parametrize("law, scenario, tol_R, tol_dc", [("damping", "damping", 3e-5, 3e-8),
                                                           ("paper", "full", 1e-4, 1e-6)])
def test_ensemble_agrees_with_simulate(paper, law, scenario, tol_R, tol_dc):
    """Three initial states in one ensemble vs three simulate() runs: same integrator pair, same tolerance.

    Stated tolerance over 4000 s at rtol = 1e-8: the damping law 3e-5 m in position (rtol of |R_e|
    ~ 1.2e3 m: simulate's compiled run does not land on the output times, the ensemble does, so the
    two step sequences differ and agree to the tolerance) and 3e-8 in the direction cosines; the paper's law (epsilon = 1e-6: steep unit vectors, step sequences that part
    at round-off) 1e-4 m and 1e-6; delta-v to 1e-6 relative.
    """
    cfg, model, eq = paper
    offsets = ([0.0, 0.03, 0.03], [0.02, -0.01, 0.0], [-0.01, 0.0, 0.02])
    rotations = ([0.0, 0.0, 10.0], [5.0, 0.0, 0.0], [0.0, -3.0, 2.0])
    ctrl = make_controller(cfg, law=law, model=model, equilibrium=eq)
    refs, z0 = [], []
    for off, rot in zip(offsets, rotations):
        c = apply_overrides(load_base(PAPER), {})
        from dataclasses import replace

        c = c.with_(initial=replace(c.initial, position_offset=tuple(off), rotation_deg=tuple(rot)))
        refs.append(simulate(c, scenario, t_end=4000.0, output_step=200.0, rtol=1e-8, progress=False))
        z0.append(initial_state(c, eq))
    ens = run_closed_loop(PlantBatch([model] * 3), ctrl, np.array(z0), 4000.0, 200.0, rtol=1e-8, keep_states=True)
    assert list(ens.status) == ["ok"] * 3
    for k, ref in enumerate(refs):
        assert np.allclose(ens.t, ref.t)
        assert np.max(np.abs(ens.z[:, k, 12:15] - ref.z[:, 12:15])) < tol_R
        assert np.max(np.abs(ens.z[:, k, 3:12] - ref.z[:, 3:12])) < tol_dc
        assert ens.force_impulse_Ns[k] == pytest.approx(ref.stats["force_impulse_Ns"], rel=1e-6)
        assert np.allclose(ens.position_error[k], ref.position_error, atol=tol_R)


def test_ensemble_with_dispersed_plants_agrees_with_solve_ivp(paper):
    cfg, model, eq = paper
    from dataclasses import replace

    plants = [Model(replace(cfg.asteroid, mu=cfg.asteroid.mu * f, omega=cfg.asteroid.omega * g), cfg.spacecraft)
              for f, g in ((1.02, 0.99), (0.97, 1.01))]
    ctrl = make_controller(cfg, law="damping", model=model, equilibrium=eq)
    z0 = np.tile(initial_state(cfg, eq), (2, 1))
    ens = run_closed_loop(PlantBatch(plants), ctrl, z0, 3000.0, 300.0, rtol=1e-9, keep_states=True)
    for k, plant in enumerate(plants):
        ref = reference_solve_ivp(plant, ctrl, z0[k], 3000.0, 300.0, rtol=1e-9)
        # Different step sequences (scipy's solve_ivp vs the ensemble): 1e-5 m over 3000 s.
        assert np.max(np.abs(ens.z[:, k, 12:15] - ref["z"][:, 12:15])) < 1e-5
        assert ens.force_impulse_Ns[k] == pytest.approx(ref["force_impulse_Ns"], rel=1e-6)
    # The plants differ, so the two runs must differ.
    assert np.max(np.abs(ens.z[-1, 0] - ens.z[-1, 1])) > 1e-3


def test_plant_batch_matches_model(paper):
    cfg, model, eq = paper
    from dataclasses import replace

    models = [model, Model(replace(cfg.asteroid, c22=0.1), cfg.spacecraft)]
    z = np.tile(initial_state(cfg, eq), (2, 1))
    u = np.array([[1e-3, 0, 0, 0, 1e-2, 0], [0, 2e-3, 0, 1e-2, 0, 0]])
    batch = PlantBatch(models).vector_field(z, u)
    for k, m in enumerate(models):
        assert np.array_equal(batch[k], m.vector_field(z[k], u[k]))


# ----------------------------------------------------------------------------- Monte Carlo, gains, presets
def test_wilson_interval():
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson_interval(10, 10)
    assert lo == pytest.approx(0.7225, abs=1e-4) and hi == 1.0
    lo, hi = wilson_interval(50, 100)
    assert lo == pytest.approx(0.4038, abs=1e-4) and hi == pytest.approx(0.5962, abs=1e-4)


def test_small_monte_carlo_both_laws(tmp_path):
    spec = MonteCarloSpec(n=3, laws=("paper", "damping"), deadline_s=4e3, horizon_s=6e3, output_step_s=500.0,
                          position_bound_m=80.0, attitude_bound_deg=25.0, max_force=0.5, max_torque=1.0)
    summary = run_monte_carlo(PAPER, spec, tmp_path, backend="serial", progress=False)
    table = pd.read_csv(tmp_path / "table.csv")
    assert len(table) == 6 and (table["status"] == "ok").all() and (table["integration"] == "ok").all()
    assert set(table["law"]) == {"paper", "damping"}
    assert (table["peak_force_N"] <= 0.5 + 1e-12).all() and (table["peak_torque_Nm"] <= 1.0 + 1e-12).all()
    # Same samples for both laws (paired comparison).
    a = table[table["law"] == "paper"].drop(columns=["law"]).iloc[:, :17].to_numpy()
    b = table[table["law"] == "damping"].drop(columns=["law"]).iloc[:, :17].to_numpy()
    assert np.array_equal(a, b)
    for law in ("paper", "damping"):
        s = summary["laws"][law]
        assert s["cases"] == 3 and 0.0 <= s["wilson95"][0] <= s["success_rate"] <= s["wilson95"][1] <= 1.0
    for name in ("distributions.png", "envelopes.png", "summary.json"):
        assert (tmp_path / name).stat().st_size > 0


def test_gain_study_small(tmp_path):
    from asteroid_hover.studies.design import gain_study

    summary = gain_study(PAPER, tmp_path, pairs=[("eta10", "eta11")], n=4, decades=(-4.0, 1.0), horizon=2e4,
                         output_step=200.0, rtol=1e-7, check_gains=("eta2", "eta10"), backend="local", workers=2,
                         progress=False)
    thr = pd.read_csv(tmp_path / "thresholds.csv")
    assert set(thr["gain"]) == {"eta2", "eta3", "eta6", "eta10", "eta11", "eta12"}
    assert thr.set_index("gain").loc["eta10", "boundary"] == pytest.approx(1.5078e-3, rel=1e-3)
    table = pd.read_csv(tmp_path / "table.csv")
    assert len(table) == 25 and (table["status"] == "ok").all()
    # The paper's gains (eta10 = 0.01, eta11 = 1e-4) are on the grid: energy-Casimir stable there.
    at = table[np.isclose(table["eta10"], 0.01) & np.isclose(table["eta11"], 1e-4)]
    assert at["energy_casimir_stable"].all()
    checks = pd.read_csv(tmp_path / "checks.csv")
    assert len(checks) == 8 and (checks["status"] == "ok").all()
    small = checks[checks["perturbation"] == "small"]
    assert small[small["energy_casimir_stable"]]["sim_bounded"].all()
    at = small.set_index(["gain", "side"])
    assert not at.loc[("eta10", "outside"), "sim_bounded"]       # 0.1 x threshold: grows
    assert summary["checks"]["decisive"] >= 3
    assert summary["checks"]["consistent"] == summary["checks"]["decisive"]
    # Each check sits at 10x or 0.1x its threshold, on the certified side ("inside") or not: the
    # sign conditions of eq 61 say so whatever the threshold's sign (eta2's is negative, eta10's positive).
    b = thr.set_index("gain")["boundary"]
    assert set(checks["side"]) == {"inside", "outside"}
    for _, c in checks.iterrows():
        assert c["value"] / b[c["gain"]] in (pytest.approx(10.0, rel=1e-12), pytest.approx(0.1, rel=1e-12))
        assert c["energy_casimir_stable"] == (c["side"] == "inside")
    assert b["eta2"] < 0 < b["eta10"]
    # the checks' own study, in its own folder
    manifest = json.loads((tmp_path / "checks" / "study.json").read_text())
    assert manifest["name"] == manifest["context"]["study"] == "gain-check"
    assert len((tmp_path / "checks" / "results.jsonl").read_text().splitlines()) == len(checks)
    # the engine that ran the checks is resolved up front and recorded (compiled when it builds)
    assert set(checks["engine"]) == {summary["checks"]["engine"]} and summary["checks"]["engine"] in ("compiled",
                                                                                                    "python")


def test_gain_check_engines_agree():
    """One gain-study simulation check (eta10 at 0.1 x its threshold, the small perturbation) on both
    engines: the same DOP853 at rtol 1e-8 on the same shaping loop, so the largest errors agree far
    below the tolerance's effect on a 2e4 s run (1e-6 relative) and the verdicts are the same."""
    from asteroid_hover.compiled.library import library
    from asteroid_hover.studies.design import CHECK_PERTURBATIONS, _gain_sim, load_base

    if library() is None:
        pytest.skip("no C compiler: the compiled engine is not available")
    context = {"base": load_base(PAPER), "perturbations": CHECK_PERTURBATIONS, "horizon": 2e4, "output_step": 200.0,
               "rtol": 1e-8, "growth_limit": 20.0, "method": None}
    case = {"perturbation": "small", "eta10": 1.5e-4}
    runs = {e: _gain_sim(case, dict(context, engine=e, method="dop853" if e == "python" else None))
            for e in ("compiled", "python")}
    assert {e: r["engine"] for e, r in runs.items()} == {"compiled": "compiled", "python": "python"}
    assert runs["compiled"]["sim_bounded"] == runs["python"]["sim_bounded"] is False
    for key in ("max_position_error_m", "max_attitude_error_deg", "growth"):
        assert runs["compiled"][key] == pytest.approx(runs["python"][key], rel=1e-6)


def test_presets_have_sources_and_equilibria(capsys):
    files = sorted((ROOT / "models" / "asteroids").glob("*.toml"))
    assert {f.stem for f in files} == {"eros", "itokawa", "bennu", "kleopatra"}
    for f in files:
        text = f.read_text()
        assert "Sources:" in text and "APPROXIMATE" in text.upper()
        load_config(f)
    rows = preset_report(files, axes=("u",))
    assert {r["preset"] for r in rows} == {"eros", "itokawa", "bennu", "kleopatra"}
    for r in rows:
        assert r["R_e"] > 0 and r["region"] == "linearly unstable"       # hovering on the long axis: a saddle
        assert r["ec_stable_with_shaping"] is True             # the paper's gains stabilise it
    assert cli(["presets", *map(str, files[:1])]) == 0
    assert "R_e" in capsys.readouterr().out


def test_gain_pair_point_judges_the_whole_W():
    """A base with an off-diagonal block of eq 39 (W_aR, N): each gain-pair point is judged with
    the whole W, as the `stability` analysis of that config judges it (LinearAnalysis); the
    diagonal etas alone would call this loop energy-Casimir stable."""
    from copy import deepcopy

    from asteroid_hover.analysis.linear import LinearAnalysis
    from asteroid_hover.studies.design import gain_pair_chunk

    base = deepcopy(load_base(PAPER))
    base["shaping"]["W_aR"] = [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]]
    s = base["shaping"]
    (rec,) = gain_pair_chunk([{"pair": "eta2:eta11", "eta2": s["eta2"], "eta11": s["eta11"]}], {"base": base})
    case = LinearAnalysis(apply_overrides(base, {})).case("shaping")
    assert rec["status"] == "ok", rec["error"]
    point = rec["result"]
    assert point["energy_casimir_stable"] is case.energy_casimir_stable is False
    assert point["linear_verdict"] == case.linear_verdict == "linearly unstable"
    assert point["max_real_part"] == pytest.approx(np.max(case.eigenvalues_reduced.real), rel=1e-6)
    diagonal = deepcopy(base)
    del diagonal["shaping"]["W_aR"]
    (plain,) = gain_pair_chunk([{"pair": "eta2:eta11", "eta2": s["eta2"], "eta11": s["eta11"]}], {"base": diagonal})
    assert plain["result"]["energy_casimir_stable"] is True


def test_sigma_overrides_of_an_inertia_base_round_trip():
    """Overriding sigma_x (or sigma_y) of a base that gives the inertia with the base's own value
    changes nothing (eq 65 there and back); a new sigma_y moves Ixx and Izz, not the base's sigma_x."""
    from copy import deepcopy

    from asteroid_hover.core.params import config_from_dict

    base = deepcopy(load_base(PAPER))
    sc = base["spacecraft"]
    inertia = config_from_dict(base).spacecraft.inertia
    for key in ("ixx_per_mass", "sigma_x", "sigma_y"):
        sc.pop(key, None)
    sc["inertia"] = list(inertia)
    ixx, iyy, izz = inertia
    sx, sy = (izz - iyy) / ixx, (izz - ixx) / iyy
    assert abs(sx - sy) > 0.1  # distinct, so a swap would show
    for name, value in (("sigma_x", sx), ("sigma_y", sy)):
        got = apply_overrides(base, {name: value}).spacecraft.inertia
        np.testing.assert_allclose(got, inertia, rtol=1e-12)
    moved = apply_overrides(base, {"sigma_y": 0.5 * sy}).spacecraft.inertia
    assert (moved[2] - moved[1]) / moved[0] == pytest.approx(sx, rel=1e-12)
    assert (moved[2] - moved[0]) / moved[1] == pytest.approx(0.5 * sy, rel=1e-12)


@pytest.mark.parametrize("key, field", [("mu_err", "mu"), ("c20_err", "c20"), ("c22_err", "c22"),
                                        ("omega_err", "omega")])
def test_each_asteroid_dispersion_moves_its_own_parameter(paper, key, field):
    """A Monte Carlo sample's relative error of one asteroid parameter scales that parameter, and
    only that one (each its own draw)."""
    from asteroid_hover.studies.montecarlo import _DRAW_KEYS, dispersed

    cfg, model, eq = paper
    p = dict.fromkeys(_DRAW_KEYS, 0.0)
    p[key] = 0.125
    plant, _ = dispersed(cfg, model, eq.z_e, p)
    for name in ("mu", "c20", "c22", "omega"):
        nominal, got = getattr(cfg.asteroid, name), getattr(plant.asteroid, name)
        assert got == pytest.approx(nominal * (1.125 if name == field else 1.0), rel=1e-15), name
