"""The forces beyond gravity in the generated C: the Sun, its tide and its radiation pressure.

Everything here is traced from :mod:`asteroid_hover.core.environment` on symbols: a
:class:`~asteroid_hover.core.environment.plant.ForcedModel` whose data are the C array ``env``
(the layout :data:`~asteroid_hover.core.environment.plant.ENVIRONMENT_DATA`; the plant's own
constants are ``k``/``kp`` as in :mod:`.symbolic`) and whose Ephemeris is the same array's
orbit.  Each force is switched by its data, not by a branch, so that one traced function
serves every combination: the tide's GM_sun is 0 when it is off, C_r A is 0 without SRP, and
the shadow's 1/a^2 are 0 without a shadow (the quadric x'Dx = 1 with D = 0 is empty: nothing
shadows).  Nothing here states an equation.

The generated functions (``c/ah_forces.[ch]``, :func:`functions`):

* ``ah_sun_direction``: the ephemeris, (s_A, d) at time t (:meth:`.Ephemeris.direction`, the
  Kepler solve by its fixed Newton steps);
* ``ah_environment_wrench`` and its Jacobian in z: the wrench (T, F) the tide (from its
  potential, eqs 10-11 of dV_t) and SRP (the non-conservative input) add to the control, the
  Sun given (``sun`` = s_A, d: the FMUs' Sun input); ``ah_environment_sun_jacobian``, its Jacobian
  by the plant FMU's Sun inputs as they come (s_A normalised by
  :func:`~asteroid_hover.core.environment.plant.unit_direction`, as :meth:`.HeldSun.set`);
* ``ah_unit_direction``: that normalisation itself, the Sun input the native plant FMU holds
  (``ah_hold_sun`` in ``c/ah_fmu.c``);
* ``ah_rhs_forced``: eq 9 with it (:meth:`.ForcedModel._eq9_sun`);
* ``ah_environment_setup``: the data ``env`` of the native plant FMU's parameters (:data:`ENV_PARAMETERS`,
  the names of the ``[sun]``, ``[srp]``, ``[tide]``, ``[shadow]`` keys) and omega_T: the Ephemeris set-up
  (:func:`~asteroid_hover.core.environment.ephemeris.orbit_data`) and
  :func:`~asteroid_hover.core.environment.plant.environment_row`, the switches the Boolean parameters;

and the fused closed loops with the environment (:func:`loop_functions`): the loops of
:mod:`.closed_loop` whose plant is the ForcedModel with the Sun ``sun`` = (s_A, d) an input of
the right-hand side (``ah_loop.c`` computes it by ``ah_sun_direction`` at each t: the Kepler
solve's Newton steps stay one loop, not an expression nested eight deep), the environment data
a per-sample input of their prepare function beside the others.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import sympy as sp

from ..core import controllers
from ..core.environment import ephemeris as ephemeris_module
from ..core.environment.ephemeris import SUN_ELEMENTS, Ephemeris, orbit_data
from ..core.environment.plant import ENVIRONMENT_DATA, ForcedModel, environment_row, unit_direction
from ..core.fmu_parameters import ENVIRONMENT_NAMES, SHADOW_AXES_NAMES
from .closed_loop import FIELD_COMBOS as LOOP_FIELD_COMBOS, LoopFunction, loop_outputs
from .fields import MODELS, field_model
from .layout import MODEL_CONSTANTS, layout
from .symbolic import SYM, Function, _model, _vec

__all__ = ["ENV_LAYOUT", "N_ENV", "ENV_ARRAY", "ENV_PARAMETERS", "FIELD_COMBOS", "environment_setup", "forced_model", "functions",
           "structure_functions", "loop_functions"]

#: name -> (offset, size) in ``env``.
ENV_LAYOUT = layout(ENVIRONMENT_DATA)
N_ENV = sum(size for _, size in ENVIRONMENT_DATA)
#: The C array of the environment data.
ENV_ARRAY = "env"
#: The plant FMU parameters ``ah_environment_setup`` reads (the C array ``ep``), in order.
ENV_PARAMETERS = ENVIRONMENT_NAMES + SHADOW_AXES_NAMES
#: The truth-field combinations (plant, controller) of the fused loops with the environment: a prefix of
#: the closed loop's (ah_forces.h's AH_FORCED_FIELD_BLOCKS).
FIELD_COMBOS = LOOP_FIELD_COMBOS


def _env(name: str) -> Any:
    at, size = ENV_LAYOUT[name]
    syms = [sp.Symbol(f"{ENV_ARRAY}[{at + i}]", real=True) for i in range(size)]
    return syms[0] if size == 1 else syms


def _ephemeris() -> Ephemeris:
    """An Ephemeris whose orbit, pole and rotation are the symbols of ``env``."""
    eph = object.__new__(Ephemeris)
    M = _env("sun_matrix")
    values = dict(a=_env("orbit_a"), _b=_env("orbit_b"), e=_env("eccentricity"), mean_motion=_env("mean_motion"),
                  M0=_env("M0"), W0=_env("W0"), omega=_env("omega"), _M=[M[0:2], M[2:4], M[4:6]])
    for key, value in values.items():
        setattr(eph, key, value)
    return eph


def forced_model(array: str = "k", field: bool = False) -> ForcedModel:
    """A ForcedModel on symbols: the constants ``array``[i], the environment ``env``[i], every force traced;
    its gravity eq 7's, or with ``field`` the plant's truth field at its field points (:func:`.fields.field_model`)."""
    base = field_model(array, MODELS[0]) if field else _model(array)
    plant = object.__new__(ForcedModel)
    r_cp, q = _env("r_cp"), _env("shadow_q")
    values = dict(base=base, ephemeris=_ephemeris(), srp=SimpleNamespace(enabled=True, flux_w_m2=_env("flux")),
                  tide=SimpleNamespace(enabled=True), shadow_axes=tuple(1 / sp.sqrt(qi) for qi in q),
                  _I=(base.Ixx, base.Iyy, base.Izz), _cr_area=_env("cr_area"), _r_cp=tuple(r_cp),
                  _tide_gm=_env("tide_gm"))
    for key, value in values.items():
        object.__setattr__(plant, key, value)
    return plant


def environment_setup() -> Function:
    """``ah_environment_setup``: env of the plant FMU's parameters ``ep`` (:data:`ENV_PARAMETERS`) and omega_T."""
    ep = dict(zip(ENV_PARAMETERS, _vec("ep", len(ENV_PARAMETERS))))
    omega = sp.Symbol("omega", real=True)
    ephemeris = SimpleNamespace(**orbit_data([ep[f"sun.{key}"] for key in SUN_ELEMENTS], omega, SYM))
    srp = SimpleNamespace(reflectivity=ep["srp.reflectivity"], area_m2=ep["srp.area_m2"],
                          centre_of_pressure_m=[ep[f"srp.centre_of_pressure_m[{i}]"] for i in (1, 2, 3)])
    plant = object.__new__(ForcedModel)   # its __post_init__: C_r A and r_cp of the [srp] numbers
    object.__setattr__(plant, "base", SimpleNamespace(Ixx=0.0, Iyy=0.0, Izz=0.0))
    object.__setattr__(plant, "srp", srp)
    plant.__post_init__()
    row = environment_row(ep["tide.enabled"], ep["srp.enabled"], ep["shadow.enabled"], plant._cr_area,
                          ep["srp.flux_w_m2"], plant._r_cp, [ep[n] for n in SHADOW_AXES_NAMES], ephemeris)
    return Function("ah_environment_setup", "The environment data env of the plant FMU's parameters ep "
                    "(AH_ENV_PARAMETER names, the switches 0 or 1) and omega_T: core.environment.ephemeris."
                    "orbit_data and core.environment.plant.environment_row.",
                    (f"const double ep[{len(ENV_PARAMETERS)}]", "double omega"), tuple(row))


_K, _E = f"const double k[{len(MODEL_CONSTANTS)}]", f"const double {ENV_ARRAY}[{N_ENV}]"


def _held_wrench(plant: ForcedModel) -> Function:
    """The wrench at the Sun inputs as they come (``sun``: the direction not normalised, the distance)."""
    z, sun = _vec("z", 18), _vec("sun", 4)
    return Function("ah_environment_wrench_held", "ah_environment_wrench at the Sun inputs sun (s_A normalised).",
                    (_K, _E, "const double sun[4]", "const double z[18]"),
                    plant.environment_components(unit_direction(sun[:3], SYM), sun[3], z, SYM))


def functions() -> list[Function]:
    """The generated functions of the forces (module docstring)."""
    K, E = _K, _E
    plant = forced_model()
    z, u, sun = _vec("z", 18), _vec("u", 6), _vec("sun", 4)
    t = sp.Symbol("t", real=True)
    s_A, d = sun[:3], sun[3]
    s, dist = plant.ephemeris.direction(t, SYM)
    wrench = plant.environment_components(s_A, d, z, SYM)
    held = _held_wrench(plant).outputs
    return [
        Function("ah_sun_direction", "The Sun at time t: sun = (s_A, d), the unit vector to it in the asteroid frame "
                 "and its distance [m] (core.environment.ephemeris).", (E, "double t"), (*s, dist)),
        Function("ah_environment_wrench", "The wrench (T, F) the tide (eqs 10-11 of dV_t) and SRP add to the "
                 "control u, the Sun given (sun = s_A, d).", (K, E, "const double sun[4]", "const double z[18]"),
                 wrench),
        Function("ah_environment_jacobian", "d(T, F)/dz of ah_environment_wrench, row-major 6 x 18.",
                 (K, E, "const double sun[4]", "const double z[18]"),
                 tuple(sp.diff(w, zj) for w in wrench for zj in z)),
        Function("ah_environment_sun_jacobian", "d(T, F)/d(sun_direction[1..3], sun_distance) of "
                 "ah_environment_wrench at the Sun inputs sun as they come (s_A normalised: "
                 "core.environment.plant.unit_direction, as HeldSun.set), row-major 6 x 4.",
                 (K, E, "const double sun[4]", "const double z[18]"),
                 tuple(sp.diff(w, v) for w in held for v in sun)),
        Function("ah_unit_direction", "s / |s|: the Sun input's direction as the plant holds it "
                 "(core.environment.plant.unit_direction, as HeldSun.set).", ("const double s[3]",),
                 unit_direction(_vec("s", 3), SYM)),
        Function("ah_rhs_forced", "Eq 9 with the environment (tide and SRP), the Sun given, the control u.",
                 (K, E, "const double sun[4]", "const double z[18]", "const double u[6]"),
                 plant._eq9_sun(s_A, d, z, u, SYM)),
        environment_setup(),
    ]


def structure_functions() -> list[Function]:
    """The functions whose dependencies the native plant FMU's ModelStructure with the forces on is composed
    of (:mod:`.fmu_structure`): :func:`functions`, the wrench at the Sun inputs (not generated), and the Sun at
    time t traced with one Newton step of Kepler's equation instead of ``KEPLER_STEPS``: every iterate depends
    on the same arguments (t, M0, the mean motion, e), and the full one prints to ~4e6 characters."""
    steps = ephemeris_module.KEPLER_STEPS
    try:
        ephemeris_module.KEPLER_STEPS = 1
        s, dist = _ephemeris().direction(sp.Symbol("t", real=True), SYM)
    finally:
        ephemeris_module.KEPLER_STEPS = steps
    sun = Function("ah_sun_direction", "", (), (*s, dist))
    return [sun if f.name == sun.name else f for f in functions()] + [_held_wrench(forced_model())]


def loop_functions(fields: tuple[bool, bool] = (False, False)) -> list[LoopFunction]:
    """The fused loops with the environment and the models of ``fields`` (:func:`.closed_loop.loop_outputs`):
    every law, with and without sensors, in the order of the codes."""
    plant = forced_model("kp", fields[0])
    sun = _vec("sun", 4)

    def rhs(t: Any, z: Any, u: Any) -> Any:
        return plant._eq9_sun(sun[:3], sun[3], z, u, SYM)

    return [LoopFunction(law, sensed, loop_outputs(law, sensed, fields, plant_rhs=rhs), fields)
            for law in sorted(controllers.LAW_CODES, key=controllers.LAW_CODES.get) for sensed in (False, True)]
