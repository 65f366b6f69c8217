"""The FMUs' units and declared types, and the declared type of each config unit.

One table of each, used by the FMU builder (:mod:`asteroid_hover.fmu.build` writes the
``UnitDefinitions`` and ``TypeDefinitions`` of the types in use) and by the pythonfmu slaves at
run time inside the FMU's bundle (which holds only this core package): each variable names one of
:data:`TYPES` as its ``declaredType``; a force's parameter takes the type of its config unit in
:data:`.params.ENVIRONMENT_FIELDS` (:data:`ENVIRONMENT_TYPES`).
"""

from __future__ import annotations

__all__ = ["UNITS", "TYPES", "ENVIRONMENT_TYPES"]

#: Units: name -> (SI base-unit exponents, factor to the base unit, display units
#: {name: factor}).  Only the units the variables use are written to an FMU.
UNITS: dict[str, tuple[dict[str, int], float, dict[str, float]]] = {
    "1": ({}, 1.0, {}),
    "m": ({"m": 1}, 1.0, {"km": 1e-3}),
    "1/m": ({"m": -1}, 1.0, {}),
    "m2": ({"m": 2}, 1.0, {}),
    "au": ({"m": 1}, 149597870700.0, {}),
    "W/m2": ({"kg": 1, "s": -3}, 1.0, {}),
    "m3/s2": ({"m": 3, "s": -2}, 1.0, {"km3/s2": 1e-9}),
    "s": ({"s": 1}, 1.0, {"h": 1.0 / 3600.0}),
    "kg": ({"kg": 1}, 1.0, {}),
    "rad": ({"rad": 1}, 1.0, {"deg": 57.29577951308232}),
    "deg": ({"rad": 1}, 0.017453292519943295, {}),
    "rad/s": ({"rad": 1, "s": -1}, 1.0, {"deg/s": 57.29577951308232}),
    "m/s": ({"m": 1, "s": -1}, 1.0, {}),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0, {}),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, 1.0, {}),
    "J": ({"kg": 1, "m": 2, "s": -2}, 1.0, {}),
    "N/m": ({"kg": 1, "s": -2}, 1.0, {}),
    "kg.m2": ({"kg": 1, "m": 2}, 1.0, {}),
    "kg.m/s": ({"kg": 1, "m": 1, "s": -1}, 1.0, {}),
    "N.m.s": ({"kg": 1, "m": 2, "s": -1}, 1.0, {}),
    "N.s/m": ({"kg": 1, "s": -1}, 1.0, {}),
    "1/s": ({"s": -1}, 1.0, {}),
    "1/s2": ({"s": -2}, 1.0, {}),
}

#: Real types: name -> attributes of ``<SimpleType><Real .../>`` (quantity, unit,
#: displayUnit, nominal).  The slaves reference them by ``declaredType``.
TYPES: dict[str, dict[str, str]] = {
    "AngularMomentum": {"quantity": "AngularMomentum", "unit": "N.m.s", "nominal": "100"},
    "DirectionCosine": {"quantity": "DirectionCosine", "unit": "1", "nominal": "1"},
    "Position": {"quantity": "Length", "unit": "m", "nominal": "1000"},
    "Length": {"quantity": "Length", "unit": "m"},
    "Momentum": {"quantity": "Momentum", "unit": "kg.m/s", "nominal": "1000"},
    "AngularVelocity": {"quantity": "AngularVelocity", "unit": "rad/s", "displayUnit": "deg/s"},
    "Velocity": {"quantity": "Velocity", "unit": "m/s"},
    "Angle": {"quantity": "Angle", "unit": "rad", "displayUnit": "deg"},
    "AngleDeg": {"quantity": "Angle", "unit": "deg"},
    "Energy": {"quantity": "Energy", "unit": "J"},
    "Torque": {"quantity": "Torque", "unit": "N.m"},
    "Force": {"quantity": "Force", "unit": "N"},
    "Mass": {"quantity": "Mass", "unit": "kg"},
    "MomentOfInertia": {"quantity": "MomentOfInertia", "unit": "kg.m2"},
    "GravitationalParameter": {"quantity": "GravitationalParameter", "unit": "m3/s2"},
    "Time": {"quantity": "Time", "unit": "s"},
    "Dimensionless": {"unit": "1"},
    "DistanceAU": {"quantity": "Length", "unit": "au"},
    "Area": {"quantity": "Area", "unit": "m2"},
    "Irradiance": {"quantity": "Irradiance", "unit": "W/m2"},
    "AngularStiffness": {"quantity": "AngularStiffness", "unit": "N.m"},
    "LinearStiffness": {"quantity": "TranslationalSpringConstant", "unit": "N/m"},
    "AngularDamping": {"quantity": "RotationalDampingConstant", "unit": "N.m.s"},
    "LinearDamping": {"quantity": "TranslationalDampingConstant", "unit": "N.s/m"},
    "EnergyGain": {"unit": "1"},
    "ObserverRate": {"unit": "1/s"},
    "ObserverRate2": {"unit": "1/s2"},
}

#: The declared type (one of :data:`TYPES`) of each unit of :data:`.params.ENVIRONMENT_FIELDS`.
ENVIRONMENT_TYPES = {"-": "Dimensionless", "AU": "DistanceAU", "deg": "AngleDeg", "m^2": "Area", "m": "Length",
                     "W/m^2": "Irradiance"}
