"""The paper's dissipation (eqs 68-69) sticks like Coulomb friction (docs/gravity.md).

In the homogeneous ellipsoid the full law comes to rest ~5 m and ~8 deg from the continued z_e.
This checks the explanation at that point, from the model alone: the loop is at rest, the
dissipation balances the static torque and force of plant plus shaping, and both are below
the friction's bound |eta13(t)| (F_C - F_C(z_e)) (the magnitude eqs 68-69 may apply).
"""
from __future__ import annotations

import numpy as np

from asteroid_hover.core.params import load_config
from asteroid_hover.core.setup import Setup
from asteroid_hover.io import PAPER_CONFIG
from asteroid_hover.sim.simulate import simulate


def test_paper_law_rests_where_static_forces_are_below_the_friction_bound() -> None:
    cfg = load_config(PAPER_CONFIG)
    setup = Setup.from_config(cfg.with_(gravity=cfg.gravity.with_model("ellipsoid")))
    res = simulate(setup, "full", t_end=12000.0, engine="compiled")
    assert res.status == "ok"
    ctl, t = res.controller, float(res.t[-1])
    m, c = ctl.model, list(np.asarray(res.z)[-1])
    # At rest, away from z_e: the relative rates are ~0 (the regularisation scales e_w, e_v
    # bound them), the position error is metres.
    d = ctl.dissipation
    assert np.linalg.norm(m._relative_angular_velocity(*c)) < d.epsilon * m.omega
    assert np.linalg.norm(m._relative_velocity(*c)) < d.epsilon * m.omega * float(setup.equilibrium.R_e)
    assert res.position_error[-1] > 1.0 and res.attitude_error_deg[-1] > 1.0
    assert res.energy_error[-1] > 0.0
    shaping = np.array(ctl.shaping_components(c))
    static = np.array(m._eq9(*c, *shaping))                            # plant + shaping only
    static_T, static_F = np.linalg.norm(static[0:3]), np.linalg.norm(static[15:18])
    dis = np.array(ctl.dissipation_components(t, c))
    # The dissipation balances what would move the loop (eq 9's Pi and P rates are linear in u) ...
    whole = np.array(m._eq9(*c, *(shaping + dis)))
    assert np.linalg.norm(whole[0:3]) < 1e-3 * static_T
    assert np.linalg.norm(whole[15:18]) < 1e-3 * static_F
    # ... and it can: the static torque and force are inside the friction's bound.
    bound = abs(ctl.eta13(t) * ctl.energy_error_components(c))
    assert max(static_T, static_F) < bound
