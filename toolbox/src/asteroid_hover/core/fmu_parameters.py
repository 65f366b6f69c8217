"""The FMU parameters of the plant and the controller, and their mapping to a config.

One place maps each way between a :class:`~.params.Config` and the parameter
values of the two FMUs (the pythonfmu slaves and the native FMUs share the names):

* :func:`plant_values` and :func:`controller_values`: a worked-out setup to the
  start values a host sets (the co-simulation master, the SSP writer, the slaves'
  own defaults);
* :func:`body_config` and :func:`controller_config`: parameter values back to a
  config (what the slaves build their component from).

Examples
--------
>>> from asteroid_hover.core.setup import Setup
>>> from asteroid_hover.io import PAPER_CONFIG
>>> setup = Setup.load(PAPER_CONFIG)
>>> values = plant_values(setup)
>>> body_config(values).asteroid == setup.config.asteroid
True
>>> controller_values(setup.config, "paper")["law"]
1
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from .controllers import LAW_CODES
from .dynamics import STATE_NAMES, casimir_residual
from .equilibrium import Equilibrium, multipliers
from .gravity.field import GravityField
from .gravity.mutual import FieldModel
from .environment.build import shadow_axes
from .environment.ephemeris import AU, Ephemeris
from .params import (AXES, ENVIRONMENT_FIELDS, GRAVITY_MODELS, LOOP_GAIN_INDICES, PAPER_GAINS, RULES, SUN_ORBITS,
                     SUN_SOURCES, Asteroid, Config, Dissipation, EquilibriumChoice, ParameterError, RadiationPressure,
                     Shadow, Shaping, Spacecraft, Sun, Tide)
from .scenarios import CASIMIR_TOLERANCE, initial_state
from .setup import Setup

__all__ = ["INITIAL_STATE_NAMES", "REFERENCE_STATE_NAMES", "GAIN_PARAMETERS", "LAWS", "PLANT_RULES", "CONTROLLER_RULES",
           "ENVIRONMENT_NAMES", "SHADOW_AXES_NAMES", "SUN_INPUT_NAMES", "check_value",
           "check_parameters", "body_values", "reference_values", "environment_values", "environment_sections",
           "sun_input_start", "plant_values", "field_setup", "controller_values", "body_config", "controller_config"]

#: Plant parameter names of the explicit initial state, in state order (``Pi0[1]`` ... ``P0[3]``).
INITIAL_STATE_NAMES = tuple(n.replace("[", "0[") for n in STATE_NAMES)
#: Plant parameter names of the reference equilibrium z_e in a truth field, in state order
#: (``Pi_e[1]`` ... ``P_e[3]``): the Python continuation's (:func:`.equilibrium.find_equilibrium`).
REFERENCE_STATE_NAMES = tuple(n.replace("[", "_e[") for n in STATE_NAMES)
#: Plant parameter names of the forces' config keys (:data:`.params.ENVIRONMENT_FIELDS`: the same names,
#: a vector's entries ``key[1]`` ...), in the table's order.
ENVIRONMENT_NAMES = tuple(f if n == 1 else f"{f}[{i + 1}]" for f, n, _, _ in ENVIRONMENT_FIELDS for i in range(n))
#: Plant parameter names of the semi-axes of the ellipsoid casting ``[shadow]`` (no config key: the build's
#: :func:`.environment.build.shadow_axes`, the ``[gravity]`` ellipsoid or the sphere of ``asteroid.body_radius``).
SHADOW_AXES_NAMES = tuple(f"shadow.semi_axes_m[{i}]" for i in (1, 2, 3))
#: Plant input names of the Sun with ``sun.source`` = 1 (input): its unit vector in the asteroid frame and its
#: distance [m] (what :meth:`.environment.plant.ForcedModel.rhs_given_sun` takes).
SUN_INPUT_NAMES = ("sun_direction[1]", "sun_direction[2]", "sun_direction[3]", "sun_distance")


def _gain_parameter(k: int) -> tuple[str, str]:
    """The declared type and description of the controller FMU's gain eta_k (eqs 45-48): W's diagonal entry
    k on the coordinate (alpha, beta, gamma, R)_i, k = 3 (block) + i."""
    block, i = divmod(k - 1, 3)
    w, symbol, kind, eqs = (("W_aa", "alpha", "attitude", "eqs 45-46"), ("W_bb", "beta", "attitude", "eqs 45-46"),
                            ("W_gg", "gamma", "attitude", "eqs 45-46"), ("W_RR", "R", "position", "eqs 45, 47"))[block]
    start = ("the paper's value (eq 66) by default" if k in PAPER_GAINS else
             "0 by default (the paper's); a roll gain, which separates the 180 deg roll about R_e "
             "(analysis.gains.roll_separating_gains, docs/control_laws.md 6.7)")
    return (("AngularStiffness" if block < 3 else "LinearStiffness"),
            f"potential-shaping gain {w}({i + 1},{i + 1}): {kind} gain on delta {symbol}_{i + 1} ({eqs}); {start}")


#: The controller FMU's shaping gains (params.LOOP_GAIN_INDICES: eq 48's six, then the roll gains eta5, eta9),
#: parameter name -> (declared type, description); their range is ``shaping.W``'s (:data:`CONTROLLER_RULES`).
GAIN_PARAMETERS = {f"eta{k}": _gain_parameter(k) for k in LOOP_GAIN_INDICES}
#: Controller ``law`` parameter: code -> dissipation law name.
LAWS = {code: law for law, code in LAW_CODES.items()}
#: The [dissipation] gains that are 3-vectors (FMU parameters ``NAME[1]`` ... ``NAME[3]``) and the
#: robust law's scalar gains.
_VECTORS = ("damping_w", "damping_v", "robust_damping_w", "robust_damping_v")
_ROBUST_SCALARS = ("observer_l1", "observer_l2", "dob_torque", "dob_force")


#: One entry of the FMU rule tables: (parameter, name in the message, key of params.RULES).
FmuRule = tuple[str, str, str]


def _config_rules(prefix: str, names: tuple[str, ...]) -> tuple[FmuRule, ...]:
    return tuple((n, f"{prefix}.{n}", f"{prefix}.{n}") for n in names)


def _vector_rules(parameter: str, field: str) -> tuple[FmuRule, ...]:
    return tuple((f"{parameter}[{i}]", f"{field}[{i}]", field) for i in (1, 2, 3))


def _environment_rules() -> tuple[FmuRule, ...]:
    """The rules of the forces' parameters (:data:`ENVIRONMENT_NAMES`, :data:`SHADOW_AXES_NAMES`): a key's own
    rule, else the FMU rule ``fmu.<section>_<key>`` (``sun.source``); the switches have none (Booleans)."""
    out = []
    for field, n, _, _ in ENVIRONMENT_FIELDS:
        rule = field if field in RULES else f"fmu.{field.replace('.', '_')}"
        if rule in RULES:
            out += [(field, field, rule)] if n == 1 else _vector_rules(field, field)
    return (*out, *((name, name, "fmu.shadow_semi_axes") for name in SHADOW_AXES_NAMES))


_BODY_RULES = (("axis", "axis", "fmu.axis"),) + _config_rules("asteroid", ("mu", "radius", "omega", "c20", "c22")) + (
    ("mass", "spacecraft.mass", "spacecraft.mass"),
    *((f"I{a}", f"spacecraft.inertia[{i + 1}]", "spacecraft.inertia") for i, a in enumerate(("xx", "yy", "zz"))))

#: The range checks of the plant FMU's parameters, in order: (parameter, name in the
#: message, key of :data:`params.RULES <.params.RULES>`).  Both kinds of FMU check this list
#: first (the pythonfmu slaves in Python, the native FMUs in C generated from it), every
#: value also having to be finite; the checks that relate several values (the inertia's
#: triangle inequality, the equilibrium's existence, the explicit state on the Casimir
#: manifold) follow.  The ``initial.state`` rules apply only when use_offsets is false.
PLANT_RULES: tuple[FmuRule, ...] = (
    *((n, n, "initial.state") for n in INITIAL_STATE_NAMES),
    *_vector_rules("rotation_deg", "initial.rotation_deg"),
    *_vector_rules("position_offset", "initial.position_offset"),
    ("rate_scale", "initial.rate_scale", "initial.rate_scale"),
    *_BODY_RULES,
    ("rtol", "rtol", "fmu.rtol"), ("max_step", "max_step", "fmu.max_step"), ("min_step", "min_step", "fmu.min_step"),
    ("gravity_model", "gravity_model", "fmu.gravity_model"),
    *((n, n, "fmu.reference_state") for n in REFERENCE_STATE_NAMES),
    *_environment_rules(),
)
#: The range checks of the controller FMU's parameters, in order (as :data:`PLANT_RULES`).
CONTROLLER_RULES: tuple[FmuRule, ...] = (
    ("law", "law", "fmu.law"),
    *((name, f"shaping.{name}", "shaping.W") for name in GAIN_PARAMETERS),
    *_config_rules("dissipation", ("eta13_base", "eta13_growth", "eta13_time", "epsilon")),
    *(r for key in _VECTORS for r in _vector_rules(key, f"dissipation.{key}")),
    *_config_rules("dissipation", _ROBUST_SCALARS),
    *_BODY_RULES,
    ("max_torque", "max_torque", "fmu.max_torque"), ("max_force", "max_force", "fmu.max_force"),
)


def check_value(label: str, rule: str, value: Any) -> float:
    """``value`` as a float if it is finite and passes ``RULES[rule]``, else ParameterError naming ``label``."""
    x = float(value)
    if not math.isfinite(x):
        raise ParameterError(f"{label}: must be finite, got {x}")
    return RULES[rule].check(x, label)


def check_parameters(rules: tuple[FmuRule, ...], p: Mapping[str, Any]) -> None:
    """Apply :data:`PLANT_RULES` or :data:`CONTROLLER_RULES` to the parameter values ``p``.

    Raises ParameterError naming the parameter and the rule (the first violation).
    """
    for name, label, rule in rules:
        if rule == "initial.state" and p.get("use_offsets", True):
            continue
        check_value(label, rule, p[name])


def body_values(config: Config) -> dict[str, Any]:
    """The asteroid (eq 7), spacecraft and equilibrium-axis parameters both FMUs take.

    In a truth field (``[gravity]``) these are still eq 7's data: the plant FMU's truth field is
    its ``resources/`` (built with the config), its reference z_e the parameters of
    :func:`plant_values`.

    The forces beyond gravity are the plant's :func:`environment_values`.
    """
    a, s = config.asteroid, config.spacecraft
    return {"mu": a.mu, "c20": a.c20, "c22": a.c22, "radius": a.radius, "omega": a.omega,
            "mass": s.mass, "Ixx": s.inertia[0], "Iyy": s.inertia[1], "Izz": s.inertia[2],
            "axis": AXES.index(config.equilibrium.axis)}


def environment_values(config: Config) -> dict[str, Any]:
    """The plant's parameters of ``[sun]``, ``[srp]``, ``[tide]``, ``[shadow]`` (:data:`ENVIRONMENT_NAMES`: flags
    as bool, choices as codes) and the shadow's semi-axes (:data:`SHADOW_AXES_NAMES`, also with the shadow off:
    the ellipsoid it would cast)."""
    values: dict[str, Any] = {}
    for field, n, _, _ in ENVIRONMENT_FIELDS:
        section, key = field.split(".")
        x = getattr(getattr(config, section), key)
        if key == "source":
            x = SUN_SOURCES.index(x)
        values.update({field: x} if n == 1 else {f"{field}[{i + 1}]": float(v) for i, v in enumerate(x)})
    axes = shadow_axes(config.with_(shadow=Shadow(enabled=True)))
    values.update(zip(SHADOW_AXES_NAMES, map(float, axes)))
    return values


def _section(p: Mapping[str, Any], section: str) -> dict[str, Any]:
    """The keys of ``section`` in :data:`.params.ENVIRONMENT_FIELDS` -> their parameter values in ``p`` (a vector's
    entries as a list)."""
    out: dict[str, Any] = {}
    for field, n, _, _ in ENVIRONMENT_FIELDS:
        if field.split(".")[0] == section:
            out[field.split(".")[1]] = p[field] if n == 1 else [p[f"{field}[{i + 1}]"] for i in range(n)]
    return out


def environment_sections(p: Mapping[str, Any]) -> dict[str, Any]:
    """``[sun]``, ``[srp]``, ``[tide]``, ``[shadow]`` of the parameter values ``p`` (the inverse of
    :func:`environment_values`; their checks are the config's; the parameters are independent switches,
    so the shadow, which acts on SRP only, is off with SRP off) and ``shadow_axes``.

    Raises ParameterError naming the parameter.
    """
    source = int(check_value("sun.source", "fmu.sun_source", p["sun.source"]))
    e = check_value("sun.eccentricity", "sun.eccentricity", p["sun.eccentricity"])
    sun = Sun(**{**_section(p, "sun"), "orbit": SUN_ORBITS[e > 0.0], "source": SUN_SOURCES[source]})
    srp = RadiationPressure(**{**_section(p, "srp"), "enabled": bool(p["srp.enabled"])})
    axes = tuple(check_value(n, "fmu.shadow_semi_axes", p[n]) for n in SHADOW_AXES_NAMES)
    return {"sun": sun, "srp": srp, "tide": Tide(enabled=bool(p["tide.enabled"])),
            "shadow": Shadow(enabled=bool(p["shadow.enabled"]) and srp.enabled), "shadow_axes": axes}


def sun_input_start(p: Mapping[str, Any]) -> list[float]:
    """The Sun inputs' start values (:data:`SUN_INPUT_NAMES`): the Sun of the ``[sun]`` parameters in ``p`` at
    t = 0, or the Sun along u at 1 AU when those parameters are invalid (ParameterError: the instance then
    refuses them when it is built, naming them)."""
    try:
        s, d = Ephemeris(environment_sections(p)["sun"], float(p["omega"])).direction(0.0)
    except ParameterError:
        return [1.0, 0.0, 0.0, AU]
    return [float(s[0]), float(s[1]), float(s[2]), float(d)]


def reference_values(setup: Setup) -> dict[str, Any]:
    """The plant FMU's field choice ``gravity_model`` (0 = degree2 ... 3 = polyhedron, the order of
    ``[gravity] model``) and its reference z_e (``Pi_e[1]`` ... ``P_e[3]``: the setup's equilibrium,
    in a truth field the Python continuation's)."""
    values: dict[str, Any] = {"gravity_model": GRAVITY_MODELS.index(setup.config.gravity.model)}
    values.update(zip(REFERENCE_STATE_NAMES, np.asarray(setup.z_e, dtype=float).tolist()))
    return values


def plant_values(setup: Setup, rtol: float = 1e-10) -> dict[str, Any]:
    """Plant FMU parameters: the body, the field choice and z_e, the initial state z0 (explicit) and the
    tolerance."""
    values = body_values(setup.config)
    values.update(environment_values(setup.config))
    values.update(reference_values(setup))
    values["use_offsets"] = False
    values.update(zip(INITIAL_STATE_NAMES, setup.z0.tolist()))
    values["rtol"] = rtol
    return values


def field_setup(config: Config, field: GravityField, inertia_term: str, z_e: Any) -> Setup:
    """The plant FMU's setup in a truth field: eq 9 in ``field`` (:class:`~.gravity.mutual.FieldModel` of
    the config's spacecraft), the reference ``z_e`` as given (the build's continued equilibrium: the FMU
    does not solve for it) and z0 from the config's ``[initial]`` about it.

    Raises
    ------
    ParameterError
        When z_e is off the Casimir manifold (eq 5).
    """
    z_e = np.array(z_e, dtype=float)
    residual = float(casimir_residual(z_e))
    if not residual <= CASIMIR_TOLERANCE:
        raise ParameterError(f"alpha_e, beta_e, gamma_e: z_e off the Casimir manifold (eq 5) by {residual:.3g} "
                             f"(> {CASIMIR_TOLERANCE:g}): they must be orthonormal unit vectors")
    model = FieldModel(config.asteroid, config.spacecraft, field=field, inertia_term=inertia_term)
    with np.errstate(all="ignore"):
        mu, residual = multipliers(model, z_e)
    R_e = float(np.linalg.norm(z_e[12:15]))
    eq = Equilibrium(config.equilibrium.axis, R_e, z_e, mu, (R_e,), residual)
    return Setup(config, model, eq, initial_state(config, eq))


def controller_values(config: Config, law: str, shaping: bool = True) -> dict[str, Any]:
    """Controller FMU parameters: the body, the diagonal gains (:data:`GAIN_PARAMETERS`), the dissipation law.

    Raises
    ------
    ParameterError
        If the config's W has entries the controller FMU cannot represent (it takes the diagonal
        gains of params.LOOP_GAIN_INDICES: eq 48's six and eta5, eta9), or its design model is in a
        truth field.
    """
    if config.design_config().gravity.truth:
        raise ParameterError(f"gravity.model: the controller FMU's model has the degree-2 field (eq 7) only, got "
                             f"{config.design_config().gravity.model}; run a controller designed in a truth field "
                             "in process (docs/gravity.md)")
    values = body_values(config)
    if shaping and config.shaping.off_gains(LOOP_GAIN_INDICES):
        raise ParameterError(f"shaping: the controller FMU takes only {', '.join(GAIN_PARAMETERS)} (eq 48 and "
                             "the roll gains); this config has other non-zero entries of W")
    values.update({name: (config.shaping.eta(int(name[3:])) if shaping else 0.0) for name in GAIN_PARAMETERS})
    d = config.dissipation
    values.update({"law": LAW_CODES[law], "eta13_base": d.eta13_base, "eta13_growth": d.eta13_growth,
                   "eta13_time": d.eta13_time, "epsilon": d.epsilon})
    for key in _VECTORS:
        for i in range(3):
            values[f"{key}[{i + 1}]"] = getattr(d, key)[i]
    values.update({key: getattr(d, key) for key in _ROBUST_SCALARS})
    return values


def body_config(p: Mapping[str, Any]) -> Config:
    """The config of the body parameters in ``p`` (the inverse of :func:`body_values`).

    Raises ParameterError naming the parameter.
    """
    axis = int(check_value("axis", "fmu.axis", p["axis"]))
    asteroid = Asteroid(mu=p["mu"], c20=p["c20"], c22=p["c22"], radius=p["radius"], omega=p["omega"])
    spacecraft = Spacecraft(mass=p["mass"], inertia=(p["Ixx"], p["Iyy"], p["Izz"]))
    return Config(asteroid=asteroid, spacecraft=spacecraft, equilibrium=EquilibriumChoice(axis=AXES[axis]))


def controller_config(p: Mapping[str, Any]) -> Config:
    """The config of the controller parameters in ``p`` (the inverse of :func:`controller_values`).

    Raises ParameterError naming the parameter.
    """
    law = int(check_value("law", "fmu.law", p["law"]))
    shaping = Shaping.from_etas(**{name: p[name] for name in GAIN_PARAMETERS})
    dissipation = Dissipation(
        law=LAWS[law], eta13_base=p["eta13_base"], eta13_growth=p["eta13_growth"],
        eta13_time=p["eta13_time"], epsilon=p["epsilon"],
        **{key: [p[f"{key}[{i}]"] for i in (1, 2, 3)] for key in _VECTORS},
        **{key: p[key] for key in _ROBUST_SCALARS})
    return body_config(p).with_(shaping=shaping, dissipation=dissipation)
