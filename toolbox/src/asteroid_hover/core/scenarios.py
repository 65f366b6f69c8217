"""Scenarios (which controller, horizon, sampling) and the initial state (eq 67).

A scenario is read from the config table ``[scenario.NAME]``; the four standard
ones have built-in defaults so that every parameter file can run them:

========== ======================================= ========
name       controller                              t_end
========== ======================================= ========
uncontrolled  none (the natural dynamics)          3e4 s
shaping       potential shaping (eqs 41-42, 66)    2e5 s
full          shaping + the paper's law (eqs 68-72) 2e5 s
damping       shaping + linear damping             2e5 s
========== ======================================= ========
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Sequence

import numpy as np

from .dynamics import _cross
from .equilibrium import Equilibrium
from .ops import NUMERIC
from .params import DISSIPATION_LAWS, Config, ParameterError

__all__ = ["Scenario", "STANDARD_SCENARIOS", "get_scenario", "initial_state", "initial_components", "DEFAULT_RTOL"]

#: Relative tolerance of the plant integrator in the reference scenario runs (in-process
#: and through the FMUs): the Casimir drift stays at round-off.
DEFAULT_RTOL = 1e-11

#: Coupling schemes of the co-simulation master (:func:`asteroid_hover.coupling.run_coupled`).
COUPLINGS = ("zoh-gauss-seidel", "zoh-jacobi", "predictor-corrector")


@dataclass(frozen=True)
class Scenario:
    """One closed-loop experiment.

    Attributes
    ----------
    name : str
    shaping : bool
        Apply potential shaping (False: the uncontrolled system).
    law : {"none", "paper", "damping"}
        Energy dissipation law added to shaping.
    t_end : float
        Horizon [s].
    output_step : float
        Spacing of the recorded samples [s].
    sample_step : float or None
        Controller sampling / communication step [s]; None integrates the
        closed loop in continuous time.
    coupling : str
        How a sampled controller is coupled (see :mod:`asteroid_hover.coupling`).
    cosim_step : float
        Default communication step of a co-simulation [s] (when ``sample_step`` is
        None).  The undamped shaping loop needs 0.5 s for the predictor-corrector to
        keep F_C within 1e-3 over 2e5 s (1.5e-3 at 1 s, from its h^3 numerical damping).
    """

    name: str
    shaping: bool = True
    law: str = "none"
    t_end: float = 2e5
    output_step: float = 20.0
    sample_step: float | None = None
    coupling: str = "predictor-corrector"
    cosim_step: float = 1.0

    @property
    def communication_step(self) -> float:
        """The co-simulation step [s]: ``sample_step`` if set, else ``cosim_step``."""
        return float(self.sample_step or self.cosim_step)

    def __post_init__(self) -> None:
        key = f"scenario.{self.name}"
        if self.law not in DISSIPATION_LAWS:
            raise ParameterError(f"{key}.law: must be one of {DISSIPATION_LAWS}, got {self.law!r}")
        if self.coupling not in COUPLINGS:
            raise ParameterError(f"{key}.coupling: must be one of {COUPLINGS}, got {self.coupling!r}")
        for attr in ("t_end", "output_step", "cosim_step"):
            value = getattr(self, attr)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ParameterError(f"{key}.{attr}: must be a finite number > 0, got {value!r}")
        if self.sample_step is not None and not (np.isfinite(self.sample_step) and self.sample_step > 0):
            raise ParameterError(f"{key}.sample_step: must be > 0, got {self.sample_step!r}")
        if not self.shaping and self.law != "none":
            raise ParameterError(f"{key}.law: dissipation needs shaping = true (F_C is defined by it)")


STANDARD_SCENARIOS = {
    "uncontrolled": Scenario("uncontrolled", shaping=False, law="none", t_end=3e4, output_step=20.0),
    "shaping": Scenario("shaping", law="none", cosim_step=0.5),
    "full": Scenario("full", law="paper"),
    "damping": Scenario("damping", law="damping"),
}


def get_scenario(config: Config, name: str, **overrides: Any) -> Scenario:
    """The scenario ``name``: built-in defaults, then ``[scenario.NAME]``, then ``overrides``.

    Overrides whose value is None are ignored (so CLI options can be passed as they are).
    """
    table = dict(config.scenarios.get(name, {}))
    if name not in STANDARD_SCENARIOS and not table:
        known = sorted(set(STANDARD_SCENARIOS) | set(config.scenarios))
        raise ParameterError(f"scenario: unknown scenario {name!r} (known: {', '.join(known)})")
    allowed = {f.name for f in fields(Scenario)} - {"name"}
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ParameterError(f"scenario.{name}.{unknown[0]}: unknown key (allowed: {', '.join(sorted(allowed))})")
    base = STANDARD_SCENARIOS.get(name, Scenario(name))
    values = {f.name: getattr(base, f.name) for f in fields(Scenario)}
    values.update(table)
    values.update({k: v for k, v in overrides.items() if v is not None})
    return Scenario(**values)


def initial_state(config: Config, eq: Equilibrium) -> np.ndarray:
    """Initial state z0 from ``[initial]``: offsets from z_e (eq 67) or an explicit state.

    alpha0, beta0, gamma0 are the equilibrium triad rotated by ``rotation_deg``
    (a rotation vector); R0 = R_e + R_e * position_offset; Pi0 and P0 are the
    equilibrium momenta times ``rate_scale`` (Omega_e / omega_T).
    """
    ic = config.initial
    if ic.state is not None:
        return np.array(ic.state, dtype=float)
    return np.array(initial_components(eq.z_e.tolist(), eq.R_e, ic.rotation_deg, ic.position_offset,
                                       ic.rate_scale), dtype=float)


def initial_components(z_e: Sequence[Any], R_e: Any, rotation_deg: Sequence[Any], position_offset: Sequence[Any],
                       rate_scale: Any, ops: Any = NUMERIC) -> tuple[Any, ...]:
    """:func:`initial_state` from offsets, as 18 components (floats or symbols).

    The rotation by the vector r = rotation_deg (in degrees) is Rodrigues' formula
    v' = v cos(theta) + (k x v) sin(theta) + k (k.v)(1 - cos(theta)), k = r/theta.
    """
    r = [x * (math.pi / 180.0) for x in rotation_deg]
    theta = ops.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    k = [ops.div_or_zero(x, theta) for x in r]
    c, s = ops.cos(theta), ops.sin(theta)
    z = list(z_e)
    for i in (3, 6, 9):
        v = z_e[i:i + 3]
        kv = _cross(*k, *v)
        kd = k[0] * v[0] + k[1] * v[1] + k[2] * v[2]
        z[i:i + 3] = [v[j] * c + kv[j] * s + k[j] * kd * (1.0 - c) for j in range(3)]
    z[12:15] = [z_e[12 + j] + R_e * position_offset[j] for j in range(3)]
    z[0:3] = [rate_scale * x for x in z_e[0:3]]
    z[15:18] = [rate_scale * x for x in z_e[15:18]]
    return tuple(z)
