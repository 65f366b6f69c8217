"""The DOP853 tableau is Hairer's (checked against scipy's copy of it)."""

import numpy as np
import pytest

from asteroid_hover.core import dop853_tableau as ours


def test_tableau_is_scipys():
    theirs = pytest.importorskip("scipy.integrate._ivp.dop853_coefficients")
    n = theirs.N_STAGES
    assert ours.N_STAGES == n
    for name, ref in (("A", theirs.A[:n, :n]), ("B", theirs.B), ("C", theirs.C[:n]),
                      ("E3", theirs.E3), ("E5", theirs.E5)):
        assert np.array_equal(getattr(ours, name), ref), name


def test_tableau_is_consistent():
    """Row sums of A are the nodes; the weights sum to one; the error estimators to zero."""
    assert np.allclose(ours.A.sum(axis=1), ours.C, atol=1e-14)
    assert ours.B.sum() == pytest.approx(1.0, abs=1e-14)
    assert ours.E5.sum() == pytest.approx(0.0, abs=1e-14)
    assert ours.E3.sum() == pytest.approx(0.0, abs=1e-14)
