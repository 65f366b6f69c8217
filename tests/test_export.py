"""The exported linear models: they reproduce the analysis, and the margins mean what they say."""

from __future__ import annotations

import json

import control as ct
import numpy as np
import pytest
import scipy.io

from asteroid_hover.analysis.export import (INPUT_UNITS, STATE_UNITS, closed_loop_ss, input_margins,
                                            loop_transfer, model_arrays, plant_ss, write_mat, write_npz)
from asteroid_hover.analysis.linear import CASES, STATE_SCALE
from asteroid_hover.cli.main import main

from conftest import PAPER


def _eigs(A, scale):
    return np.linalg.eigvals(A * scale[None, :] / scale[:, None])


def _match(a, b):
    """Largest distance from an eigenvalue of a to its nearest in b, relative to the spectral radius."""
    a, b = np.asarray(a), np.asarray(b)
    return max(np.min(np.abs(b - x)) for x in a) / np.max(np.abs(b))


def test_cli_export_reproduces_linear_json(tmp_path, capsys):
    """`linear --json --export`: the matrices in both files give the JSON's eigenvalues to 1e-12.

    The JSON's eigenvalues are computed from the same matrices (scaled), so agreement is
    to round-off; 1e-12 of the spectral radius allows the scaling's rounding.
    """
    assert main(["linear", "--config", str(PAPER), "--json", "--export", str(tmp_path)]) == 0
    summary = json.loads(capsys.readouterr().out)
    npz = np.load(tmp_path / "linear_model.npz")
    mat = scipy.io.loadmat(tmp_path / "linear_model.mat")
    for case in CASES:
        ref = np.array([complex(re, im) for re, im in summary[case]["eigenvalues_full"]])
        for store in (npz, mat):
            A = np.asarray(store[f"{case}_A"])
            assert _match(_eigs(A, STATE_SCALE), ref) < 1e-12, case
            # the closed loop is the plant with the gain: A_cl = A + B K
            assert np.allclose(A, store["plant_A"] + store["plant_B"] @ store[f"{case}_K"], rtol=0, atol=1e-15 *
                               np.abs(A).max())
    assert [str(np.ravel(s)[0]) for s in np.ravel(mat["state_units"])] == list(STATE_UNITS)  # a cell array
    assert list(npz["input_units"]) == list(INPUT_UNITS)


def test_state_space_objects(la):
    """The python-control systems carry the names, and plant + gain closes to the case's loop."""
    P = plant_ss(la)
    assert P.state_labels[12] == "R_x" and P.input_labels[3] == "F_x"
    arrays = model_arrays(la)
    cl = closed_loop_ss(la, "damping")
    assert np.allclose(cl.A, P.A + P.B @ arrays["damping_K"], rtol=0, atol=1e-15 * np.abs(cl.A).max())


def test_margins_only_for_asymptotically_stable_loops(la):
    """Shaping (and the paper's law, linearly the same) is marginal: no margin, and the reason says so."""
    for case in ("uncontrolled", "shaping", "full"):
        m = input_margins(la, case)
        assert not m["applies"] and la.case(case).linear_verdict in m["reason"]
    assert input_margins(la, "damping")["applies"]


def test_disk_margin_formula_matches_python_control(la):
    """On a SISO loop (one channel, the others open) our balanced disk margin equals control.disk_margins'."""
    L = loop_transfer(la, "damping")
    siso = ct.ss(L.A, L.B[:, [1]], L.C[[1], :], L.D[[1]][:, [1]])
    omega = np.logspace(-7, 0, 600)
    ref, _, ref_pm = ct.disk_margins(siso, omega, skew=0.0)
    l = np.asarray(siso(1j * omega)).ravel()
    ours = 1.0 / np.max(np.abs(1.0 / (1.0 + l) - 0.5))
    assert ours == pytest.approx(float(ref), rel=1e-9)


def test_gain_within_disk_margin_keeps_the_loop_stable(la):
    """A disk margin guarantees stability for every gain inside its range: scale one channel at 99 % of it."""
    m = input_margins(la, "damping")["loop_at_a_time"]
    c = la.case("damping")
    for i, (name, row) in enumerate(m.items()):
        lo, hi = row["gain_margin"]
        for g in (1.01 * lo, 0.99 * min(hi, 1e6)):
            K = c.K_reduced.copy()
            K[i] *= g
            assert np.max(np.linalg.eigvals(la.Ar + la.Br @ K).real) < 0, (name, g)


def test_writers_are_atomic_and_complete(la, tmp_path):
    assert set(np.load(write_npz(la, tmp_path / "m.npz")).files) == set(model_arrays(la))
    assert "reduced_V" in scipy.io.loadmat(write_mat(la, tmp_path / "m.mat"))
    assert not list(tmp_path.glob(".*.tmp"))
