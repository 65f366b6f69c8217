"""Linearisation at z_e (issue 6): python-control systems, reduced model, cross-check, sampled data, gains."""

from __future__ import annotations

import json
from dataclasses import replace

import control as ct
import numpy as np
from scipy.linalg import expm, solve_continuous_are
from scipy.optimize import linear_sum_assignment
import pytest

from asteroid_hover.core.controllers import HoveringController
from asteroid_hover.analysis.energy_casimir import analyse
from asteroid_hover.analysis.gains import (OBSERVER_SPEEDUP, common_scale, damping_spectrum, min_gains,
                                          recommend_damping_gains, recommend_robust_gains)
from asteroid_hover.analysis.linear import (ALL_CASES, CASES, INPUT_SIGNALS, STATE_SCALE, STATE_SIGNALS, _central_fd,
                                            closed_loop_system, controller_jacobian, controller_system,
                                            dissipation_fd_study, dynamic_controller_system, LinearAnalysis,
                                            linearize_closed_loop, lqr_design, plant_system, pumps_energy)
from asteroid_hover.analysis.reduced import REDUCED_NAMES, REDUCED_SCALE
from asteroid_hover.analysis.sampled import ROUNDOFF_REL, amplitude_error, discrete_map, scheme_rates, zoh_matrices
from asteroid_hover.analysis.spectra import classify_spectrum, cross_check, match_eigenvalues, spectrum_bounds
from asteroid_hover.core.params import Dissipation, Shaping



def _scaled_rel(A, B):
    S = STATE_SCALE
    sc = lambda M: M * S[None, :] / S[:, None]  # noqa: E731
    return np.linalg.norm(sc(A - B)) / np.linalg.norm(sc(B))


# ----------------------------------------------------------------------------- cases
def test_uncontrolled_has_three_unstable_real_pairs_and_agrees(la):
    c = la.case("uncontrolled")
    ev = c.eigenvalues_reduced
    radius = np.max(np.abs(ev))
    real = np.sort(ev[np.abs(ev.imag) <= 1e-9 * radius].real)
    assert real.size == 6
    pos = real[real > 0]
    assert pos.size == 3                                   # three real pairs +-sigma
    assert np.allclose(np.sort(-real[real < 0]), np.sort(pos), rtol=1e-9)
    assert c.max_real_part == pytest.approx(3.4e-4, rel=0.02)
    assert c.linear_verdict == "linearly unstable"
    assert c.energy_casimir_stable is False
    assert c.agreement is True


def test_shaping_spectrum_on_imaginary_axis_and_certified(la):
    c = la.case("shaping")
    ev = c.eigenvalues_reduced
    assert np.max(np.abs(ev.real)) <= 1e-12 * np.max(np.abs(ev))
    assert c.linear_verdict == "spectrally stable (marginal)"
    assert c.energy_casimir_stable and c.agreement
    assert la.fastest_frequency() == pytest.approx(0.0327, rel=0.01)


def test_damping_law_open_left_half_plane(la):
    c = la.case("damping")
    assert np.all(c.eigenvalues_reduced.real < 0.0)
    assert c.linear_verdict == "asymptotically stable"
    assert c.energy_casimir_stable and c.agreement


def test_full_law_linearises_as_shaping(la):
    full, shaping = la.case("full"), la.case("shaping")
    np.testing.assert_array_equal(full.A_full, shaping.A_full)      # analytic: no first-order term
    an = la.analytic_closed_loop("shaping").A
    errs = [_scaled_rel(la.fd_closed_loop("full", eps=eps).A, an) for eps in (1e-4, 1e-6)]
    assert errs[1] < 1e-6 and errs[1] < 0.05 * errs[0]               # FD of the full law -> shaping
    study = dissipation_fd_study(la, steps=(1e-3, 1e-4, 1e-5))
    norms = [r["dissipation_norm"] for r in study]
    assert norms[1] / norms[0] == pytest.approx(0.1, rel=0.05)       # O(step): derivative is 0
    assert norms[2] / norms[1] == pytest.approx(0.1, rel=0.05)
    assert "no first-order term" in full.note


def test_lqr_baseline_spectrally_stable_not_certified(la):
    c = la.case("lqr")
    assert c.linear_verdict == "asymptotically stable"
    assert c.energy_casimir_stable is False and c.agreement is True
    assert c.outcome == "consistent: asymptotically stable but not energy-Casimir certified"
    assert c.certified is None and c.verdict[0] == "asymptotically stable"   # no energy-Casimir test for LQR


def test_cross_check_rules():
    assert cross_check(True, "linearly unstable", False)[0] is False
    assert cross_check(True, "asymptotically stable", False)[0] is False   # Hamiltonian loop off the axis
    assert cross_check(True, "asymptotically stable", True)[0] is True
    ok, outcome = cross_check(False, "spectrally stable (marginal)", False)
    assert ok and outcome == "consistent: spectrally stable (marginal) but not energy-Casimir certified"
    assert classify_spectrum(np.array([1j, -1j, -1.0])) == "spectrally stable (marginal)"



def test_cross_check_table():
    """Every row of cross_check's rules (its docstring): the agreement, and an outcome that says
    which rule decided (contradiction / agree / consistent) and names the verdict it judged."""
    from asteroid_hover.analysis.verdicts import EC_UNDECIDED

    unstable, asymptotic, marginal = "linearly unstable", "asymptotically stable", "spectrally stable (marginal)"
    rows = [  # (ec_stable, verdict, dissipative, ec_undecided) -> (agreement, outcome's first word, its words)
        ((True, unstable, False, False), (False, "contradiction:", ["energy-Casimir certified", "Re > 0"])),
        ((True, unstable, True, False), (False, "contradiction:", ["energy-Casimir certified", "Re > 0"])),
        ((False, unstable, False, False), (True, "agree:", [unstable, "not certified", "Re > 0"])),
        ((False, unstable, False, True), (True, "agree:", [unstable, "not certified"])),
        ((True, asymptotic, False, False), (False, "contradiction:", ["Hamiltonian", "off the imaginary axis"])),
        ((True, asymptotic, True, False), (True, "agree:", ["energy-Casimir certified", asymptotic])),
        ((True, marginal, False, False), (True, "agree:", ["energy-Casimir certified", marginal])),
        ((True, marginal, True, False), (True, "agree:", ["energy-Casimir certified", marginal])),
        ((False, marginal, False, True), (True, "consistent:", [marginal, f"energy-Casimir {EC_UNDECIDED}"])),
        ((False, asymptotic, True, True), (True, "consistent:", [asymptotic, f"energy-Casimir {EC_UNDECIDED}"])),
        ((False, marginal, False, False), (True, "consistent:", [marginal, "not energy-Casimir certified"])),
    ]
    for args, (agreement, first, words) in rows:
        ok, outcome = cross_check(*args)
        assert ok is agreement and outcome.split()[0] == first, (args, outcome)
        assert all(w in outcome for w in words), (args, outcome)


def test_match_eigenvalues_closed_form():
    """12 reduced eigenvalues against 18 full ones (the 12 moved by known amounts, six zeros, in
    shuffled order): the mismatch is the largest move over the spectral radius (1e-3 here, below 1),
    and the unmatched ones are the zeros."""
    from asteroid_hover.analysis.spectra import match_eigenvalues

    rng = np.random.default_rng(7)
    radius = 1e-3
    half = radius * np.exp(1j * rng.uniform(0.1, 3.0, 6)) * np.r_[1.0, rng.uniform(0.1, 0.9, 5)]
    reduced = np.r_[half, np.conj(half)]
    moves = 1e-9 * rng.uniform(0.1, 1.0, 12)
    full = np.r_[reduced + moves, np.zeros(6)]
    mismatch, rest = match_eigenvalues(reduced, full[rng.permutation(18)])
    assert mismatch == pytest.approx(np.max(moves) / radius, rel=1e-6)
    assert np.array_equal(rest, np.zeros(6))


def test_classify_spectrum_thresholds():
    """Without bounds the imaginary axis is |Re s| <= rtol times the spectral radius (a small radius
    too); with bounds it is |Re s_i| <= bound_i, the bound itself included on both sides."""
    unstable, asymptotic, marginal = "linearly unstable", "asymptotically stable", "spectrally stable (marginal)"
    r, rtol = 0.01, 1e-6
    base = np.array([r * 1j, -r * 1j, -0.5 * r])
    for re, verdict in ((0.5 * rtol * r, marginal), (2.0 * rtol * r, unstable), (-2.0 * rtol * r, asymptotic)):
        eigs = base + np.array([re, re, 0.0])
        assert classify_spectrum(eigs, rtol=rtol) == verdict, re
    eigs = np.array([0.25 + 1j, 0.25 - 1j, -1.0])
    assert classify_spectrum(eigs, bounds=np.array([0.25, 0.25, 1e-9])) == marginal
    assert classify_spectrum(eigs, bounds=np.array([0.2, 0.2, 1e-9])) == unstable
    assert classify_spectrum(eigs, bounds=np.array([0.5, 0.5, 1e-9])) == marginal  # wider than rtol * radius
    neg = np.array([-0.25 + 1j, -0.25 - 1j, -1.0])
    assert classify_spectrum(neg, bounds=np.array([0.25, 0.25, 1e-9])) == marginal
    assert classify_spectrum(neg, bounds=np.array([0.2, 0.2, 1e-9])) == asymptotic


# ------------------------------------------------------------------ linearisations
def test_python_control_systems_and_interconnect(la):
    plant = plant_system(la.model, STATE_SCALE)
    ctrl = controller_system(la.controller("shaping").control)
    cl = closed_loop_system(plant, ctrl)
    assert isinstance(cl, ct.InterconnectedSystem)
    assert (plant.nstates, plant.ninputs, plant.noutputs) == (18, 6, 18)
    assert (ctrl.nstates, ctrl.ninputs, ctrl.noutputs) == (0, 18, 6)
    assert cl.nstates == 18 and cl.ninputs == 6
    lin = la.fd_closed_loop("shaping")
    assert isinstance(lin, ct.StateSpace) and lin.nstates == 18


def test_robust_closed_loop_two_paths_and_its_case(la):
    """The robust law (8 observer states): ``control.linearize`` of the interconnection [plant,
    observer-controller] against the analytic blocks, and the case's spectrum is that matrix's.
    controller_jacobian refuses the law (a static du/dz would drop the observers)."""
    an = la.analytic_closed_loop("robust")
    fd = la.fd_closed_loop("robust")
    r = la.case("robust")
    S = np.r_[STATE_SCALE, r.controller.state_scale]
    sc = lambda M: M * S[None, :] / S[:, None]  # noqa: E731
    assert an.A.shape == fd.A.shape == (26, 26)
    assert np.linalg.norm(sc(fd.A - an.A)) < 1e-6 * np.linalg.norm(sc(an.A))
    np.testing.assert_allclose(fd.B, an.B, atol=1e-9)
    ev = np.linalg.eigvals(sc(fd.A))
    moving = ev[np.abs(ev) > 1e-9 * np.max(np.abs(ev))]  # less the six Casimir directions (s = 0)
    assert len(moving) == 20
    cost = np.abs(moving[:, None] - r.eigenvalues_reduced[None, :])
    rows, cols = linear_sum_assignment(cost)
    assert np.max(cost[rows, cols]) < 1e-6 * np.max(np.abs(ev))
    # asymptotically stable, as case("robust") says (the shaping-only Jacobian gave max Re s = +1e-20)
    assert np.max(moving.real) == pytest.approx(np.max(r.eigenvalues_reduced.real), rel=1e-4)
    assert np.max(moving.real) < 0
    with pytest.raises(ValueError, match="internal states"):
        controller_jacobian(r.controller)


@pytest.mark.parametrize("case", ["uncontrolled", "shaping", "damping", "lqr"])
def test_scaled_fd_linearize_matches_analytic_jacobian(la, case):
    fd = la.fd_closed_loop(case).A
    an = la.analytic_closed_loop(case).A
    assert _scaled_rel(fd, an) < 1e-6
    big = np.abs(an) > 1e-12 * np.max(np.abs(an))
    assert np.max(np.abs(fd - an)[big] / np.abs(an[big])) < 1e-6
    np.testing.assert_allclose(la.fd_closed_loop(case).B, la.analytic_closed_loop(case).B, atol=1e-9)


def test_invariance_residual_is_the_relative_least_squares_residual(la):
    """reduced_plant's residual |A V - V A_r| / |A V|: ~1e-19 at z_e (the tangent space of the
    Casimir leaf is invariant there), and off z_e, where it is not (1.6e-3 at 0.1 of the state
    scales), the relative residual of the least-squares fit of A V in span V (numpy's lstsq, an SVD
    path independent of the pseudo-inverse), so a scale-free number in [0, 1]."""
    from asteroid_hover.analysis.reduced import reduced_plant

    rng = np.random.default_rng(3)
    for eps in (1e-3, 1e-1):
        z = la.z_e + eps * STATE_SCALE * rng.standard_normal(18)
        _, _, V, res = reduced_plant(la.model, z)
        AV = la.model.jacobian(z)[0] @ V
        fit = V @ np.linalg.lstsq(V, AV, rcond=None)[0]
        expected = np.linalg.norm(AV - fit) / np.linalg.norm(AV)
        assert 1e-7 < res < 1.0 and res == pytest.approx(expected, rel=1e-6)


def test_any_law_with_a_control_method_gets_a_difference_at_its_point_and_time(la):
    """controller_jacobian of an object that is neither a HoveringController nor a LinearFeedback
    (a plain wrapper of the paper's law) is a central difference at the z and t given: it agrees
    with the paper's law's own path off z_e at t = 2e4 s (test_paper_law_jacobian_... bounds)."""

    class Wrapped:
        def __init__(self, law):
            self.law = law

        def control(self, t, z):
            return self.law.control(t, z)

    rng = np.random.default_rng(3)
    z = la.z_e + 1e-3 * STATE_SCALE * rng.standard_normal(18)
    paper = la.controller("full")
    for t in (0.0, 2e4):
        own = controller_jacobian(paper, z, t)
        generic = controller_jacobian(Wrapped(paper), list(z), t)  # any sequence of 18 numbers
        assert np.max(np.abs((generic - own) * STATE_SCALE)) <= 1e-7 * np.max(np.abs(own * STATE_SCALE))
        part = (own - controller_jacobian(la.controller("shaping"), z, t)) * STATE_SCALE
        shaping_part = controller_jacobian(Wrapped(la.controller("shaping")), z, t) * STATE_SCALE
        assert np.max(np.abs(generic * STATE_SCALE - shaping_part - part)) <= 1e-7 * np.max(np.abs(part))


@pytest.mark.parametrize("case", ["damping", "full", "robust"])
def test_analytic_and_fd_linearisations_agree_off_equilibrium(la, case):
    """Both linearisations at a point that is not z_e (the functions linearise where they are told,
    not at the law's own equilibrium): the closed forms (and, for the paper's and the robust law,
    their differenced terms) against control.linearize of the interconnected loop, scaled, at the
    criterion of test_scaled_fd_linearize_matches_analytic_jacobian."""
    from asteroid_hover.analysis.linear import analytic_closed_loop, linearize_dynamic_closed_loop

    rng = np.random.default_rng(5)
    z = la.z_e + 1e-3 * STATE_SCALE * rng.standard_normal(18)
    ctrl = la.controller(case)
    an = analytic_closed_loop(la.model, ctrl, z).A
    fd = (linearize_dynamic_closed_loop(la.model, ctrl, z) if case == "robust"
          else linearize_closed_loop(la.model, ctrl.control, z)).A
    at_e = la.analytic_closed_loop(case).A
    s = np.r_[STATE_SCALE, ctrl.state_scale] if case == "robust" else STATE_SCALE
    scaled = lambda M: np.linalg.norm(M * s[None, :] / s[:, None])  # noqa: E731
    rel = lambda M, N: scaled(M - N) / scaled(N)  # noqa: E731
    assert rel(fd, an) < 1e-6
    assert rel(at_e, an) > 1e-4  # the premise: the point is far enough from z_e to tell


@pytest.mark.parametrize("case", CASES + ("robust",))
def test_analytic_and_fd_closed_loops_carry_the_same_signals(la, case):
    """The two closed-loop systems are interchangeable in an interconnection: the same state, input
    (the disturbances dT, dF) and output labels; the analytic one is named ``closed_loop``."""
    an, fd = la.analytic_closed_loop(case), la.fd_closed_loop(case)
    assert an.state_labels == fd.state_labels and an.output_labels == fd.output_labels == an.state_labels
    assert an.input_labels == fd.input_labels == ["dT_x", "dT_y", "dT_z", "dF_x", "dF_y", "dF_z"]
    assert an.state_labels[:3] == ["Pi_x", "Pi_y", "Pi_z"] and an.name == "closed_loop"


def test_controller_jacobians_away_from_equilibrium(la):
    rng = np.random.default_rng(3)
    z = la.z_e + 1e-3 * STATE_SCALE * rng.standard_normal(18)
    for case in ("shaping", "damping"):
        ctrl = la.controller(case)
        fd = _central_fd(ctrl.control, 0.0, z, step=1e-6)
        an = controller_jacobian(ctrl, z)
        assert np.max(np.abs((fd - an) * STATE_SCALE)) <= 1e-7 * np.max(np.abs(an * STATE_SCALE))


def test_paper_law_jacobian_away_from_equilibrium_at_its_time(la):
    """Off z_e the paper's law has a first-order term (eta13(t) (F_C - F_C(z_e)) times its direction):
    du/dz against a central difference of the whole law, and its dissipation part (2e-4 of the
    whole here) alone against a central difference of the paper's law less the shaping law, at
    t = 0 (the default) and at t = 2e4 s, where eta13 has grown 1.6-fold twice. Central differences
    with relative steps 1e-6: truncation ~1e-12, round-off ~1e-10 of each function's scale."""
    rng = np.random.default_rng(3)
    z = la.z_e + 1e-3 * STATE_SCALE * rng.standard_normal(18)
    paper, shaping = la.controller("full"), la.controller("shaping")
    assert np.array_equal(controller_jacobian(paper, z), controller_jacobian(paper, z, 0.0))
    parts = []
    for t in (0.0, 2e4):
        an = controller_jacobian(paper, z, t)
        fd = _central_fd(paper.control, t, z, step=1e-6)
        assert np.max(np.abs((fd - an) * STATE_SCALE)) <= 1e-7 * np.max(np.abs(an * STATE_SCALE))
        part = (an - controller_jacobian(shaping, z, t)) * STATE_SCALE
        fd_part = _central_fd(lambda tt, zz: paper.control(tt, zz) - shaping.control(tt, zz), t, z,
                              step=1e-6) * STATE_SCALE
        assert np.max(np.abs(fd_part - part)) <= 1e-7 * np.max(np.abs(part))
        parts.append(np.max(np.abs(part)))
    assert parts[1] > 2 * parts[0]  # eta13(2e4 s) = 2.56 eta13(0): the time reaches the law


def test_reduced_model_eigenvalues_equal_nonzero_full_ones(la):
    assert la.invariance_residual < 1e-12
    for case in CASES:
        c = la.case(case)
        assert c.reduced_mismatch < 1e-9
        radius = np.max(np.abs(c.eigenvalues_full))
        assert np.max(np.abs(c.casimir_eigenvalues)) < 1e-12 * radius   # the six Casimir zeros
    ss = la.reduced_ss()
    assert isinstance(ss, ct.StateSpace) and (ss.nstates, ss.ninputs) == (12, 6)
    assert list(ss.input_labels) == ["T_x", "T_y", "T_z", "F_x", "F_y", "F_z"]


# -------------------------------------------------------------------- sampled data
def test_zoh_growth_rate_is_omega_squared_h_over_4(la):
    w = la.fastest_frequency()
    rows = {r.step: r for r in la.sampled_rows(steps=(1.0, 10.0), schemes=("zoh",))}
    assert rows[1.0].max_growth_rate == pytest.approx(w * w * 1.0 / 4.0, rel=0.1)
    assert 1.0 / rows[1.0].max_growth_rate == pytest.approx(3700.0, rel=0.05)
    assert rows[10.0].max_growth_rate == pytest.approx(w * w * 10.0 / 4.0, rel=0.1)
    assert rows[1.0].pumps_energy and not rows[1.0].faithful


def test_predictor_corrector_neutral_with_small_damping(la):
    rows = {r.step: r for r in la.sampled_rows(steps=(1.0, 10.0), schemes=("predictor-corrector",))}
    assert rows[1.0].max_growth_rate <= 1e-9
    assert rows[1.0].fastest_mode_added_rate == pytest.approx(-7e-8, rel=0.1)
    assert rows[10.0].fastest_mode_added_rate == pytest.approx(-7e-5, rel=0.1)
    assert not rows[1.0].pumps_energy and rows[1.0].faithful


def test_zoh_matrices_control_equals_expm(la):
    A = la.case("shaping").A_reduced
    Phi1, Gam1 = zoh_matrices(A, la.Br, 2.0, use_control=True)
    Phi2, Gam2 = zoh_matrices(A, la.Br, 2.0, use_control=False)
    np.testing.assert_allclose(Phi1, Phi2, rtol=1e-12, atol=1e-12 * np.abs(Phi1).max())
    np.testing.assert_allclose(Gam1, Gam2, rtol=1e-12, atol=1e-12 * np.abs(Gam1).max())


def test_pumps_energy_helper(cfg, la):
    w = pumps_energy(cfg, "zoh-gauss-seidel", 1.0, analysis=la)
    assert w["pumps"] and w["unstable"] and w["e_folding_s"] == pytest.approx(3740, rel=0.05)
    # Jacobi exchange (SSP engines) delays the control one more step: ~3x the growth.
    j = pumps_energy(cfg, "zoh-jacobi", 1.0, analysis=la)
    assert j["pumps"] and 2.7 < w["e_folding_s"] / j["e_folding_s"] < 3.3
    assert not pumps_energy(cfg, "predictor-corrector", 1.0, analysis=la)["pumps"]
    assert pumps_energy(cfg, "predictor-corrector", 100.0, analysis=la)["pumps"]   # omega h > pi-ish
    assert not pumps_energy(cfg, "predictor-corrector", 10.0, case="damping", analysis=la)["pumps"]
    with pytest.raises(ValueError, match=r"^scheme: must be one of \('zoh', 'predictor-corrector'\) .*got 'rk4'$"):
        scheme_rates(la.case("shaping").A_reduced, la.Ar, la.Br, la.case("shaping").K_reduced, 1.0, "rk4")


def test_max_faithful_step(la):
    assert la.max_faithful_step("zoh") < 0.01
    assert 1.0 < la.max_faithful_step("predictor-corrector") < 3.0


def test_summary_json(la):
    out = la.summary(steps=(1.0, 10.0))
    text = json.dumps(out, allow_nan=False)
    assert text
    for case in CASES:
        d = out[case]
        assert len(d["eigenvalues_reduced"]) == 12 and len(d["eigenvalues_full"]) == 18
        assert all(len(p) == 2 for p in d["eigenvalues_full"])
        assert set(d) >= {"max_real_part", "energy_casimir_stable", "linear_verdict", "agreement"}
    schemes = {(r["scheme"], r["step"]) for r in out["sampled_data"]}
    assert schemes == {("zoh", 1.0), ("zoh", 10.0), ("predictor-corrector", 1.0), ("predictor-corrector", 10.0)}
    keys = ("case", "scheme", "step", "max_growth_rate", "max_added_rate", "min_added_rate", "pumps_energy", "faithful")
    rows = la.sampled_rows(steps=(1.0, 10.0))
    assert out["sampled_data"] == [{k: r.as_dict()[k] for k in keys} for r in rows]
    assert out["equilibrium"] == {"axis": la.equilibrium.axis, "R_e": la.equilibrium.R_e}
    assert out["reduced_model"] == {"states": [f"{b}_{a}" for b in ("dPi", "theta", "dR", "dP") for a in "xyz"],
                                    "invariance_residual": la.invariance_residual}


# --------------------------------------------------------------------------- gains
def test_min_gains_thresholds_are_sharp(cfg, la):
    rows = {r.gain: r for r in min_gains(la.setup)}
    assert {k: r.factors for k, r in rows.items()} == {
        "eta2": "B", "eta3": "C", "eta6": "D", "eta10": "A", "eta11": "B", "eta12": "C"}
    for name, r in rows.items():
        k = int(name[3:])
        for factor, expect in ((1.001, True), (0.999, False)):
            etas = {f"eta{i}": cfg.shaping.eta(i) for i in (2, 3, 6, 10, 11, 12)}
            v = r.boundary
            etas[name] = v + (factor - 1.0) * abs(v)
            assert analyse(la.model, la.equilibrium, Shaping.from_etas(**etas)).stable is expect, (name, k)
    assert rows["eta10"].boundary == pytest.approx(1.5078e-3, rel=1e-3)
    assert rows["eta6"].boundary < 0.0          # the D factor is definite without shaping
    assert common_scale(la.setup) == pytest.approx(0.15078, rel=1e-3)


def test_recommended_damping_gains(la):
    # The values reported in docs/report.md (recommend_damping_gains, rounded).
    e = damping_spectrum(la, (80.0, 8000.0, 10500.0), (14.2, 1.84, 3.5))
    assert -np.max(e.real) == pytest.approx(1.43e-4, rel=0.01)
    assert np.min(-e.real / np.abs(e)) > 0.95
    assert np.max(np.abs(e)) <= 1.01 * la.fastest_frequency()
    # The recommendation runs to convergence: its quality is asserted, not the path to it (the
    # optimum is flat in some gains, so the gains themselves may differ between machines).
    rec = recommend_damping_gains(la)
    assert rec.best_decay_rate >= -np.max(e.real)          # at least as fast as the known gains
    assert rec.slowest_decay_rate >= 0.99 * rec.fraction * rec.best_decay_rate   # (3-digit rounding)
    assert rec.min_damping_ratio > 0.95
    assert rec.fastest_pole <= 1.01 * la.fastest_frequency()
    # and the damping law with those gains in the controller matches the spectrum
    ctrl = la.controller("shaping")
    damp = HoveringController(la.model, la.equilibrium, ctrl.shaping,
                              Dissipation(law="damping", damping_w=(80.0, 8000.0, 10500.0),
                                          damping_v=(14.2, 1.84, 3.5)))
    A = la.Ar + la.Br @ controller_jacobian(damp) @ la.V
    assert np.max(np.linalg.eigvals(A).real) == pytest.approx(np.max(e.real), rel=1e-6)


def test_robust_gains_designed_for_bennu_set_the_robust_loops_rate():
    """recommend_robust_gains on Bennu's linearisation: the robust loop with them decays at the damping
    loop's designed rate (separation: the observers at OBSERVER_SPEEDUP times it and at it), the search's
    optimum at least as fast as the paper asteroid's damping gains at Bennu, and is stable by both tests."""
    from dataclasses import replace

    from asteroid_hover.core.setup import Setup
    from asteroid_hover.io import config_path

    cfg = Setup.load(config_path("bennu")).config
    bennu = LinearAnalysis(Setup.from_config(cfg))
    rec = recommend_robust_gains(bennu)
    keys = {k: tuple(v) if isinstance(v, list) else v for k, v in rec.dissipation().items()}
    designed = LinearAnalysis(Setup.from_config(replace(cfg, dissipation=replace(cfg.dissipation, **keys))))
    robust = designed.case("robust")
    sigma = rec.damping.slowest_decay_rate
    assert -robust.max_real_part == pytest.approx(sigma, rel=5e-3)            # L = sigma to 3 digits
    assert rec.observer_l2 == pytest.approx((OBSERVER_SPEEDUP * sigma) ** 2, rel=5e-3)
    assert robust.energy_casimir_stable and robust.agreement
    paper_gains = damping_spectrum(bennu, cfg.dissipation.robust_damping_w, cfg.dissipation.robust_damping_v)
    assert rec.damping.best_decay_rate >= -np.max(paper_gains.real)


def test_damping_gain_search_that_has_not_converged_says_so(la):
    with pytest.raises(RuntimeError, match="did not converge in 2 generations"):
        recommend_damping_gains(la, maxiter=2)


def test_fd_linearize_plain_python_control_is_less_accurate(la):
    an = la.analytic_closed_loop("uncontrolled").A
    plain = linearize_closed_loop(la.model, la.controller("uncontrolled").control, la.z_e,
                                  scale=None, central=False).A
    assert _scaled_rel(plain, an) > 100 * _scaled_rel(la.fd_closed_loop("uncontrolled").A, an)


def test_robust_law_spectrum_separates(la):
    """The robust loop with its 8 observer states: the damping law's spectrum (robust gains) plus
    the observers' roots (s^2 + l1 s + l2, and -L_T, -L_F three times each): the separation that
    docs/control_laws.md section 6.3 claims, from two independent linearisations."""
    from dataclasses import replace

    from asteroid_hover.core.controllers import HoveringController

    r = la.case("robust")
    d = r.controller.dissipation
    assert r.A_reduced.shape == (20, 20) and r.eigenvalues_full.size == 26
    assert r.linear_verdict == "asymptotically stable" and r.agreement
    damping = HoveringController(la.model, la.equilibrium, la.config.shaping,
                                 replace(d, law="damping", damping_w=d.robust_damping_w, damping_v=d.robust_damping_v))
    K = controller_jacobian(damping, la.z_e) @ la.V
    expected = np.r_[np.linalg.eigvals(la.Ar + la.Br @ K), np.roots([1.0, d.observer_l1, d.observer_l2]),
                     [-d.dob_torque] * 3, [-d.dob_force] * 3]
    mismatch, rest = match_eigenvalues(r.eigenvalues_reduced, np.r_[expected, np.zeros(6)])
    # FD Jacobians (relative step 1e-6, error ~1e-12) against the closed forms; the double observer
    # root splits by ~sqrt(round-off) ~ 1e-8 of its 1e-3: tolerance 1e-5 of the spectral radius
    assert mismatch < 1e-5
    assert np.max(np.abs(rest)) < 1e-12


@pytest.mark.parametrize("case", ["damping", "uncontrolled"])
def test_damp_gives_the_reduced_poles_with_their_frequency_and_damping_ratio(la, case, capsys):
    """CaseResult.damp (the report's pole table): the poles are the reduced loop's eigenvalues (its
    scaling is a similarity), with wn = |s| and zeta = -Re s / |s| (the definitions); it prints nothing."""
    c = la.case(case)
    wn, zeta, poles = c.damp()
    assert capsys.readouterr().out == ""
    ev = c.eigenvalues_reduced
    rows, cols = linear_sum_assignment(np.abs(poles[:, None] - ev[None, :]))
    scale = np.max(np.abs(ev))
    assert np.max(np.abs(poles[rows] - ev[cols])) <= 1e-8 * scale
    np.testing.assert_allclose(wn, np.abs(poles), rtol=1e-12)
    np.testing.assert_allclose(zeta, -poles.real / np.abs(poles), rtol=1e-9, atol=1e-12)
    if case == "uncontrolled":  # its three unstable real pairs: a real pole s > 0 has zeta = -1
        assert np.sum(np.isclose(zeta, -1.0)) >= 3


def _six_gains(setup):
    """``setup`` with its W cut to the paper's six diagonal gains (eq 48; eta5, eta9 dropped)."""
    from asteroid_hover.core.params import GAIN_INDICES, Shaping
    from asteroid_hover.core.setup import Setup

    W = np.zeros((12, 12))
    j = [k - 1 for k in GAIN_INDICES]
    W[j, j] = np.diag(setup.config.shaping.W)[j]
    return Setup.from_config(setup.config.with_(shaping=Shaping(W)))


def test_shaping_gains_transported_to_bennu_are_the_presets():
    """transported_shaping_gains (docs/control_laws.md section 6.7): at the paper's asteroid it gives back
    eq 66; Bennu's preset carries its output (the six gains; eta5, eta9 are roll_separating_gains'), whose
    shaped stiffness H_F[j, j] + eta along each gain's coordinate, in units of m omega_T^2 (times |R_e|^2
    for the attitude), is the paper's (to the three digits of the rounding); Bennu is then energy-Casimir
    stable, with the six and with the preset's eight gains."""
    from asteroid_hover.analysis.energy_casimir import analyse, hessian_F
    from asteroid_hover.analysis.gains import transported_shaping_gains
    from asteroid_hover.core.setup import Setup
    from asteroid_hover.io import PAPER_CONFIG, config_path

    paper, bennu = Setup.load(PAPER_CONFIG), _six_gains(Setup.load(config_path("bennu")))
    assert np.array_equal(transported_shaping_gains(paper, paper).W, paper.config.shaping.W)
    got = transported_shaping_gains(bennu, paper)
    assert np.array_equal(got.W, bennu.config.shaping.W)
    preset = Setup.load(config_path("bennu"))
    assert analyse(preset.model, preset.equilibrium, preset.config.shaping).stable
    j = np.flatnonzero(np.diag(paper.config.shaping.W))
    assert np.array_equal(np.flatnonzero(np.diag(got.W)), j) and np.count_nonzero(got.W) == j.size

    def scaled_stiffness(s, W):
        unit = s.model.m * s.model.omega ** 2 * np.where(j < 9, s.z_e[12:15] @ s.z_e[12:15], 1.0)
        return (np.diag(hessian_F(s.model, s.equilibrium))[3:15][j] + np.diag(W)[j]) / unit, unit

    k_paper, _ = scaled_stiffness(paper, paper.config.shaping.W)
    k_bennu, unit = scaled_stiffness(bennu, got.W)
    eta = np.diag(got.W)[j]
    rounding = 0.5 * 10.0 ** (np.floor(np.log10(eta)) - 2) / unit     # half a unit of the third digit
    assert np.all(np.abs(k_bennu - k_paper) <= rounding * (1 + 1e-9))
    assert analyse(bennu.model, bennu.equilibrium, got).stable


def _rolled(z_e: np.ndarray, phi: float) -> np.ndarray:
    """z_e with every vector turned by phi about R_e (the rigid roll of the relative equilibrium)."""
    n = z_e[12:15] / np.linalg.norm(z_e[12:15])
    K = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
    Q = np.eye(3) + np.sin(phi) * K + (1.0 - np.cos(phi)) * K @ K
    return np.concatenate([Q @ z_e[3 * i:3 * i + 3] for i in range(6)])


def test_roll_separating_gains_make_the_180_deg_roll_about_R_e_a_saddle():
    """roll_separating_gains (docs/control_laws.md 6.7): at Bennu the 180 deg roll about R_e is a rest point
    with z_e's energy-Casimir verdict under the preset's shaping (eq 12's F along the roll is (k/2) sin^2 phi);
    eta5 = eta9 = K/2 leave z_e's test bit for bit and make the shaped F_C along the roll K (1 - cos phi),
    evaluated directly from H (not from the Hessian the rule uses), so the roll is a maximum (not certified)."""
    import dataclasses

    from asteroid_hover.analysis.gains import roll_separating_gains
    from asteroid_hover.core.dynamics import casimir_gradients
    from asteroid_hover.core.setup import Setup
    from asteroid_hover.io import config_path

    bennu = _six_gains(Setup.load(config_path("bennu")))
    model, eq, preset = bennu.model, bennu.equilibrium, bennu.config.shaping     # the six gains
    got = roll_separating_gains(bennu)
    assert np.array_equal(got.W, Setup.load(config_path("bennu")).config.shaping.W)   # Bennu's preset
    added = got.W - preset.W
    assert np.flatnonzero(added).tolist() == [4 * 13, 8 * 13] and added[4, 4] == added[8, 8] > 0   # eta5, eta9
    eta = added[4, 4]

    def shaped(W, phi):
        z = _rolled(eq.z_e, phi)
        d = (z - eq.z_e)[3:15]
        return float(model.hamiltonian(z) + 0.5 * d @ W @ d)

    f0, phis = shaped(got.W, 0.0), np.linspace(0.1, np.pi, 12)
    roundoff = 64 * np.finfo(float).eps * abs(f0)
    delta = 0.5 * 10.0 ** (np.floor(np.log10(eta)) - 2)          # half a unit of eta's third digit
    profile = np.array([shaped(got.W, p) - f0 for p in phis])
    assert np.all(np.abs(profile - 2 * eta * (1 - np.cos(phis))) <= delta * np.sin(phis) ** 2 + roundoff)
    assert abs(shaped(preset.W, np.pi) - shaped(preset.W, 0.0)) <= roundoff        # the preset: two wells

    at_z_e = analyse(model, eq, got)
    assert at_z_e.stable and np.array_equal(at_z_e.tangent_eigenvalues,
                                            analyse(model, eq, preset).tangent_eigenvalues)

    def at_roll(shaping):
        z = _rolled(eq.z_e, np.pi)
        g = np.asarray(model.hamiltonian_gradient(z), dtype=float).copy()
        g[3:15] += shaping.W @ (z - eq.z_e)[3:15]
        C = casimir_gradients(z)
        mu = np.linalg.lstsq(C, g, rcond=None)[0]
        assert np.max(np.abs(g - C @ mu)) <= 1e-12 * np.max(np.abs(g))      # a rest point of F_C
        return analyse(model, dataclasses.replace(eq, z_e=z, multipliers=mu), shaping)

    assert at_roll(preset).stable
    rolled = at_roll(got)
    assert not rolled.stable and rolled.status == "not certified"


def test_spectrum_bounds_bound_each_eigenvalue_error_and_are_attained():
    """spectrum_bounds(A, rel): the eigenvalues of A, and bounds that (i) no perturbation of every
    entry by up to rel of itself exceeds (Bauer-Fike per eigenvalue, first order: |d lambda_i| <=
    kappa_i ||E||, on the balanced matrix where such an E has ||E||_F <= rel ||B||_F) and (ii) the
    worst perturbation of that norm reaches (E = eps y_i x_i^H / (|y_i| |x_i|): |d lambda_i| = eps kappa_i),
    on a non-normal matrix written in badly scaled units."""
    from scipy.linalg import eig, matrix_balance

    from asteroid_hover.analysis.spectra import spectrum_bounds

    rng = np.random.default_rng(29)
    T = np.eye(6) + 0.8 * rng.standard_normal((6, 6))
    units = np.diag(10.0 ** np.arange(-3, 3))
    A = units @ T @ np.diag([-1.0, -0.5, -0.2, 0.3, 1.5, 3.0]) @ np.linalg.inv(T) @ np.linalg.inv(units)
    rel = 1e-9
    w, bounds = spectrum_bounds(A, rel)

    def moved(M):  # |change| of each of w, matched to M's eigenvalues
        e = np.linalg.eigvals(M)
        rows, cols = linear_sum_assignment(np.abs(w[:, None] - e[None, :]))
        return np.abs(w[rows] - e[cols])

    assert np.max(moved(A)) <= 1e-12 * np.max(np.abs(w))
    assert np.all(bounds > 3.0 * rel * np.max(np.abs(w)))  # non-normal: the condition numbers show
    for _ in range(20):
        assert np.all(moved(A * (1.0 + rel * rng.choice([-1.0, 1.0], A.shape))) <= bounds * (1.0 + 1e-3))
    B, _ = matrix_balance(A, permute=False)
    lam, vl, vr = eig(B, left=True, right=True)
    eps = rel * np.linalg.norm(B)
    for i in range(6):
        x, y = vr[:, i], vl[:, i]
        E = eps * np.outer(y, np.conj(x)) / (np.linalg.norm(x) * np.linalg.norm(y))
        shift = np.min(np.abs(np.linalg.eigvals(B + E) - lam[i]))
        k = int(np.argmin(np.abs(w - lam[i])))
        assert shift == pytest.approx(bounds[k], rel=1e-3)


# ------------------------------------------------------------- the cases' records
CASE_JSON_KEYS = {"eigenvalues_reduced", "eigenvalues_full", "max_real_part", "imaginary_axis_bound",
                  "energy_casimir_stable", "energy_casimir", "energy_casimir_margin", "energy_casimir_margin_bound",
                  "linear_verdict", "verdict", "verdict_reason", "agreement", "outcome", "reduced_vs_full_mismatch",
                  "note"}


@pytest.mark.parametrize("case", CASES + ("robust",))
def test_case_json_is_the_cases_figures(la, case):
    """The ``linear`` command's record of a case: its keys, and each figure the case's own, the
    energy-Casimir margins those of analyse() called here (None for LQR, which has no certificate)."""
    c = la.case(case)
    d = json.loads(json.dumps(c.as_dict()))
    assert set(d) == CASE_JSON_KEYS
    assert (d["verdict"], d["verdict_reason"]) == c.verdict and d["energy_casimir"] == c.certificate
    assert d["outcome"] == c.outcome and d["note"] == c.note and d["linear_verdict"] == c.linear_verdict
    assert d["imaginary_axis_bound"] == c.axis_bound and d["reduced_vs_full_mismatch"] == c.reduced_mismatch
    assert d["max_real_part"] == max(e[0] for e in d["eigenvalues_reduced"])
    if case == "lqr":
        assert d["energy_casimir_margin"] is None and d["energy_casimir_margin_bound"] is None
    else:
        ec = analyse(la.model, la.equilibrium, None if case == "uncontrolled" else la.config.shaping)
        assert (d["energy_casimir_margin"], d["energy_casimir_margin_bound"]) == (ec.margin, ec.margin_bound)


def test_robust_case_is_the_damping_case_plus_observers(la):
    """The robust loop [xi, x] (20 states) against the full [z, x] one (26): the same nonzero
    eigenvalues (six Casimir zeros left over); B_r padded with zeros for the controller's states;
    and, being dissipative with the shaping's certificate and an open-left-half-plane spectrum,
    the damping case's verdict, agreement and outcome."""
    r, d = la.case("robust"), la.case("damping")
    assert r.reduced_mismatch < 1e-9 and r.eigenvalues_reduced.size == 20 and r.eigenvalues_full.size == 26
    radius = np.max(np.abs(r.eigenvalues_full))
    assert np.max(np.abs(r.casimir_eigenvalues)) < 1e-12 * radius
    n_x = r.controller.n_states
    np.testing.assert_array_equal(r.B_reduced, np.vstack([la.Br, np.zeros((n_x, 6))]))
    ss = r.reduced_ss
    assert (ss.nstates, ss.ninputs) == (20, 6) and np.array_equal(ss.B, r.B_reduced)
    assert r.max_real_part < 0 and r.dissipative and r.certified
    for key in ("linear_verdict", "agreement", "outcome", "verdict", "certificate"):
        assert getattr(r, key) == getattr(d, key), key


def test_reduced_ss_of_the_plant_and_of_a_case(la):
    open_loop = la.reduced_ss()
    assert open_loop.name == "plant_reduced" and np.array_equal(open_loop.A, la.Ar)
    for case in ("shaping", "robust"):
        closed = la.reduced_ss(case)
        assert closed.name == f"{case}_reduced" and np.array_equal(closed.A, la.case(case).A_reduced)


def test_fd_closed_loop_takes_its_step(la):
    """The differenced loop uses the eps it is given (the robust law's too): another step gives
    another round-off, both within the criterion of test_scaled_fd_linearize_matches_analytic_jacobian."""
    for case in ("damping", "robust"):
        an = la.analytic_closed_loop(case).A
        a, b = la.fd_closed_loop(case).A, la.fd_closed_loop(case, eps=1e-4).A
        assert not np.array_equal(a, b)
        s = np.r_[STATE_SCALE, la.controller(case).state_scale] if case == "robust" else STATE_SCALE
        for fd in (a, b):
            scaled = np.linalg.norm((fd - an) * s[None, :] / s[:, None]) / np.linalg.norm(an * s[None, :] / s[:, None])
            assert scaled < 1e-6


def test_sampled_rows_name_their_case_and_the_faithful_step_its_tolerance(la):
    rows = la.sampled_rows(steps=(1.0,), case="damping", schemes=("zoh",))
    assert [r.case for r in rows] == ["damping"]
    tight = la.max_faithful_step("predictor-corrector")
    loose = la.max_faithful_step("predictor-corrector", tolerance=1.0)
    assert loose > tight  # a looser amplitude tolerance allows a longer step


def test_case_records_hold_their_loops(la):
    """What a case stores is its loop: its controller's Jacobian is K_full (the laws without states);
    A_full is the analytic closed loop (the robust one on [z, x]), A_full = A + G K_full on the
    plant's rows, K_reduced = K_full on the tangent basis V; the robust case's damp() gives its 20
    reduced poles (its own state scales), its axis bound is a finite positive round-off bound, its
    note names its observer gains; only the uncontrolled and the shaping-only loops are not
    dissipative."""
    A, G = la.model.jacobian(la.z_e)
    for case in CASES + ("robust",):
        c = la.case(case)
        np.testing.assert_array_equal(c.A_full, la.analytic_closed_loop(case).A)
        np.testing.assert_allclose(c.A_full[:18, :18], A + G @ c.K_full[:, :18], rtol=1e-12, atol=1e-30)
        np.testing.assert_allclose(c.K_reduced[:, :12], c.K_full[:, :18] @ la.V, rtol=1e-12, atol=1e-30)
        np.testing.assert_array_equal(c.K_reduced[:, 12:], c.K_full[:, 18:])
        assert 0.0 < c.axis_bound < np.inf
        assert c.dissipative == (case not in ("uncontrolled", "shaping"))
        if case != "robust":   # the controller stored is the one linearised
            np.testing.assert_array_equal(controller_jacobian(c.controller, la.z_e), c.K_full)
    r = la.case("robust")
    wn, zeta, poles = r.damp()
    assert poles.size == 20 and match_eigenvalues(np.sort_complex(poles), r.eigenvalues_reduced)[0] < 1e-9
    d = r.controller.dissipation
    assert f"s^2 + {d.observer_l1:g} s + {d.observer_l2:g}" in r.note


# ----------------------------------------------------------------- round nine (issue 29)
def _weak_damping(cfg, factor):
    """The paper's setup with the robust law's gains times ``factor`` and the config's law the
    damping one, and the damping case's gains times ``factor`` given as the override."""
    d = cfg.dissipation
    scaled = lambda gains: tuple(factor * g for g in gains)  # noqa: E731
    weak = replace(cfg, dissipation=replace(d, law="damping", robust_damping_w=scaled(d.robust_damping_w),
                                            robust_damping_v=scaled(d.robust_damping_v)))
    return LinearAnalysis(weak, damping=(scaled(d.damping_w), scaled(d.damping_v)))


def test_weak_damping_is_asymptotically_stable_beyond_its_round_off_bounds(cfg):
    """Gains of 1e-8 of the tuned ones damp every mode by ~1e-12 1/s: 1e-10 of the spectral radius,
    far below a relative 1e-9 threshold but 400 times the eigenvalues' round-off bounds. The shift
    is real, not round-off: to first order it is linear in the gains (the same at 1e-6, x 100),
    and the verdict (damping and robust cases) is decided by the bounds. The damping override is
    the loop of a config with those gains; the full case is the paper's law whatever the config's."""
    weak, weaker = _weak_damping(cfg, 1e-6), _weak_damping(cfg, 1e-8)
    for case in ("damping", "robust"):
        c, c2 = weak.case(case), weaker.case(case)
        radius = np.max(np.abs(c2.eigenvalues_reduced))
        assert c2.max_real_part == pytest.approx(1e-2 * c.max_real_part, rel=0.05)
        assert -c2.max_real_part < 1e-9 * radius
        assert -c2.max_real_part > 100 * c2.axis_bound
        assert c2.linear_verdict == "asymptotically stable" == c.linear_verdict
    w, v = weaker.damping
    configured = LinearAnalysis(replace(weaker.config, dissipation=replace(weaker.config.dissipation,
                                                                           damping_w=w, damping_v=v)))
    np.testing.assert_array_equal(weaker.case("damping").A_full, configured.case("damping").A_full)
    shaping = weaker.case("shaping").A_full
    np.testing.assert_array_equal(weaker.case("full").A_full, shaping)
    assert not np.array_equal(shaping, weaker.case("damping").A_full)


@pytest.mark.parametrize("case", CASES + ("robust",))
def test_axis_bound_does_not_depend_on_the_states_units(la, case):
    """The round-off bound of the deciding eigenvalue is a property of the loop, not of its units:
    from A_reduced as stored (SI units) it is the case's bound, computed in the scaled states, up
    to the balancing's powers of two (a factor of 4; measured <= 3)."""
    c = la.case(case)
    w, bounds = spectrum_bounds(c.A_reduced, la.entry_accuracy)
    np.testing.assert_allclose(np.sort(w.real), np.sort(c.eigenvalues_reduced.real),
                               atol=1e-9 * np.max(np.abs(w)))
    si = float(bounds[int(np.argmax(w.real / bounds))])
    assert si / 4 < c.axis_bound < 4 * si


def test_a_case_with_nothing_to_note_has_an_empty_note(la):
    """The record's note is text: empty for the uncontrolled, shaping and damping loops (the CLI
    prints a note when there is one)."""
    out = la.summary(steps=(1.0,))
    for case in ALL_CASES:
        assert isinstance(out[case]["note"], str)
    assert [case for case in ALL_CASES if out[case]["note"]] == ["full", "lqr", "robust"]


def test_sampled_rows_are_judged_at_the_linearisations_accuracy(cfg, la):
    """At a step where ZOH's growth is within the round-off bound at the linearisation's entry
    accuracy (9.1e-15) but beyond it at 64 u (7.1e-15), the table's row does not claim pumping,
    as ``pumps_energy`` (the co-simulation's warning) does not."""
    c = la.case("shaping")

    def threshold(h):   # the entry accuracy below which the loop counts as pumping at step h
        r = scheme_rates(c.A_reduced, la.Ar, la.Br, c.K_reduced, h, "zoh", rel=1.0)
        return min(np.max(r["rates"] / r["rate_bounds"]), np.max(r["added_rates"] / r["rate_bounds"]))

    target, h = np.sqrt(ROUNDOFF_REL * la.entry_accuracy), 5e-5
    for _ in range(3):   # the threshold grows as h^2 (growth ~ h, bound ~ 1/h)
        h *= np.sqrt(target / threshold(h))
    assert ROUNDOFF_REL < threshold(h) <= la.entry_accuracy
    (row,) = la.sampled_rows(steps=(h,), schemes=("zoh",))
    assert row.pumps_energy is pumps_energy(cfg, "zoh", h, analysis=la)["pumps"] is False


def test_lqr_gain_solves_its_riccati_equation_with_brysons_weights(la):
    """K_r = R^-1 B^T P with P the stabilising solution of A^T P + P A - P B R^-1 B^T P + Q = 0
    (scipy's CARE solver, in SI units), Q and R by Bryson's rule from the documented maxima
    (1e-4 rad/s of each I_k, 0.1 deg, 1 m, 1 mm/s of m; 1 N m, 0.1 N); a larger position maximum
    changes only the position weights."""
    K, Q, R = lqr_design(la.model, la.z_e)
    m, inertia = la.model.m, la.model.inertia
    xmax = np.r_[inertia * 1e-4, [np.deg2rad(0.1)] * 3, [1.0] * 3, [m * 1e-3] * 3]
    np.testing.assert_allclose(np.diag(Q), xmax**-2.0, rtol=1e-14)
    np.testing.assert_allclose(np.diag(R), np.r_[[1.0] * 3, [0.1] * 3] ** -2.0, rtol=1e-14)
    assert np.count_nonzero(Q - np.diag(np.diag(Q))) == 0 == np.count_nonzero(R - np.diag(np.diag(R)))
    P = solve_continuous_are(la.Ar, la.Br, Q, R)
    np.testing.assert_allclose(K, np.linalg.solve(R, la.Br.T @ P), rtol=1e-6, atol=1e-9 * np.abs(K).max())
    np.testing.assert_array_equal(la.lqr_gain, K)
    K2, Q2, R2 = lqr_design(la.model, la.z_e, state_max={"dR": 2.0}, input_max={"F": 0.2})
    np.testing.assert_allclose(np.diag(Q2) / np.diag(Q), [1.0] * 6 + [0.25] * 3 + [1.0] * 3, rtol=1e-14)
    np.testing.assert_allclose(np.diag(R2) / np.diag(R), [1.0] * 3 + [0.25] * 3, rtol=1e-14)
    assert not np.allclose(K2, K)


@pytest.mark.parametrize("scheme", ["zoh-gauss-seidel", "zoh-jacobi", "predictor-corrector"])
def test_discrete_map_is_one_exchange_of_its_scheme(la, scheme):
    """M (scaled states xi / REDUCED_SCALE) against one exchange written from the scheme's
    definition in SI units, the plant advanced over h with its input held: the exponential of the
    augmented matrix [[A, B], [0, 0]] h (scipy's expm)."""
    c, h = la.case("damping"), 2.0
    Ar, Br, Kr = la.Ar, la.Br, c.K_reduced
    E = expm(np.block([[Ar, Br], [np.zeros((6, 18))]]) * h)

    def plant(xi, u):
        return E[:12, :12] @ xi + E[:12, 12:] @ u

    rng = np.random.default_rng(7)
    xi, u_old = REDUCED_SCALE * rng.standard_normal(12), rng.standard_normal(6)
    M = discrete_map(Ar, Br, Kr, h, scheme)
    if scheme == "zoh-jacobi":      # the plant holds the previous exchange's output
        new = np.r_[plant(xi, u_old), Kr @ xi]
        got = M @ np.r_[xi / REDUCED_SCALE, u_old]
        got[:12] *= REDUCED_SCALE
    else:
        u = Kr @ xi
        if scheme == "predictor-corrector":
            u = 0.5 * (u + Kr @ plant(xi, u))
        new = plant(xi, u)
        got = REDUCED_SCALE * (M @ (xi / REDUCED_SCALE))
    np.testing.assert_allclose(got, new, rtol=1e-9, atol=1e-9 * np.abs(new).max())


def test_a_step_whose_map_overflows_grows_without_bound(la):
    """At h = 1e7 s the uncontrolled loop's e^{A h} (Re s = 3.4e-4 1/s) overflows: every rate is
    reported infinite (no eigenvalue to match), the continuous spectrum is kept, and the loop pumps
    energy, grows and is not faithful."""
    c = la.case("uncontrolled")
    with np.errstate(all="ignore"):   # expm overflows
        r = scheme_rates(c.A_reduced, la.Ar, la.Br, c.K_reduced, 1e7, "zoh-gauss-seidel")
        w = pumps_energy(la.config, "gauss-seidel", 1e7, case="uncontrolled", analysis=la)
    assert r["scheme"] == "zoh" and r["step"] == 1e7
    assert r["max_growth_rate"] == r["max_added_rate"] == r["spectral_radius"] == np.inf
    assert np.isnan(r["min_added_rate"])
    for key in ("added_rates", "rates"):
        np.testing.assert_array_equal(r[key], np.full(12, np.inf))
    np.testing.assert_array_equal(r["rate_bounds"], np.zeros(12))
    np.testing.assert_array_equal(np.sort_complex(r["continuous"]), np.sort_complex(c.eigenvalues_reduced))
    assert r["discrete"].shape == (12,) and np.all(np.isnan(r["discrete"]))
    assert w["pumps"] and w["unstable"] and not w["faithful"] and w["e_folding_s"] == 0.0


@pytest.mark.parametrize("scheme, h", [("zoh", 0.5), ("predictor-corrector", 5.0), ("zoh-jacobi", 0.5)])
def test_scheme_rates_are_the_maps_eigenvalues_against_the_loops(la, scheme, h):
    """The discrete eigenvalues are the map's (numpy), each paired with the continuous s whose
    exp(s h) it approximates (the assignment closest in total); rates, added rates, their extremes and the
    spectral radius are what they are defined to be; the rate bounds scale with the entries' accuracy
    down to 64 u (ROUNDOFF_REL); control's ZOH and the direct exponential give the same rates."""
    c = la.case("damping")
    args = (c.A_reduced, la.Ar, la.Br, c.K_reduced, h, scheme)
    r = scheme_rates(*args, rel=la.entry_accuracy)
    n = 18 if scheme == "zoh-jacobi" else 12
    lam = np.linalg.eigvals(discrete_map(la.Ar, la.Br, c.K_reduced, h, scheme))
    assert r["discrete"].shape == r["continuous"].shape == (12,)
    assert match_eigenvalues(r["discrete"], lam)[0] < 1e-9 and lam.size == n
    np.testing.assert_allclose(np.sort_complex(r["continuous"]), np.sort_complex(c.eigenvalues_reduced), rtol=1e-12)
    cost = np.abs(r["discrete"][:, None] - np.exp(r["continuous"][None, :] * h))
    rows, cols = linear_sum_assignment(cost)   # no pairing is closer in total than the one returned
    assert np.sum(np.diag(cost)) == pytest.approx(cost[rows, cols].sum(), rel=1e-12)
    np.testing.assert_allclose(r["rates"], np.log(np.abs(r["discrete"])) / h, rtol=1e-12)
    np.testing.assert_allclose(r["added_rates"], r["rates"] - r["continuous"].real, rtol=1e-12, atol=1e-20)
    assert r["max_added_rate"] == np.max(r["added_rates"]) and r["min_added_rate"] == np.min(r["added_rates"])
    assert r["max_growth_rate"] == np.max(r["rates"]) and r["step"] == h and r["scheme"] == scheme
    assert r["spectral_radius"] == pytest.approx(np.max(np.abs(lam[np.abs(lam) > 1e-12])), rel=1e-12)
    w, b = spectrum_bounds(discrete_map(la.Ar, la.Br, c.K_reduced, h, scheme), la.entry_accuracy)
    nearest = np.argmin(np.abs(r["discrete"][:, None] - w[None, :]), axis=1)  # |d lambda| / (|lambda| h)
    np.testing.assert_allclose(r["rate_bounds"], b[nearest] / (np.abs(w[nearest]) * h), rtol=1e-6)
    assert np.all(r["rate_bounds"] > 0)
    coarse = scheme_rates(*args, rel=1e-6)["rate_bounds"]
    np.testing.assert_allclose(coarse / r["rate_bounds"], 1e-6 / la.entry_accuracy, rtol=1e-6)
    np.testing.assert_allclose(scheme_rates(*args, rel=1e-20)["rate_bounds"] / r["rate_bounds"],
                               ROUNDOFF_REL / la.entry_accuracy, rtol=1e-6)
    direct = scheme_rates(*args, use_control=False, rel=la.entry_accuracy)
    np.testing.assert_allclose(direct["rates"], r["rates"], rtol=1e-6, atol=1e-6 * np.max(np.abs(r["rates"])))


def test_max_faithful_step_is_the_last_faithful_step_to_its_precision(la):
    """The step returned keeps the amplitude error within the tolerance, and is within 0.1 % of the
    step where it reaches it (the error grows like a power of h); h_max is returned when every step
    up to it is faithful (steps beyond it are not searched), 0 when h_min already is not."""
    from asteroid_hover.analysis.sampled import amplitude_error, max_faithful_step

    c = la.case("shaping")
    loop = (c.A_reduced, la.Ar, la.Br, c.K_reduced)
    h = max_faithful_step(*loop, "zoh", horizon=1e4, tolerance=0.5)
    r = scheme_rates(*loop, h, "zoh", use_control=False)
    assert 0.5 / 1.01 <= amplitude_error(r["continuous"], r["added_rates"], 1e4) <= 0.5
    assert max_faithful_step(*loop, "zoh", horizon=1e4, tolerance=0.5, h_min=1e-3, h_max=h / 1.5) == h / 1.5
    # from just below it, with the grid's second step already beyond: the same step
    again = max_faithful_step(*loop, "zoh", horizon=1e4, tolerance=0.5, h_min=h / 1.01, h_max=1e4 * h)
    assert h / 1.002 < again < h * 1.002
    assert max_faithful_step(*loop, "zoh", tolerance=0.0, h_min=1e-3) == 0.0


def test_pumps_energy_is_the_rows_verdict_with_its_growth(cfg, la):
    """The co-simulation's warning agrees with the table's row (growth, added rate, pumps, faithful)
    at the linearisation's accuracy, takes the co-simulation's scheme names, and builds the
    analysis itself when none is given; e_folding_s is 1 / growth rate, inf for a loop that decays."""
    w = pumps_energy(cfg, "zoh-gauss-seidel", 2.0, analysis=la, horizon=1e4)
    (row,) = la.sampled_rows(steps=(2.0,), schemes=("zoh",), horizon=1e4)
    assert w == dict(scheme="zoh", step=2.0, case="shaping", pumps=row.pumps_energy, unstable=True,
                     max_growth_rate=row.max_growth_rate, max_added_rate=row.max_added_rate,
                     e_folding_s=1.0 / row.max_growth_rate, faithful=row.faithful, horizon=1e4)
    assert w["pumps"] and not w["faithful"]
    assert pumps_energy(cfg, "zoh", 2.0, horizon=1e4) == w
    quiet = pumps_energy(cfg, "pc", 1.0, case="damping", analysis=la)
    assert not quiet["unstable"] and quiet["e_folding_s"] == np.inf and quiet["faithful"]
    assert quiet["scheme"] == "predictor-corrector" and quiet["horizon"] == 2e5


def test_an_unknown_case_is_refused_naming_the_field_and_the_cases(la):
    with pytest.raises(ValueError, match=r"^case: must be one of \('uncontrolled', .*'robust'\), got 'nope'$"):
        la.case("nope")


def test_dissipation_fd_study_differences_the_paper_law_less_the_shaping_law(la):
    """Each record's dissipation norm is the scaled norm of a central difference of the paper's law
    less the shaping law (a second path, not through ``dissipation_control``), at t = 0 and at
    t = 2e4 s (eta13 x 1.6^2, and the term is linear in eta13); the shaping norm is that of the
    shaping law's central difference (its Jacobian's, to the difference's O(step^2))."""
    paper, shaping = la.controller("full"), la.controller("shaping")
    steps = (1e-3, 1e-4)
    sh = np.linalg.norm(_central_fd(shaping.control, 0.0, la.z_e, step=1e-6) * STATE_SCALE)
    norms = {}
    for t in (0.0, 2e4):
        study = dissipation_fd_study(la, steps=steps, t=t) if t else dissipation_fd_study(la, steps=steps)
        assert [sorted(r) for r in study] == [["dissipation_norm", "shaping_norm", "step"]] * 2
        assert [r["step"] for r in study] == list(steps)
        for r in study:
            fd = _central_fd(lambda tt, zz: paper.control(tt, zz) - shaping.control(tt, zz), t, la.z_e,
                             step=r["step"])
            assert r["dissipation_norm"] == pytest.approx(np.linalg.norm(fd * STATE_SCALE), rel=1e-6)
            assert r["shaping_norm"] == pytest.approx(sh, rel=1e-6)
        norms[t] = study[0]["dissipation_norm"]
    assert norms[2e4] / norms[0.0] == pytest.approx(1.6**2, rel=1e-6)


@pytest.mark.parametrize("scheme", ["zoh", "predictor-corrector"])
def test_a_rows_fastest_mode_and_numerical_damping(la, scheme):
    """A row's fastest-mode rate is that of the continuous mode of largest |s| (ZOH on the undamped
    loop: the mode that pumps most, w^2 h / 4), its minimum added rate the most negative one."""
    c = la.case("shaping")
    w = np.max(np.abs(c.eigenvalues_reduced))
    for h in (1.0, 10.0):
        (row,) = la.sampled_rows(steps=(h,), schemes=(scheme,))
        r = scheme_rates(c.A_reduced, la.Ar, la.Br, c.K_reduced, h, scheme, rel=la.entry_accuracy)
        fastest = np.abs(r["continuous"]) == np.max(np.abs(r["continuous"]))
        assert row.fastest_mode_added_rate in r["added_rates"][fastest]
        assert row.min_added_rate == np.min(r["added_rates"]) < row.max_added_rate
        if scheme == "zoh":
            assert row.fastest_mode_added_rate == pytest.approx(w * w * h / 4.0, rel=0.1)
    if scheme == "zoh":   # a loop whose map lists another mode first (Jacobi, 10 s: 8.4e-3 vs 5.0e-3 1/s)
        c = la.case("damping")
        (row,) = la.sampled_rows(steps=(10.0,), case="damping", schemes=("zoh-jacobi",))
        r = scheme_rates(c.A_reduced, la.Ar, la.Br, c.K_reduced, 10.0, "zoh-jacobi", rel=la.entry_accuracy)
        fastest = np.abs(r["continuous"]) == np.max(np.abs(r["continuous"]))
        assert row.fastest_mode_added_rate in r["added_rates"][fastest]


# ------------------------------------------- the python-control builders (issue 29, round ten)
def _rel_scaled(A, B, s=STATE_SCALE):
    sc = lambda M: M * s[None, :] / s[:, None]  # noqa: E731
    return np.linalg.norm(sc(A - B)) / np.linalg.norm(sc(B))


def test_plant_system_linearises_to_the_models_jacobian(la):
    """control.linearize of the scaled plant (x = z / scale) is the model's Jacobian of eq 9 at z_e
    in scaled units, S^-1 A S and S^-1 G (central differences of relative step 1e-6: error ~1e-12,
    round-off ~1e-10), and its outputs are the physical z (C = S). The scaled states are named apart
    from the physical ones (x_Pi_x for Pi_x); the unscaled plant's states are z itself."""
    A, G = la.model.jacobian(la.z_e)
    S = STATE_SCALE
    plant = plant_system(la.model, S)
    fwd, back = (ct.linearize(plant, la.z_e / S, np.zeros(6), eps=e) for e in (1e-6, -1e-6))
    assert _rel_scaled(0.5 * (fwd.A + back.A) * S[:, None] / S[None, :], A) < 1e-8
    np.testing.assert_allclose(0.5 * (fwd.B + back.B) * S[:, None], G, rtol=0, atol=1e-9 * np.max(np.abs(G)))
    np.testing.assert_allclose(0.5 * (fwd.C + back.C), np.diag(S), rtol=0, atol=1e-8 * np.max(S))
    assert plant.state_labels == [f"x_{n}" for n in STATE_SIGNALS] and plant.output_labels == list(STATE_SIGNALS)
    plain = plant_system(la.model)
    assert plain.state_labels == plain.output_labels == list(STATE_SIGNALS)
    np.testing.assert_array_equal(plain.output(0.0, la.z_e, np.zeros(6)), la.z_e)


def test_closed_loop_system_adds_the_disturbance_to_the_law(la):
    """The interconnection's state derivative is the plant's with the law's T, F plus the disturbance
    dT, dF (the same arithmetic, so to round-off), its outputs are the physical states, and its
    signals are named dT_x... in and Pi_x... out. The same loop wired by hand through the systems'
    documented names (``plant.T_x``, ``controller.Pi_x``) has the same dynamics."""
    S = STATE_SCALE
    rng = np.random.default_rng(11)
    law = la.controller("damping").control
    plant, ctrl = plant_system(la.model, S), controller_system(law)
    cl = closed_loop_system(plant, ctrl)
    z = la.z_e + 1e-3 * S * rng.standard_normal(18)
    x = z / S
    d = 0.1 * np.max(np.abs(law(0.0, z))) * rng.standard_normal(6)
    want = la.model.vector_field(S * x, law(0.0, S * x) + d) / S
    np.testing.assert_allclose(cl.dynamics(0.0, x, d), want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))
    assert not np.allclose(cl.dynamics(0.0, x, np.zeros(6)), want, rtol=1e-6)  # the disturbance reaches it
    np.testing.assert_allclose(cl.output(0.0, x, d), z, rtol=1e-15)
    assert (cl.name, cl.noutputs) == ("closed_loop", 18)
    assert cl.input_labels == [f"d{n}" for n in INPUT_SIGNALS] and cl.output_labels == list(STATE_SIGNALS)
    by_name = ct.interconnect(
        [plant, ctrl],
        connections=[[f"plant.{n}", f"controller.{n}"] for n in INPUT_SIGNALS]
        + [[f"controller.{n}", f"plant.{n}"] for n in STATE_SIGNALS],
        inplist=[f"plant.{n}" for n in INPUT_SIGNALS], outlist=[f"plant.{n}" for n in STATE_SIGNALS])
    np.testing.assert_allclose(by_name.dynamics(0.0, x, d), want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))


def test_the_controller_systems_answer_zero_at_zero_inputs(la):
    """python-control evaluates every subsystem once with its inputs at 0 (z = 0 is no state: no
    attitude, R = 0); both controller systems answer 0 there, finite, in their own sizes."""
    ctrl = controller_system(la.controller("full").control)
    np.testing.assert_array_equal(ctrl.output(0.0, [], np.zeros(18)), np.zeros(6))
    robust = la.controller("robust")
    dyn = dynamic_controller_system(robust)
    x0 = robust.initial_state(la.z_e) / robust.state_scale
    np.testing.assert_array_equal(dyn.dynamics(0.0, x0, np.zeros(18)), np.zeros(robust.n_states))
    np.testing.assert_array_equal(dyn.output(0.0, x0, np.zeros(18)), np.zeros(6))
    assert dyn.nstates == robust.n_states and dyn.name == ctrl.name == "controller"


@pytest.mark.parametrize("case", ["damping", "robust"])
def test_the_differenced_loops_error_falls_as_the_step_squared(la, case):
    """fd_closed_loop averages the forward and backward differences of control.linearize: its error
    against the analytic loop falls 100-fold per decade of the step (measured 100.0 for both laws
    at 1e-2 and 1e-3; a one-sided difference falls 10-fold). Round-off is ~1e-13 there."""
    an = la.analytic_closed_loop(case).A
    s = np.r_[STATE_SCALE, la.controller(case).state_scale] if case == "robust" else STATE_SCALE
    errs = [_rel_scaled(la.fd_closed_loop(case, eps=e).A, an, s) for e in (1e-2, 1e-3)]
    assert 50 < errs[0] / errs[1] < 200
    assert la.fd_closed_loop(case).name == "closed_loop_fd"


def test_linearize_closed_loop_differences_the_law_at_its_time(la):
    """The paper's law off z_e depends on t (eta13(t)): control.linearize at t = 2e4 s is A + G K(t)
    with K(t) = controller_jacobian at that time, and differs from the loop at t = 0 (3e-4, the
    premise) by far more than the differences' error (1e-11). The default time is 0."""
    rng = np.random.default_rng(3)
    z = la.z_e + 1e-3 * STATE_SCALE * rng.standard_normal(18)
    paper = la.controller("full")
    A, G = la.model.jacobian(z)
    default = linearize_closed_loop(la.model, paper.control, z).A
    assert np.array_equal(default, linearize_closed_loop(la.model, paper.control, z, t=0.0).A)
    an = {t: A + G @ controller_jacobian(paper, z, t) for t in (0.0, 2e4)}
    for t in an:
        assert _rel_scaled(linearize_closed_loop(la.model, paper.control, z, t=t).A, an[t]) < 1e-8
    assert _rel_scaled(an[0.0], an[2e4]) > 1e-5


def test_the_lqr_feedback_vanishes_at_its_equilibrium_and_is_the_reduced_gain(la):
    """u = -K_z (z - z_e): zero at z_e, and on a tangent displacement dz = V xi it is -K_r xi, the
    LQR gain of the reduced model (pinv(V) V = I), to round-off. A list of numbers is a state too."""
    ctrl = la.controller("lqr")
    np.testing.assert_array_equal(ctrl.control(0.0, la.z_e), np.zeros(6))
    rng = np.random.default_rng(7)
    xi = 1e-3 * REDUCED_SCALE * rng.standard_normal(12)
    want = -la.lqr_gain @ xi
    got = ctrl.control(0.0, list(la.z_e + la.V @ xi))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * np.max(np.abs(want)))
    np.testing.assert_allclose(got, la.case("lqr").K_reduced @ xi, rtol=0, atol=1e-9 * np.max(np.abs(want)))


def test_reduced_systems_name_their_tangent_coordinates(la):
    """The reduced state-space systems carry the tangent coordinates' names (dPi, theta, dR, dP) as
    states and outputs, then a dynamic law's own states; their inputs are T, F."""
    open_loop = la.reduced_ss()
    assert open_loop.state_labels == open_loop.output_labels == list(REDUCED_NAMES)
    assert open_loop.input_labels == list(INPUT_SIGNALS)
    robust = la.reduced_ss("robust")
    assert robust.state_labels == robust.output_labels == list(la.case("robust").reduced_names)
    assert robust.state_labels[:12] == list(REDUCED_NAMES) and robust.nstates == 20


@pytest.mark.parametrize("case", ALL_CASES)
def test_case_spectra_list_the_least_stable_first(la, case):
    """Eigenvalues are listed by decreasing real part (real parts equal to 1e-14 1/s as ties, which
    groups the marginal spectrum's round-off, ~1e-19 here), ties by decreasing imaginary part."""
    c = la.case(case)
    for ev in (c.eigenvalues_reduced, c.eigenvalues_full):
        key = np.round(ev.real, 14)
        assert np.all(np.diff(key) <= 0)
        tied = np.diff(key) == 0
        assert np.all(np.diff(ev.imag)[tied] <= 0)


def test_amplitude_error_closed_forms():
    """amplitude_error against its closed forms, over [0, T] only: an undamped mode's error is
    |e^{dT} - 1| (also for T < 1 s); a decaying mode (a < 0) with added rate d > 0, a + d < 0, peaks
    inside the horizon at t* = ln(a / (a + d)) / d with error -d / (a + d) e^{a t*}; a growing mode is
    measured against its exact amplitude, so its error is |e^{dT} - 1| too. The 400-point log grid
    is 3.5 % apart in t, so a smooth peak is found to (1.7 %)^2 ~ 3e-4 (measured at most 1e-4). The
    error is scale-free: the grid is relative to the horizon."""
    for T, d in ((0.5, 1e-2), (2e5, 1e-7), (2e5, -1e-7)):
        assert amplitude_error(np.array([0.03j]), np.array([d]), T) == pytest.approx(abs(np.expm1(d * T)), rel=1e-12)
        assert amplitude_error(np.array([3.4e-4 + 0j]), np.array([d]), T) == pytest.approx(abs(np.expm1(d * T)),
                                                                                          rel=1e-12)
    for a, d in ((-0.02, 0.01), (-1e-3, 5e-4), (-1e-4, 2e-5)):
        t_star = np.log(a / (a + d)) / d
        peak = -d / (a + d) * np.exp(a * t_star)
        assert amplitude_error(np.array([a + 0.03j]), np.array([d]), 2e5) == pytest.approx(peak, rel=3e-4)
        # scale-free: rates times s and the horizon over s give the same error (the grid is relative to T)
        for s in (1e4, 1e-4):
            assert amplitude_error(np.array([s * (a + 0.03j)]), np.array([s * d]), 2e5 / s) == pytest.approx(
                amplitude_error(np.array([a + 0.03j]), np.array([d]), 2e5), rel=1e-9)


def test_the_sampled_judges_at_their_thresholds():
    """A loop is faithful at an amplitude error equal to its tolerance (<=, as documented); a rate
    equal to its round-off bound is within round-off, so neither growth nor pumping (strictly
    beyond the bound)."""
    from asteroid_hover.analysis.sampled import is_faithful, loop_grows, scheme_pumps

    r = dict(continuous=np.array([0.03j, -1e-4 + 0j]), added_rates=np.array([1e-7, 2e-6]))
    err = amplitude_error(r["continuous"], r["added_rates"], 2e5)
    assert is_faithful(r, 2e5, err) and not is_faithful(r, 2e5, np.nextafter(err, 0.0))
    bound = np.array([1e-12, 1e-12])
    at = dict(rates=bound.copy(), added_rates=bound.copy(), rate_bounds=bound)
    assert not loop_grows(at) and not scheme_pumps(at)
    above = np.nextafter(bound, 1.0)
    assert loop_grows(dict(at, rates=above)) and not scheme_pumps(dict(at, rates=above))
    assert scheme_pumps(dict(at, rates=above, added_rates=above))


@pytest.mark.parametrize("case", ALL_CASES)
def test_the_loops_matrices_have_no_eigenvalue_for_balancing_to_isolate(la, case):
    """spectrum_bounds balances without gebal's permutation; on the loops' matrices (each case's,
    and a sampled map's) the permutation would find nothing to isolate: the same balanced matrix."""
    from scipy.linalg import matrix_balance

    c = la.case(case)
    A = c.A_reduced * c.reduced_scale[None, :] / c.reduced_scale[:, None]
    mats = [A]
    if case in CASES:
        mats.append(discrete_map(la.Ar, la.Br, c.K_reduced, 1.0, "zoh"))
    for M in mats:
        np.testing.assert_array_equal(matrix_balance(M, permute=True)[0], matrix_balance(M, permute=False)[0])
