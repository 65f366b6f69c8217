"""H and the Casimirs are conserved by the uncontrolled flow (eqs 5, 8), integrated tightly."""

import numpy as np

from asteroid_hover.core.components import STATE_SCALE
from asteroid_hover.core.dynamics import Model, casimir_residual
from asteroid_hover.core.equilibrium import find_equilibrium
from asteroid_hover.core.integrator import DOP853
from asteroid_hover.core.params import load_config
from asteroid_hover.core.scenarios import initial_state


def test_uncontrolled_conserves_H_and_casimirs_over_one_rotation():
    cfg = load_config("models/paper.toml")
    model = Model(cfg.asteroid, cfg.spacecraft)
    eq = find_equilibrium(cfg, model)
    z0 = initial_state(cfg, eq)
    rtol = 1e-12
    ode = DOP853(lambda t, y: model.rhs_list(y.tolist(), [0.0] * 6), rtol=rtol, atol=rtol * STATE_SCALE)
    period = 2.0 * np.pi / cfg.asteroid.omega  # one asteroid rotation, ~21,600 s
    z = z0
    H0 = model.hamiltonian(z0)
    drift_H, drift_C = 0.0, 0.0
    for t0, t1 in zip(np.linspace(0, period, 101)[:-1], np.linspace(0, period, 101)[1:]):
        z = ode.integrate(t0, z, t1)
        drift_H = max(drift_H, abs(model.hamiltonian(z) - H0))
        drift_C = max(drift_C, casimir_residual(z))
    # The motion leaves the (unstable) equilibrium by kilometres, yet H is conserved to
    # ~5e-14 of its size (|H| ~ 740 J) and the Casimirs to ~2e-14 (observed): the bounds
    # leave room for platform round-off and stay far below any physical drift.
    assert np.linalg.norm(z[12:15] - eq.z_e[12:15]) > 100.0
    assert drift_H < 1e-8 * abs(H0)
    assert drift_C < 1e-12
