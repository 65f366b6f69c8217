"""Energy-Casimir stability (eqs 18-27) and potential shaping (eqs 36-61) against the paper."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import mpmath
import numpy as np
import pytest

from asteroid_hover.core.dynamics import Model, hat, poisson_tensor
from asteroid_hover.analysis.energy_casimir import COEFFICIENT_NAMES, REQUIRED_SIGNS, analyse, hessian_F
from asteroid_hover.analysis.linear import LinearAnalysis
from asteroid_hover.analysis.verdicts import EC_CERTIFIED, EC_NOT_CERTIFIED, EC_UNDECIDED
from asteroid_hover.core.controllers import HoveringController
from asteroid_hover.core.params import Config, Dissipation, Shaping, Spacecraft, load_config


#: The coefficients as printed after eq 65 (uncontrolled) and after eq 66 (controlled).
PRINTED = {
    "A1": "9.1519e15", "A0": "-3.1195e12", "B2": "-2.9173e30", "B1": "1.8177e27", "B0": "9.9405e18",
    "C2": "-1.1244e33", "C1": "4.504e27", "C0": "4.4876e19", "D2": "-3.5369e11", "D1": "2.8316e6",
    "D0": "-0.0063",
}
PRINTED_CONTROLLED = {
    "A1": "-9.4299e16", "A0": "1.7571e13", "B2": "-2.9173e30", "B1": "2.1094e27", "B0": "-5.8336e22",
    "C2": "-1.1244e33", "C1": "1.1694e29", "C0": "-4.4970e23", "D2": "-3.5369e11", "D1": "2.8316e6",
    "D0": "-0.0064",
}


@pytest.fixture(scope="module")
def results(cfg, model, eq):
    return analyse(model, eq), analyse(model, eq, cfg.shaping)


def _significant_digits(printed: str) -> int:
    mantissa = printed.lower().split("e")[0].lstrip("+-").replace(".", "")
    return len(mantissa.lstrip("0"))


def _rounded(value: float, digits: int) -> float:
    return float(f"{value:.{digits - 1}e}")


# ------------------------------------------------------------------ published numbers
@pytest.mark.parametrize("name", COEFFICIENT_NAMES)
def test_uncontrolled_coefficient_as_printed(results, name: str) -> None:
    printed = PRINTED[name]
    assert _rounded(results[0].coefficients[name], _significant_digits(printed)) == float(printed)


@pytest.mark.parametrize("name", COEFFICIENT_NAMES)
def test_controlled_coefficient_as_printed(results, name: str) -> None:
    printed = PRINTED_CONTROLLED[name]
    assert _rounded(results[1].coefficients[name], _significant_digits(printed)) == float(printed)


def test_significant_digits_helper() -> None:
    assert [_significant_digits(s) for s in ("9.1519e15", "4.504e27", "-4.4970e23", "-0.0063")] == [5, 4, 5, 2]


def test_verdicts(results) -> None:
    uncontrolled, controlled = results
    assert uncontrolled.violated == ["A1", "A0", "B0", "C0"]
    assert not uncontrolled.stable
    assert controlled.violated == []
    assert controlled.stable
    assert np.all(controlled.tangent_eigenvalues > 0)


def test_B0_is_a_near_cancellation_with_a_closed_form(model, eq, results) -> None:
    # On the equilibrium B0 = 36 m mu^2 tau2 (Ixx - Iyy) (= 9.9405e18 exactly).  The model gets it
    # from a 3x3 determinant whose products cancel (rounding R_e to 1156.5 m flips its sign), so
    # relative 1e-10 rather than round-off.
    closed = 36 * model.m * model.mu**2 * model.tau2 * (model.Ixx - model.Iyy)
    assert results[0].coefficients["B0"] == pytest.approx(closed, rel=1e-10)


# ------------------------------------------------------------------ eqs 20-24
def _hessian_eqs_20_to_24(model: Model, Re: float) -> np.ndarray:
    """Eq 20 with eqs 21-24 for the u-axis equilibrium of eq 14, typed from the paper.

    The blocks d2V/(db dR) sit with rows as R components (the (R, b) position of eq 20) and
    their transposes at (b, R).
    """
    mu, m, w, t0, t2 = model.mu, model.m, model.omega, model.tau0, model.tau2
    Ixx, Iyy, Izz = model.inertia
    I = np.diag(model.inertia)
    trI = Ixx + Iyy + Izz
    E3 = np.eye(3)
    al, be, ga = E3
    aa, bb, gg = np.outer(al, al), np.outer(be, be), np.outer(ga, ga)
    V_aR = -6 * mu * m * t2 / Re**4 * (E3 - 4 * aa)                       # eq 21
    V_bR = 6 * mu * m * t2 / Re**4 * np.outer(be, al)                      # eq 22
    V_gR = -3 * mu * m * t0 / Re**4 * np.outer(ga, al)                     # eq 23
    V_RR = (mu * m / Re**3 * (E3 - 3 * aa)                                 # eq 24
            + 1.5 * mu / Re**5 * ((15 * Ixx - 5 * trI + 5 * t0 * m - 34 * t2 * m) * aa + 4 * t2 * m * bb
                                  - 2 * t0 * m * gg + 2 * I - (5 * Ixx - trI + t0 * m - 10 * t2 * m) * E3))
    k = 6 * mu * m * t2 / Re**3
    Z = np.zeros((3, 3))
    rows = [  # eq 20, block rows Pi, alpha, beta, gamma, R, P
        [np.linalg.inv(I), Z, Z, -w * E3, Z, Z],
        [Z, k * (E3 - aa), Z, Z, V_aR.T, Z],
        [Z, Z, k * aa, Z, V_bR.T, Z],
        [-w * E3, Z, Z, w**2 * (Izz + m * Re**2) * E3 - 3 * mu * m * t0 / Re**3 * aa,
         V_gR.T + w**2 * m * Re * hat(be), -w * Re * hat(al)],
        [Z, V_aR, V_bR, V_gR - w**2 * m * Re * hat(be), V_RR, w * hat(ga)],
        [Z, Z, Z, w * Re * hat(al), -w * hat(ga), E3 / m],
    ]
    return np.block(rows)


def test_hessian_of_F_is_eq_20(model, eq) -> None:
    paper = _hessian_eqs_20_to_24(model, eq.R_e)
    ours = hessian_F(model, eq)
    # Per 3x3 block, relative to the block's largest entry: the closed forms and the model's
    # general-state Hessian agree to round-off (entries of a block share one scale).
    for i in range(6):
        for j in range(6):
            a = ours[3 * i:3 * i + 3, 3 * j:3 * j + 3]
            b = paper[3 * i:3 * i + 3, 3 * j:3 * j + 3]
            np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-13 * max(np.abs(b).max(), 1e-300),
                                       err_msg=f"block ({i}, {j})")


def test_hessian_with_shaping_adds_W(cfg, model, eq) -> None:
    # eqs 37, 40, 43: grad^2 F_C = grad^2 F + W on the (alpha, beta, gamma, R) rows and columns.
    diff = hessian_F(model, eq, cfg.shaping) - hessian_F(model, eq)
    expected = np.zeros((18, 18))
    expected[3:15, 3:15] = cfg.shaping.W
    # Adding W to entries up to ~ 91 (the alpha block) rounds at eps times the entry.
    np.testing.assert_allclose(diff, expected, rtol=0.0,
                               atol=2 * np.finfo(float).eps * np.abs(hessian_F(model, eq)).max())


# ------------------------------------------------------------------ eqs 18, 19, 25, 26
def _projection_eqs_18_19(z_e: np.ndarray) -> np.ndarray:
    al, be, ga = z_e[3:6], z_e[6:9], z_e[9:12]
    K = np.zeros((18, 6))
    for col, pairs in enumerate([[(0, al)], [(1, be)], [(2, ga)], [(0, be), (1, al)],
                                 [(0, ga), (2, al)], [(1, ga), (2, be)]]):
        for block, vec in pairs:        # block 0, 1, 2 = rows of alpha, beta, gamma (eq 19)
            K[3 + 3 * block:6 + 3 * block, col] = vec
    return np.eye(18) - K @ np.linalg.inv(K.T @ K) @ K.T


@pytest.mark.parametrize("controlled", [False, True])
def test_tangent_eigenvalues_are_the_nonzero_eigenvalues_of_eq_25(cfg, model, eq, controlled: bool) -> None:
    shaping = cfg.shaping if controlled else None
    res = analyse(model, eq, shaping)
    Pz = _projection_eqs_18_19(eq.z_e)
    lam = np.linalg.eigvalsh(Pz @ hessian_F(model, eq, shaping) @ Pz)
    top = np.abs(lam).max()
    order = np.argsort(np.abs(lam))
    zeros, rest = lam[order[:6]], np.sort(lam[order[6:]])
    # The Hessian spans eleven decades (1/m ~ 2e-4 to 6 mu m tau2/R_e^3 ~ 91, and the smallest
    # tangent eigenvalue ~ 2e-9): eigenvalues are accurate to ~ eps |lam|_max, so the six zeros
    # are below 100 eps |lam|_max, the twelve others above 100 times that, and they agree to it.
    tol = 100 * np.finfo(float).eps * top
    assert np.all(np.abs(zeros) < tol)
    assert np.all(np.abs(rest) > 100 * tol)
    np.testing.assert_allclose(rest, res.tangent_eigenvalues, rtol=0.0, atol=tol)
    np.testing.assert_allclose(np.sort(res.projected_eigenvalues), np.sort(lam), rtol=0.0, atol=tol)


@pytest.mark.parametrize("controlled", [False, True])
def test_coefficients_factor_the_characteristic_polynomial(cfg, model, eq, controlled: bool) -> None:
    # The roots of the factors of eq 26 / 49 with the computed coefficients are the 12 tangent
    # eigenvalues (and 1/Izz for the factor Izz s - 1).
    res = analyse(model, eq, cfg.shaping if controlled else None)
    c = res.coefficients
    Re, m = eq.R_e, model.m
    factors = [
        [model.Izz, -1.0],
        [m * Re**5, c["A1"], c["A0"]],
        [2 * m * Re**8, c["B2"], c["B1"], c["B0"]],
        [4 * model.Ixx * Re**8, c["C2"], c["C1"], c["C0"]],
        [2 * m * model.Iyy, c["D2"], c["D1"], c["D0"]],
    ]
    roots = np.sort(np.concatenate([np.roots(f) for f in factors]).real)
    # Same accuracy as the eigenvalues themselves, ~ eps |lam|_max (see the eq 25 test).
    np.testing.assert_allclose(roots, res.tangent_eigenvalues, rtol=0.0,
                               atol=100 * np.finfo(float).eps * np.abs(res.tangent_eigenvalues).max())


# ------------------------------------------------------------------ eqs 48, 50-60
GAIN_SETS = [
    {"eta2": 1e-4, "eta3": 1e-4, "eta6": 1e-4, "eta10": 0.01, "eta11": 1e-4, "eta12": 1e-4},   # eq 66
    {"eta2": 3e-3, "eta3": 2e-2, "eta6": 5e-4, "eta10": 0.2, "eta11": 7e-3, "eta12": 4e-2},
    {"eta2": 0.0, "eta3": 0.0, "eta6": 0.0, "eta10": 0.0, "eta11": 0.0, "eta12": 1.0},
]


def _closed_forms(model: Model, Re: float, c: dict[str, float], e: dict[str, float]) -> dict[str, list[float]]:
    """Eqs 50-60: each controlled coefficient as the list of its terms (summed by the caller)."""
    mu, m, w, t0, t2 = model.mu, model.m, model.omega, model.tau0, model.tau2
    Ixx, Iyy, Izz = model.inertia
    e2, e3, e6, e10, e11, e12 = (e[f"eta{k}"] for k in (2, 3, 6, 10, 11, 12))
    return {
        "A1": [c["A1"], -e10 * m * Re**5],                                                       # 50
        "A0": [c["A0"], Re**5 * e10],                                                            # 51
        "B2": [c["B2"], -2 * e11 * Re**8 * m, -e2 * Re**8 * m],                                  # 52
        "B1": [c["B1"], e11 * e2 * Re**8 * m, 2 * e11 * Re**5 * (Re**3 + 6 * m**2 * mu * t2),   # 53
               e2 * Re**3 * (m**2 * Re**2 * mu + 21 * m**2 * mu * t2 - 1.5 * m**2 * mu * t0 + Re**5
                             + 4.5 * m * mu * Iyy - 6 * m * Ixx * mu + 1.5 * m * mu * Izz)],
        "B0": [c["B0"], -e11 * e2 * Re**8, -12 * mu * m * Re**5 * t2 * e11,                      # 54
               e2 * Re**3 * (6 * Ixx * mu - m * Re**2 * mu - 21 * m * mu * t2 + 1.5 * m * mu * t0
                             + m * w**2 * Re**5 - 4.5 * mu * Iyy - 1.5 * mu * Izz)],
        "C2": [c["C2"], -2 * e3 * Ixx * Re**8, -4 * e12 * Ixx * Re**8],                         # 55
        "C1": [c["C1"], 2 * e12 * e3 * Ixx * Re**8,                                              # 56
               e3 * Re**3 * (30 * m * Ixx * mu * t2 + 9 * Ixx * mu * Izz - 9 * m * Ixx * mu * t0
                             - 12 * Ixx**2 * mu + 2 * m * Re**2 * Ixx * mu + 3 * Ixx * mu * Iyy + 2 * Re**5),
               e12 * Re**5 * (4 * Re**3 + 2 * m * w**2 * Ixx * Re**5 + 2 * Re**3 * w**2 * Ixx * Izz
                              - 6 * m * Ixx * mu * t0 + 12 * m * Ixx * mu * t2)],
        "C0": [c["C0"], -2 * e12 * e3 * Re**8,                                                   # 57
               e12 * Re**5 * (6 * m * mu * t0 - 12 * m * mu * t2 - 2 * m * w**2 * Re**5
                              - 2 * Re**3 * w**2 * Izz + 2 * Re**3 * w**2 * Ixx),
               e3 * Re**3 * (12 * Ixx * mu - 3 * mu * Iyy - 2 * m * Re**2 * mu - 9 * mu * Izz
                             + 9 * m * mu * t0 - 30 * m * mu * t2)],
        "D2": [c["D2"], -e6 * m * Iyy],                                                          # 58
        "D1": [c["D1"], e6 * m, e6 * Iyy],                                                       # 59
        "D0": [c["D0"], -e6],                                                                    # 60
    }


@pytest.mark.parametrize("gains", GAIN_SETS)
def test_controlled_coefficients_follow_eqs_50_to_60(model, eq, results, gains) -> None:
    controlled = analyse(model, eq, Shaping.from_etas(**gains)).coefficients
    for name, terms in _closed_forms(model, eq.R_e, results[0].coefficients, gains).items():
        # Relative to the sum of the magnitudes of the terms (B0 and C0 are near-cancellations):
        # they agree to ~1e-15, except D0 (~1e-11), whose 3x3 determinant itself cancels.
        assert controlled[name] == pytest.approx(sum(terms), abs=1e-10 * sum(abs(t) for t in terms)), name


def test_only_sums_of_attitude_gains_matter(model, eq) -> None:
    # Eq 48's reason: only eta2 + eta4, eta3 + eta7, eta6 + eta8 enter the projected Hessian.
    a = analyse(model, eq, Shaping.from_etas(eta2=3e-3, eta3=2e-3, eta6=1e-3))
    b = analyse(model, eq, Shaping.from_etas(eta4=3e-3, eta7=2e-3, eta8=1e-3))
    # Eigenvalues to ~ eps |lam|_max (see the eq 25 test), the coefficients to ~1e-11 (see eqs 50-60).
    lam_max = np.abs(a.tangent_eigenvalues).max()
    np.testing.assert_allclose(a.tangent_eigenvalues, b.tangent_eigenvalues, rtol=0.0,
                               atol=100 * np.finfo(float).eps * lam_max)
    for name in COEFFICIENT_NAMES:
        assert a.coefficients[name] == pytest.approx(b.coefficients[name], rel=1e-10), name


def test_coupling_gains_give_eigenvalues_but_no_factorisation(model, eq) -> None:
    rng = np.random.default_rng(3)
    A = rng.standard_normal((12, 12))
    res = analyse(model, eq, Shaping(1e-3 * (A + A.T)))
    assert res.coefficients is None and res.violated == [] and res.undecided == []
    assert res.coefficient_test == "not applicable" and res.status == {
        "certified": EC_CERTIFIED, "not certified": EC_NOT_CERTIFIED}[res.eigenvalue_test]  # eq 25 alone
    assert res.tangent_eigenvalues.shape == (12,)
    assert res.stable == bool(np.all(res.tangent_eigenvalues > 0))


# ------------------------------------------------------------------ eqs 39, 41, 42: structure
def _blocks(W: np.ndarray) -> dict[str, np.ndarray]:
    """The blocks of eq 39 from the 12x12 W: W_xy is the (y, x) block (W_aR: rows R, cols alpha)."""
    idx = {"a": 0, "b": 1, "g": 2, "R": 3}
    out = {}
    for x in idx:
        for y in idx:
            out[f"W_{x}{y}"] = W[3 * idx[y]:3 * idx[y] + 3, 3 * idx[x]:3 * idx[x] + 3]
    return out


def _shaping_law_eqs_41_42(W: np.ndarray, z: np.ndarray, z_e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """T_C1 and F_C1 typed from eqs 41-42."""
    B = _blocks(W)
    da, db, dg, dR = (z[3 + 3 * k:6 + 3 * k] - z_e[3 + 3 * k:6 + 3 * k] for k in range(4))
    a, b, g, R = (z[3 + 3 * k:6 + 3 * k] for k in range(4))   # = (x_e + delta x)
    force_part = B["W_aR"] @ da + B["W_bR"] @ db + B["W_gR"] @ dg + B["W_RR"] @ dR
    T = (np.cross(R, force_part)
         + np.cross(a, B["W_aa"] @ da + B["W_ab"].T @ db + B["W_ag"].T @ dg + B["W_aR"].T @ dR)
         + np.cross(b, B["W_ab"] @ da + B["W_bb"] @ db + B["W_bg"].T @ dg + B["W_bR"].T @ dR)
         + np.cross(g, B["W_ag"] @ da + B["W_bg"] @ db + B["W_gg"] @ dg + B["W_gR"].T @ dR))
    return T, -force_part


def _grad_delta_V(W: np.ndarray, z: np.ndarray, z_e: np.ndarray) -> np.ndarray:
    """grad_z of Delta V = (1/2) dq' W dq, dq = [d alpha, d beta, d gamma, d R] (eq 39)."""
    g = np.zeros(18)
    g[3:15] = W @ (z[3:15] - z_e[3:15])
    return g


@pytest.mark.parametrize("which", ["paper", "full"])
def test_shaping_law_is_B_grad_delta_V(cfg, model, eq, which: str) -> None:
    rng = np.random.default_rng(11)
    A = rng.standard_normal((12, 12))
    W = cfg.shaping.W if which == "paper" else 1e-3 * (A + A.T)   # eq 66, or all blocks of eq 39
    ctrl = HoveringController(model, eq, Shaping(W), Dissipation())
    scale = np.repeat([60.0, 1.0, 1.0, 1.0, eq.R_e, 1700.0], 3)
    for _ in range(5):
        z = eq.z_e + 0.1 * scale * rng.standard_normal(18)
        flow = poisson_tensor(z) @ _grad_delta_V(W, z, eq.z_e)
        # The package's law (core.controllers) against eqs 41-42 typed from the paper and against
        # the structure: grad Delta V has no Pi, P part, so only the Pi rows (b x dDV/db, eq 29)
        # and the P rows (-dDV/dR, eq 30) of B(z) grad Delta V are non-zero.
        T, F = _shaping_law_eqs_41_42(W, z, eq.z_e)
        u = ctrl.shaping_control(z)
        np.testing.assert_array_equal(flow[3:15], 0.0)
        for TT, FF in ((T, F), (u[:3], u[3:])):
            np.testing.assert_allclose(flow[0:3], TT, rtol=1e-12, atol=1e-12 * np.abs(T).max())
            np.testing.assert_allclose(flow[15:18], FF, rtol=1e-12, atol=1e-12 * np.abs(F).max())
        # The structure is preserved: eq 9 with u = [T_C1, F_C1] is B(z) grad (H + Delta V).
        shaped = model.vector_field(z, np.concatenate([T, F]))
        generic = poisson_tensor(z) @ (model.hamiltonian_gradient(z) + _grad_delta_V(W, z, eq.z_e))
        bound = np.abs(poisson_tensor(z)) @ np.abs(model.hamiltonian_gradient(z) + _grad_delta_V(W, z, eq.z_e))
        assert np.all(np.abs(shaped - generic) <= 1e-10 * bound)


def test_shaping_law_vanishes_at_the_equilibrium(cfg, model, eq) -> None:
    # eqs 31-34: the package's shaping law, for the paper's gains and for a full W
    rng = np.random.default_rng(5)
    A = rng.standard_normal((12, 12))
    for W in (cfg.shaping.W, 1e-3 * (A + A.T)):
        u = HoveringController(model, eq, Shaping(W), Dissipation()).shaping_control(eq.z_e)
        assert not np.any(u)


@pytest.mark.parametrize("block, value", [("W_aR", 1e-7), ("W_gR", 1e-3), ("W_ab", 1e-5)])
def test_coupling_gains_are_not_factored(cfg, model, eq, block, value):
    """Gains that couple the factors of eq 49 (an off-diagonal block of W, far above round-off):
    the factorisation does not hold, so no coefficients are reported; where a result is called
    decoupled its factors' eigenvalues are the tangent eigenvalues (a block-diagonal matrix's)."""
    import tomllib

    from asteroid_hover.core.params import config_from_dict
    from asteroid_hover.io import PAPER_CONFIG

    data = tomllib.loads(PAPER_CONFIG.read_text())
    data["shaping"][block] = [[value] * 3] * 3
    shaping = config_from_dict(data).shaping
    res = analyse(model, eq, shaping)
    assert res.coefficients is None and res.block_eigenvalues == {} and res.violated == []
    plain = analyse(model, eq, cfg.shaping)  # the diagonal gains: decoupled, factored
    assert plain.coefficients is not None
    factors = np.sort(np.concatenate(list(plain.block_eigenvalues.values())))
    np.testing.assert_allclose(factors, np.sort(plain.tangent_eigenvalues), rtol=1e-9,
                               atol=1e-12 * np.max(np.abs(factors)))


@pytest.mark.parametrize("preset, axis", [("paper", "-u"), ("itokawa", "v"), ("itokawa", "-v")])
def test_factorisation_on_the_other_axes(preset, axis) -> None:
    """Eq 26 on the -u and v axes (on v, Ixx and Iyy swap roles, eq 16): the factors' roots, with the
    leads of eq 26 (C: 4 I_r R^8, D: 2 m I_t, I_r the moment about the radial axis), are the
    tangent eigenvalues; the five factors are reported by name."""
    from dataclasses import replace

    from asteroid_hover.core.equilibrium import find_equilibrium
    from asteroid_hover.core.params import EquilibriumChoice, load_config
    from asteroid_hover.io import config_path

    cfg = load_config(config_path(preset))
    cfg = replace(cfg, equilibrium=EquilibriumChoice(axis=axis))
    model = Model(cfg.asteroid, cfg.spacecraft)
    eq = find_equilibrium(cfg, model)
    res = analyse(model, eq, cfg.shaping)
    assert set(res.block_eigenvalues) == {"I", "A", "B", "C", "D"}
    c, Re, m = res.coefficients, eq.R_e, model.m
    I_r, I_t = (model.Ixx, model.Iyy) if axis.endswith("u") else (model.Iyy, model.Ixx)
    factors = [[model.Izz, -1.0], [m * Re**5, c["A1"], c["A0"]], [2 * m * Re**8, c["B2"], c["B1"], c["B0"]],
               [4 * I_r * Re**8, c["C2"], c["C1"], c["C0"]], [2 * m * I_t, c["D2"], c["D1"], c["D0"]]]
    roots = np.sort(np.concatenate([np.roots(f) for f in factors]).real)
    np.testing.assert_allclose(roots, res.tangent_eigenvalues, rtol=0.0,
                               atol=100 * np.finfo(float).eps * np.abs(res.tangent_eigenvalues).max())
    np.testing.assert_array_equal(res.hessian, hessian_F(model, eq, cfg.shaping))


def test_characteristic_polynomial_is_numpys() -> None:
    """The principal-minor sums against np.poly (the eigenvalues multiplied out) on a well-scaled matrix."""
    from asteroid_hover.analysis.energy_casimir import characteristic_polynomial

    rng = np.random.default_rng(2)
    for n in (1, 2, 3, 4):
        M = rng.standard_normal((n, n))
        np.testing.assert_allclose(characteristic_polynomial(M), np.poly(M), rtol=1e-12, atol=1e-12)


def test_round_off_coupling_is_still_factored(model, eq) -> None:
    """A coupling at round-off level (1e-12 N m against attitude blocks of ~91 N m) does not stop the
    factorisation: 1e-12 of each pair's scale is the decoupling test's margin."""
    import tomllib

    from asteroid_hover.core.params import config_from_dict
    from asteroid_hover.io import PAPER_CONFIG

    data = tomllib.loads(PAPER_CONFIG.read_text())
    data["shaping"]["W_ab"] = [[1e-12] * 3] * 3
    res = analyse(model, eq, config_from_dict(data).shaping)
    assert res.coefficients is not None and res.violated == []


# ------------------------------------------------------------------ machine- and unit-independent verdicts
ROOT = Path(__file__).resolve().parents[1]


def _in_other_units(cfg: Config, k: float, L: float) -> Config:
    """The same physical system with mass unit 1/k and length unit 1/L: the spacecraft's mass and
    every gain times k (energy-type gains N m times k L^2, N/m times k, N times k L), lengths times L."""
    a = cfg.asteroid
    asteroid = replace(a, mu=a.mu * L**3, radius=a.radius * L, body_radius=a.body_radius * L)
    sc = Spacecraft(cfg.spacecraft.mass * k, tuple(i * k * L**2 for i in cfg.spacecraft.inertia))
    W = np.array(cfg.shaping.W)
    W[:9, :9] *= k * L**2
    W[9:, 9:] *= k
    W[:9, 9:] *= k * L
    W[9:, :9] *= k * L
    return cfg.with_(asteroid=asteroid, spacecraft=sc, shaping=Shaping(W))


def _verdicts(cfg: Config) -> dict:
    la = LinearAnalysis(cfg)
    out = {"R_e": la.equilibrium.R_e}
    for case in ("uncontrolled", "shaping"):
        c = la.case(case)
        ec = c.energy_casimir
        out[case] = dict(status=ec.status, violated=ec.violated, undecided=ec.undecided, margin=ec.margin,
                         bound=ec.margin_bound, linear=c.linear_verdict, verdict=c.verdict[0],
                         coefficient_margins=ec.coefficient_margins, coefficient_bounds=ec.coefficient_bounds)
    return out


@pytest.mark.parametrize("path", [ROOT / "models" / "paper.toml", ROOT / "models" / "asteroids" / "kleopatra.toml"],
                         ids=["paper", "kleopatra"])
def test_verdicts_do_not_depend_on_units(path) -> None:
    """Mass and gains times k, lengths times L: the same verdicts, R_e times L, and the same margins
    (to their round-off bounds, and to 1e-9 of their unit scale).  Kleopatra's shaped margin is 4e-10:
    the smallest eigenvalue of the SI Hessian (-9e-10 among values up to 7e6) is round-off there."""
    cfg = load_config(path)
    ref = _verdicts(cfg)
    for k, L in ((1e-3, 1.0), (1e3, 1.0), (1.0, 1e-2), (1.0, 1e2)):
        got = _verdicts(_in_other_units(cfg, k, L))
        assert got["R_e"] == pytest.approx(L * ref["R_e"], rel=1e-12)
        for case in ("uncontrolled", "shaping"):
            a, b = ref[case], got[case]
            for key in ("status", "violated", "undecided", "linear", "verdict"):
                assert b[key] == a[key], (k, L, case, key)
            assert abs(b["margin"] - a["margin"]) <= min(1e-9, a["bound"] + b["bound"]), (k, L, case)
            for n, m in a["coefficient_margins"].items():
                assert abs(b["coefficient_margins"][n] - m) <= min(1e-9, a["coefficient_bounds"][n]
                                                                   + b["coefficient_bounds"][n]), (k, L, case, n)
    assert ref["shaping"]["status"] == EC_CERTIFIED and ref["shaping"]["verdict"] == "Lyapunov stable"


def _boundary_shaping(cfg: Config, model: Model, eq, offset: float) -> Shaping:
    """eta10 at the A0 = 0 boundary of eq 61 (exactly, in mpmath, for the 2x2 A block of the
    tangent Hessian: adding d eta10 changes det by d M_PP) plus ``offset`` times |M_RR|."""
    from asteroid_hover.analysis.energy_casimir import TANGENT_NAMES, tangent_basis

    E = tangent_basis(eq.z_e)
    M = E.T @ hessian_F(model, eq, cfg.shaping) @ E
    i, j = TANGENT_NAMES.index("R_x"), TANGENT_NAMES.index("P_y")
    a, b, c = (mpmath.mpf(float(x)) for x in (M[i, i], M[i, j], M[j, j]))
    W = np.array(cfg.shaping.W)
    W[9, 9] = float(mpmath.mpf(W[9, 9]) - (a * c - b * b) / c + offset * abs(a))
    return Shaping(W)


@pytest.mark.parametrize("offset", [1e-15, 0.0, -1e-15])
def test_a_case_on_the_boundary_is_undecided(cfg, model, eq, offset) -> None:
    """eta10 tuned so the certificate's margin is ~1e-14 of its scale (the unit diagonal): within the
    round-off bound, so 'undecided: within numerical precision' (never certified on one machine and
    not certified on another); both tests say so, and the combined verdict is undecided."""
    res = analyse(model, eq, _boundary_shaping(cfg, model, eq, offset))
    assert abs(res.margin) <= 3e-14 < res.margin_bound
    assert res.status == EC_UNDECIDED and not res.stable and res.certificate is None
    assert (res.eigenvalue_test, res.coefficient_test) == ("undecided", "undecided")
    assert res.undecided == ["A0"] and res.violated == []
    la = LinearAnalysis(cfg.with_(shaping=_boundary_shaping(cfg, model, eq, offset)))
    c = la.case("shaping")
    assert c.certificate == EC_UNDECIDED
    assert c.linear_verdict == "spectrally stable (marginal)" and c.verdict[0] == "undecided"
    for r in (c, la.case("robust")):   # the robust loop's certificate is the shaping's
        assert r.agreement and r.outcome == f"consistent: {r.linear_verdict}; energy-Casimir {EC_UNDECIDED}"


@pytest.mark.parametrize("offset, status", [(1e-12, EC_CERTIFIED), (-1e-12, EC_NOT_CERTIFIED)])
def test_just_off_the_boundary_is_decided(cfg, model, eq, offset, status) -> None:
    """A thousand times farther (margin ~1e-11, the bound ~1e-13): decided, each side its own way."""
    res = analyse(model, eq, _boundary_shaping(cfg, model, eq, offset))
    assert res.status == status and abs(res.margin) > 10 * res.margin_bound
    assert res.violated == ([] if status == EC_CERTIFIED else ["A0"])


def test_the_two_tests_never_contradict_silently() -> None:
    """If the eigenvalue test and the sign conditions ever disagree, the outcome is undecided and says so;
    one test within precision defers to the other, and says which decided."""
    from asteroid_hover.analysis.energy_casimir import _combine

    status, note = _combine("certified", "not certified")
    assert status == EC_UNDECIDED and "disagree" in note
    assert _combine("undecided", "certified") == (EC_CERTIFIED, "the coefficient test decides (certified); "
                                                  "the eigenvalue test is within numerical precision")
    assert _combine("not certified", "not applicable") == (EC_NOT_CERTIFIED, "")


def test_shifted_cholesky_proves_a_tiny_margin_and_refuses_a_tinier_one() -> None:
    """The definiteness decision on a matrix with a known smallest eigenvalue (a rotation of
    diag(eps_min, 1, 2)): 1e-10 is proven positive, -1e-10 negative, 1e-17 is within the bound."""
    from asteroid_hover.analysis.definiteness import decide_definite

    c, s = np.cos(0.3), np.sin(0.3)
    Q = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    for lam, status in ((1e-10, "certified"), (-1e-10, "not certified"), (1e-17, "undecided")):
        d = decide_definite(Q @ np.diag([lam, 1.0, 2.0]) @ Q.T, np.zeros((3, 3)))
        assert d.status == status and d.margin == pytest.approx(lam, abs=1e-15), lam


#: SI dimension (kg, m, s) of each factor's constant term (eq 26): the factor's lead times the
#: determinant of its block of the tangent Hessian.
CONSTANT_TERM_DIMENSIONS = {"A0": (1, 5, -2), "B0": (2, 10, -4), "C0": (2, 10, -4), "D0": (1, 2, -2)}


@pytest.mark.parametrize("preset, axis, controlled", [("paper", "u", False), ("paper", "u", True),
                                                      ("paper", "-u", True), ("itokawa", "v", True)])
def test_scaled_coefficients_are_the_si_ones_in_the_units_m_re_omega(preset, axis, controlled) -> None:
    """The coefficients whose signs are judged (non-dimensional: mass m, length R_e, time 1/omega):
    each constant term is its SI value over m^a R_e^b omega^-c for its dimension kg^a m^b s^c;
    the factors found violated are those of the SI coefficients; the scaled tangent Hessian
    (a congruence of the SI one) has the same inertia (Sylvester), its least eigenvalue the margin."""
    from asteroid_hover.core.equilibrium import find_equilibrium
    from asteroid_hover.core.params import EquilibriumChoice
    from asteroid_hover.io import config_path

    cfg = replace(load_config(config_path(preset)), equilibrium=EquilibriumChoice(axis=axis))
    model = Model(cfg.asteroid, cfg.spacecraft)
    eq = find_equilibrium(cfg, model)
    res = analyse(model, eq, cfg.shaping if controlled else None)
    m, Re, w = model.m, eq.R_e, model.omega
    for name, (a, b, c) in CONSTANT_TERM_DIMENSIONS.items():
        unit = m**a * Re**b * w ** (-c)
        assert res.coefficients_scaled[name] == pytest.approx(res.coefficients[name] / unit, rel=1e-8), name
    # A factor's block is definite iff its polynomial's signs alternate, in any congruent scaling: the
    # factors with a violated sign are the same in both (the coefficients in between may differ in
    # sign: for Itokawa on v the scaled B2, B1 are right-signed, the SI ones are not)
    si_wrong = {n[0] for n in COEFFICIENT_NAMES if np.sign(res.coefficients[n]) != REQUIRED_SIGNS[n]}
    assert {n[0] for n in res.violated} == si_wrong
    for name in COEFFICIENT_NAMES:
        assert abs(res.coefficient_margins[name]) <= 1.0 + 1e-12  # a sum over the sum of its terms' sizes
    ev = np.asarray(res.scaled_eigenvalues)
    assert np.sum(ev < 0) == np.sum(res.tangent_eigenvalues < 0) and ev.size == 12
    assert np.min(ev) == pytest.approx(res.margin, rel=1e-12)
    assert res.note == ""  # the two tests agree here


def test_one_status_from_the_two_tests() -> None:
    """A decided test wins over an undecided one (and the note says which); a disagreement is undecided."""
    from asteroid_hover.analysis.definiteness import CERTIFIED, NOT_CERTIFIED, UNDECIDED
    from asteroid_hover.analysis.energy_casimir import _combine

    assert _combine(CERTIFIED, "not applicable") == (EC_CERTIFIED, "")
    assert _combine(NOT_CERTIFIED, NOT_CERTIFIED) == (EC_NOT_CERTIFIED, "")
    assert _combine(UNDECIDED, CERTIFIED) == (
        EC_CERTIFIED, f"the coefficient test decides ({CERTIFIED}); the eigenvalue test is within numerical precision")
    assert _combine(NOT_CERTIFIED, UNDECIDED) == (
        EC_NOT_CERTIFIED,
        f"the eigenvalue test decides ({NOT_CERTIFIED}); the coefficient test is within numerical precision")
    status, note = _combine(CERTIFIED, NOT_CERTIFIED)
    assert status == EC_UNDECIDED and note == (
        f"the tests disagree: eigenvalue test {CERTIFIED}, coefficient test {NOT_CERTIFIED} "
        "(eqs 25 and 27 are equivalent: one of them is wrong here)")


def test_equilibrate_scales_an_unresolved_coordinate_by_its_error() -> None:
    """Unit diagonal where the diagonal entry exceeds its error; a diagonal entry within its error is
    scaled by that error (1e-16 here: its scaled error is 1), or left alone where the error is 0. A
    congruence by a positive diagonal: the same inertia (Sylvester)."""
    from asteroid_hover.analysis.definiteness import equilibrate

    M = np.array([[4.0, 1.0, 0.0], [1.0, 1e-20, 0.0], [0.0, 0.0, 0.0]])
    delta = np.full((3, 3), 1e-16)
    delta[2, 2] = 0.0
    Ms, ds = equilibrate(M, delta)
    s = np.array([0.5, 1e8, 1.0])
    np.testing.assert_allclose(Ms, M * np.outer(s, s), rtol=1e-15)
    np.testing.assert_allclose(ds, delta * np.outer(s, s), rtol=1e-15)
    assert ds[1, 1] == pytest.approx(1.0, rel=1e-15) and Ms[0, 0] == 1.0
    inertia = lambda A: (np.sum(np.linalg.eigvalsh(A) > 0), np.sum(np.linalg.eigvalsh(A) < 0))  # noqa: E731
    assert inertia(Ms) == inertia(M)


def test_cholesky_fails_on_a_singular_or_indefinite_matrix() -> None:
    """Positive definite only: a zero pivot (a semidefinite matrix) fails as a negative one does."""
    from asteroid_hover.analysis.definiteness import cholesky_succeeds

    assert cholesky_succeeds(np.array([[2.0, 1.0], [1.0, 2.0]]))
    assert not cholesky_succeeds(np.zeros((2, 2)))
    assert not cholesky_succeeds(np.array([[1.0, 1.0], [1.0, 1.0]]))  # eigenvalues 0 and 2
    assert not cholesky_succeeds(np.array([[1.0, 2.0], [2.0, 1.0]]))  # eigenvalues -1 and 3


def test_cholesky_agrees_with_the_eigenvalues_beyond_2x2() -> None:
    """3x3 to 6x6 symmetric matrices whose smallest eigenvalue is clearly positive or clearly
    negative (|lambda_min| > 1e-3 of the norm): Cholesky succeeds exactly for the positive
    definite ones (the oracle: LAPACK's eigenvalues); the off-diagonal updates of the later rows
    decide these, as in the 3x3 pair with the signs of one coupling flipped."""
    from asteroid_hover.analysis.definiteness import cholesky_succeeds

    c = np.array([[1.0, 0.6, 0.6], [0.6, 1.0, 0.6], [0.6, 0.6, 1.0]])   # eigenvalues 0.4, 0.4, 2.2
    assert cholesky_succeeds(c)
    c[1, 2] = c[2, 1] = -0.6                                          # det < 0: indefinite
    assert not cholesky_succeeds(c)
    rng = np.random.default_rng(29)
    decided = {True: 0, False: 0}
    for n in (3, 4, 5, 6):
        for _ in range(200):
            Q = np.linalg.qr(rng.standard_normal((n, n)))[0]
            lam = rng.uniform(-0.3, 2.0, n)
            A = (Q * lam) @ Q.T
            A = 0.5 * (A + A.T)
            lo = np.linalg.eigvalsh(A)[0]
            if abs(lo) < 1e-3 * np.abs(lam).max():
                continue
            assert cholesky_succeeds(A) is bool(lo > 0), (n, lo)
            decided[bool(lo > 0)] += 1
    assert min(decided.values()) > 50, decided


#: The certificate's JSON fields per analysis, as docs/parameters.md lists them for ``stability --json``.
DOCUMENTED_CERTIFICATE_FIELDS = ("energy_casimir", "margin", "margin_bound", "eigenvalue_test", "coefficient_test",
                                 "coefficients_scaled", "coefficient_margins", "coefficient_bounds", "undecided",
                                 "certificate_note")


def test_the_certificates_json_fields_are_the_documented_ones(results) -> None:
    """``as_dict(suffix)`` gives exactly the fields docs/parameters.md documents, each once with the suffix
    (none by default), as JSON: for the paper's uncontrolled case "not certified", for the eq 66 gains
    "energy-Casimir certified" with the margin above its bound and every coefficient's margin and bound."""
    import json

    free, shaped = results
    for result, suffix, status in ((free, "", EC_NOT_CERTIFIED), (shaped, "_controlled", EC_CERTIFIED)):
        fields = result.as_dict(suffix) if suffix else result.as_dict()
        assert sorted(fields) == sorted(f"{k}{suffix}" for k in DOCUMENTED_CERTIFICATE_FIELDS)
        back = json.loads(json.dumps(fields))
        assert back[f"energy_casimir{suffix}"] == status == result.status
        assert set(back[f"coefficients_scaled{suffix}"]) == set(COEFFICIENT_NAMES)
        assert set(back[f"coefficient_margins{suffix}"]) == set(back[f"coefficient_bounds{suffix}"]) == \
            set(COEFFICIENT_NAMES)
    certified = shaped.as_dict("_controlled")
    assert certified["margin_controlled"] > certified["margin_bound_controlled"] > 0.0
    assert certified["undecided_controlled"] == [] and certified["eigenvalue_test_controlled"] == "certified"
    assert free.as_dict()["margin"] < -free.as_dict()["margin_bound"]


# ------------------------------------------------------------------ the round-off bounds against exact values
def _setup(preset: str, axis: str):
    """A preset's config with the equilibrium on ``axis``, its model and that equilibrium."""
    from asteroid_hover.core.equilibrium import find_equilibrium
    from asteroid_hover.core.params import EquilibriumChoice
    from asteroid_hover.io import config_path

    cfg = replace(load_config(config_path(preset)), equilibrium=EquilibriumChoice(axis=axis))
    model = Model(cfg.asteroid, cfg.spacecraft)
    return cfg, model, find_equilibrium(cfg, model)


def _exact_radius(model: Model, axis: str, guess: float) -> mpmath.mpf:
    """The root of eq 16 to 40 digits: the balance's own arithmetic run in mpmath."""
    from asteroid_hover.core.equilibrium import AXIS_DIRECTIONS, radial_balance_components

    n = AXIS_DIRECTIONS[axis].tolist()
    with mpmath.workdps(40):
        return mpmath.findroot(lambda r: radial_balance_components(model, n, r), mpmath.mpf(guess))


def _equilibrium_at(model: Model, eq, R: float):
    """The relative equilibrium of eqs 14-15 built at the radius R instead of R_e (z_e, multipliers)."""
    from asteroid_hover.core.equilibrium import AXIS_DIRECTIONS, equilibrium_components, multipliers

    z = np.array(equilibrium_components(model, AXIS_DIRECTIONS[eq.axis].tolist(), R), dtype=float)
    mu, residual = multipliers(model, z)
    return replace(eq, R_e=R, z_e=z, multipliers=mu, gradient_residual=residual)


#: Equilibria the round-off bounds are checked on: the u axes, and the v axes of Eros and Kleopatra,
#: where eq 16 and the R_y R_y entry of Hess H are near-cancellations (docs/mutation.md, round thirteen).
BOUND_AXES = [("paper", "u"), ("itokawa", "v"), ("kleopatra", "u"), ("kleopatra", "v"), ("eros", "v")]


@pytest.mark.parametrize("preset, axis", BOUND_AXES)
def test_the_radius_accuracy_bounds_the_error_of_r_e(preset, axis) -> None:
    """R_e's relative accuracy against the root of eq 16 to 40 digits (mpmath): at every double within
    1200 ulps of the computed root (where the balance's residual is its rounding) the accuracy there
    covers that double's error; at a radius off by d >> u it is the error itself to first order (the
    residual over the slope), within its round-off part and O(d^2).  (The former allowance, 8 u omega^2 R
    for the residual's rounding, is exceeded on Eros's and Kleopatra's v axes.)"""
    from asteroid_hover.analysis.energy_casimir import _radius_accuracy

    _, model, eq = _setup(preset, axis)
    exact = _exact_radius(model, axis, eq.R_e)
    u = np.finfo(float).eps / 2
    for R in eq.R_e * (1.0 + 2.0 * u * np.arange(-600, 601)):
        error = float(abs(mpmath.mpf(float(R)) - exact) / exact)
        assert error <= _radius_accuracy(model, replace(eq, R_e=float(R))), R
    roundoff = _radius_accuracy(model, eq)
    assert roundoff < 1e-12
    for d in (1e-12, -1e-10, 1e-8):
        R = eq.R_e * (1.0 + d)
        error = float(abs(mpmath.mpf(R) - exact) / exact)
        assert _radius_accuracy(model, replace(eq, R_e=R)) == pytest.approx(error, rel=1e-6, abs=2 * roundoff), d


@pytest.mark.parametrize("preset, axis", BOUND_AXES)
def test_the_balance_error_bound_covers_its_rounding(preset, axis) -> None:
    """The rounding bound of eq 16's residual (the running error of its own arithmetic) against the
    residual to 40 digits (the same arithmetic in mpmath) at 201 radii within 1e-3 of R_e: it covers the
    error at each, and is not loose by more than 64 times the largest."""
    from asteroid_hover.analysis.energy_casimir import _balance_error_bound
    from asteroid_hover.core.equilibrium import AXIS_DIRECTIONS, radial_balance, radial_balance_components

    _, model, eq = _setup(preset, axis)
    n = AXIS_DIRECTIONS[axis].tolist()
    radii = eq.R_e * (1.0 + np.linspace(-1e-3, 1e-3, 201))
    ratios = []
    with mpmath.workdps(40):
        for R, f in zip(radii, radial_balance(model, axis, radii)):
            error = float(abs(mpmath.mpf(float(f)) - radial_balance_components(model, n, mpmath.mpf(float(R)))))
            ratios.append(error / _balance_error_bound(model, axis, float(R)))
    assert max(ratios) <= 1.0
    assert max(ratios) >= 1.0 / 64


@pytest.mark.parametrize("controlled", [False, True])
def test_an_error_in_r_e_moves_each_margin_within_its_bound(cfg, model, eq, controlled) -> None:
    """The same equilibrium built at R_e (1 + d), d = 1e-9 (an inaccurate root; far above round-off, far
    below any decision): its eigenvalue margin and every coefficient's margin agree with the accurate
    analysis's within the two bounds added, since each bound covers its result's error (R_e's included)."""
    shaping = Shaping.from_etas(**GAIN_SETS[1]) if controlled else None
    ref = analyse(model, eq, shaping)
    off = analyse(model, _equilibrium_at(model, eq, eq.R_e * (1.0 + 1e-9)), shaping)
    assert off.status == ref.status
    assert abs(off.margin - ref.margin) <= off.margin_bound + ref.margin_bound
    for name in COEFFICIENT_NAMES:
        moved = abs(off.coefficient_margins[name] - ref.coefficient_margins[name])
        assert 0.0 <= moved <= off.coefficient_bounds[name] + ref.coefficient_bounds[name], name


def _exact_potential_hessian(model: Model, z_e: np.ndarray) -> list[list[mpmath.mpf]]:
    """Hess V at the double z_e to ~30 digits: eq 7's gradient (its own arithmetic) in mpmath at 50
    digits, differentiated by central differences of step 1e-20 (truncation 1e-40, rounding 1e-30)."""
    x0 = [mpmath.mpf(float(v)) for v in z_e[3:15]]
    columns = []
    with mpmath.workdps(50):
        for j in range(12):
            h = mpmath.mpf(10) ** -20 * max(1, abs(x0[j]))
            up, down = (model._potential_gradient(*[x + (s * h if k == j else 0) for k, x in enumerate(x0)])
                        for s in (1, -1))
            columns.append([(a - b) / (2 * h) for a, b in zip(up, down)])
    return [[columns[j][i] for j in range(12)] for i in range(12)]


@pytest.mark.parametrize("preset, axis", BOUND_AXES)
def test_each_hessian_entry_is_within_its_rounding_allowance(preset, axis) -> None:
    """The rounding part of ``entry_accuracy``: each entry of the potential's Hessian (eqs 21-24, as
    ``potential_hessian`` computes it) is within ENTRY_ROUNDOFF u of the magnitudes of its terms of the
    exact Hessian at the same z_e (mpmath).  (|Hess V| itself is not enough: on Eros's v axis the
    R_y R_y entry, 115 times smaller than its terms, is off by 75 u of its size.)  The terms' Hessian
    (forward mode through eq 7's gradient) and ``potential_hessian`` agree within 8 u of those magnitudes."""
    from asteroid_hover.analysis.energy_casimir import ENTRY_ROUNDOFF, _magnitudes
    from asteroid_hover.analysis.rounding import Terms

    _, model, eq = _setup(preset, axis)
    u = np.finfo(float).eps / 2
    computed = model.potential_hessian(eq.z_e)
    sizes = _magnitudes(model, eq, None)[3:15, 3:15]
    exact = _exact_potential_hessian(model, eq.z_e)
    error = np.array([[float(abs(mpmath.mpf(float(computed[i, j])) - exact[i][j])) for j in range(12)]
                      for i in range(12)])
    assert np.all(error <= ENTRY_ROUNDOFF * u * sizes)
    forward = np.array([g.grad for g in model._potential_gradient(*Terms.inputs(eq.z_e[3:15]))])
    assert np.all(np.abs(forward - computed) <= 8 * u * sizes)


@pytest.mark.parametrize("preset, axis", BOUND_AXES)
def test_each_entry_moves_with_r_e_within_its_accuracy(preset, axis) -> None:
    """The claim of ``entry_accuracy``: an entry of the tangent Hessian is known to its accuracy times the
    magnitudes it sums (the terms of Hess H, sum |mu_i| |Hess C_i| and |W|, through |E|).  Built at R_e (1 + d) with
    d = 1e-9 (far above round-off), each entry of eq 43's tangent Hessian (eq 20's on the presets without
    shaping) differs from the accurate one by at most that, and the largest reaches a tenth of it.  (The
    former rule, "entries go as up to R_e^-8" with |Hess H| for the magnitudes, allowed 8 d: on Eros's v
    axis entries move by 17 d of their size, on Kleopatra's v axis the R_y R_y entry, a near-cancellation
    inside Hess H, by 95 d.)"""
    from asteroid_hover.analysis.energy_casimir import _magnitudes, entry_accuracy, tangent_basis

    cfg, model, eq = _setup(preset, axis)
    off = _equilibrium_at(model, eq, eq.R_e * (1.0 + 1e-9))
    E, E_off = tangent_basis(eq.z_e), tangent_basis(off.z_e)
    moved = np.abs(E_off.T @ hessian_F(model, off, cfg.shaping) @ E_off - E.T @ hessian_F(model, eq, cfg.shaping) @ E)
    allowed = entry_accuracy(model, off) * (np.abs(E_off).T @ _magnitudes(model, off, cfg.shaping) @ np.abs(E_off))
    assert np.all(moved <= allowed)
    assert np.max(moved / np.where(allowed > 0, allowed, np.inf)) > 0.1


@pytest.mark.parametrize("casimir", [3, 4, 5])
@pytest.mark.parametrize("kappa", [1e4, 1e8, 1e12])
def test_a_gain_along_a_casimir_gradient_changes_nothing_but_the_bounds(cfg, model, eq, casimir, kappa) -> None:
    """W + kappa g g', g the gradient of a Casimir (alpha.beta, alpha.gamma, beta.gamma) at z_e: the
    added potential kappa (C - C_e)^2 / 2 has the Hessian kappa g g', zero on the tangent space of the
    invariant manifold (eq 18: g'v = 0), so the projected Hessian, and every margin, is that of W alone.  Only the rounding of the cancellation
    grows (as kappa u, through |W| in the entries' magnitudes): each margin stays within its bound,
    and the verdict is the same or, once the rounding reaches the margin, undecided, never the other."""
    from asteroid_hover.core.dynamics import casimir_gradients

    g = casimir_gradients(eq.z_e)[3:15, casimir]
    ref = analyse(model, eq, cfg.shaping)
    res = analyse(model, eq, Shaping(np.array(cfg.shaping.W) + kappa * np.outer(g, g)))
    assert res.status in (ref.status, EC_UNDECIDED)
    assert abs(res.margin - ref.margin) <= res.margin_bound + ref.margin_bound
    for name in COEFFICIENT_NAMES:
        moved = abs(res.coefficient_margins[name] - ref.coefficient_margins[name])
        assert moved <= res.coefficient_bounds[name] + ref.coefficient_bounds[name], name


def _coupled_rx_ry(cfg: Config, model: Model, eq, offset: float, coupling: float) -> Shaping:
    """The A0-boundary gains at ``offset`` (:func:`_boundary_shaping`), R_y's stiffness raised by 1e4 in the
    units m omega^2, and an R_x-R_y gain of ``coupling`` times sqrt(|M_xx M_yy|) of the scaled tangent
    Hessian (the pair's scale, about 460 here, so that 1e-12 of it is not 1e-12 over it)."""
    from asteroid_hover.analysis.energy_casimir import TANGENT_NAMES, tangent_basis, units

    W = np.array(_boundary_shaping(cfg, model, eq, offset).W)
    u, energy = units(model, eq)
    W[10, 10] += 1e4 * energy / eq.R_e**2
    E = tangent_basis(eq.z_e)
    Mn = (E.T @ hessian_F(model, eq, Shaping(W)) @ E) * u[:, None] * u[None, :] / energy
    i, j = TANGENT_NAMES.index("R_x"), TANGENT_NAMES.index("R_y")
    assert np.sqrt(abs(Mn[i, i] * Mn[j, j])) > 100.0
    W[9, 10] = W[10, 9] = coupling * np.sqrt(abs(Mn[i, i] * Mn[j, j])) * energy / eq.R_e**2
    return Shaping(W)


@pytest.mark.parametrize("coupling, factored", [(0.9e-12, True), (1.1e-12, False)])
def test_the_factorisation_neglects_couplings_below_1e_12_of_their_pairs_scale(cfg, model, eq, coupling,
                                                                               factored) -> None:
    """The decoupling rule (DECOUPLING_RTOL): an off-block entry below 1e-12 of sqrt(|M_ii M_jj|) of the
    scaled tangent Hessian (far above its round-off) is neglected by the factorisation, one above is not."""
    res = analyse(model, eq, _coupled_rx_ry(cfg, model, eq, 1e-13, coupling))
    assert (res.coefficients is not None) == factored
    assert res.coefficient_test == ("undecided" if factored else "not applicable")


def test_a_neglected_coupling_leaves_the_coefficients_undecided_and_the_eigenvalues_decide(cfg, model, eq) -> None:
    """A0 2e-12 of its scale inside eq 61's region, and an R_x-R_y coupling (block A to block B) of 0.9e-12
    of its pair's scale, neglected by the factorisation: the factored A0 is then known only to within the
    coupling (its bound 4.5e-11), so the coefficient test is undecided and calls nothing violated, while the
    whole matrix, positive definite (its least eigenvalue, mpmath, 2.1e-12: 19 times its bound), is certified
    by the eigenvalue test; the combined verdict is that test's, and the note says so."""
    from asteroid_hover.analysis.definiteness import equilibrate
    from asteroid_hover.analysis.energy_casimir import tangent_basis, units

    shaping = _coupled_rx_ry(cfg, model, eq, 2e-13, 0.9e-12)
    res = analyse(model, eq, shaping)
    E, (u, energy) = tangent_basis(eq.z_e), units(model, eq)
    M = E.T @ hessian_F(model, eq, shaping) @ E
    scaled, _ = equilibrate(M * u[:, None] * u[None, :] / energy, np.zeros((12, 12)))
    with mpmath.workdps(40):
        least = float(min(mpmath.eigsy(mpmath.matrix(scaled.tolist()), eigvals_only=True)))
    assert least > 10 * res.margin_bound and res.margin == pytest.approx(least, rel=1e-9)
    assert res.coefficients is not None and res.violated == [] and res.undecided == ["A0"]
    assert (res.eigenvalue_test, res.coefficient_test, res.status) == ("certified", "undecided", EC_CERTIFIED)
    assert res.note == ("the eigenvalue test decides (certified); "
                        "the coefficient test is within numerical precision")
