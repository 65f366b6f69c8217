"""The layout of the generated C's data arrays, without sympy.

The generated functions read their constants and data from flat C arrays: the model
constants ``k`` (eq 9's coefficients, from :func:`asteroid_hover.core.dynamics.model_constants`),
the model parameters ``p`` they are worked out from, the controller's data ``g`` and the
sensors' data ``s``.  Their names and offsets are needed both by the generator
(:mod:`.symbolic`) and by what reads the generated files at run time
(:mod:`asteroid_hover.fmu.structure`, the FMUs' ModelStructure), which must not need sympy:
a plain ``pip install`` builds the FMUs without it.
"""

from __future__ import annotations

from typing import Sequence

from ..core import dynamics, params, sensing

__all__ = ["layout", "MODEL_CONSTANTS", "MODEL_PARAMETERS", "CONTROLLER_DATA", "SENSOR_DATA"]


def layout(blocks: Sequence[tuple[str, int]]) -> dict[str, tuple[int, int]]:
    """Consecutive blocks of a flat array: ``[(name, size), ...]`` -> ``{name: (offset, size)}``."""
    out, at = {}, 0
    for name, size in blocks:
        out[name] = (at, size)
        at += size
    return out


#: Names of the model constants (the C array ``k``), in the order of dynamics.model_constants.
MODEL_CONSTANTS = tuple(dynamics.model_constants(*range(9)))
#: The model parameters dynamics.model_constants takes (the C array ``p`` of ah_model_constants).
MODEL_PARAMETERS = ("mu", "c20", "c22", "radius", "omega", "mass", "Ixx", "Iyy", "Izz")

#: The controller's data (the C array ``g``): name -> (offset, size).  ``eta`` holds the
#: diagonal gains eta_k of params.LOOP_GAIN_INDICES; ``F_e`` is F_C(z_e); ``rest_rates`` are eq 9's
#: Pi and P rates at z_e with u = 0 (round-off; the robust law's feedforward subtracts them).
CONTROLLER_DATA = layout([
    ("z_e", 18), ("R_e", 1), ("mu", 6), ("eta", len(params.LOOP_GAIN_INDICES)), ("eta13_base", 1),
    ("eta13_growth", 1), ("eta13_time", 1), ("epsilon", 1), ("damping_w", 3), ("damping_v", 3),
    ("max_torque", 1), ("max_force", 1), ("F_e", 1),
    ("robust_damping_w", 3), ("robust_damping_v", 3), ("observer_l1", 1), ("observer_l2", 1), ("dob_torque", 1),
    ("dob_force", 1), ("rest_rates", 6),
])

#: The layout of the sensor data (the C array ``s`` of ah_sensed_state): name -> (offset, size).
SENSOR_DATA = layout(sensing.SENSOR_DATA)
