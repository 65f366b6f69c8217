"""The compiled library's C types and functions (ctypes), and the Python objects in C form.

The struct declarations mirror ``ah_model.h``, ``ah_dop853.h``, ``ah_loop.h`` and
``ah_coupled.h``; their sizes are checked against the library's own (``ah_loop_sizes``,
``ah_coupled_sizes``) when it is loaded, so a mismatch fails at once instead of corrupting
memory.  The array sizes and offsets come from the generated header ``ah_equations.h``
(``AH_NK``, ``AH_G_*``, ...), the one layout.

A ctypes call releases the GIL for its duration: threads calling the library share the
work of a batch.
"""

from __future__ import annotations

import ctypes
import re
import weakref
from typing import Any

import numpy as np

from ..codegen import C_DIR
from ..core.controllers import LAW_CODES, HoveringController
from ..core.params import LOOP_GAIN_INDICES
from .build import load_library

__all__ = ["DEFINES", "FIELD_DEFINES", "FIELD_KINDS", "Field", "field_struct", "COUPLED", "NK", "NG", "NS", "NX", "N_NOISE", "ODE_MAX", "MSG", "STATUS_NAMES", "STATUS_CODES",
           "Reference", "Controller", "Dop853", "Counters", "Plant", "LoopCase", "LoopSpec", "LoopResult",
           "LoopControl", "CoupledSpec", "CoupledResult", "library", "unsupported", "unsupported_model", "model_constants",
           "controller_struct", "pointer"]

#: The #defines of the generated header (names -> text).
DEFINES = dict(re.findall(r"#define (AH_\w+) (\S+)", (C_DIR / "ah_equations.h").read_text(encoding="utf-8")))
NK, NG, NS, NX, N_NOISE = (int(DEFINES[n]) for n in ("AH_NK", "AH_NG", "AH_NS", "AH_N_ROBUST_STATES",
                                                     "AH_N_NOISE"))
#: The #defines of the generated field header (ah_field_equations.h: AH_FIELD_NC, AH_GRAVITY_*, ...).
FIELD_DEFINES = dict(re.findall(r"#define (AH_\w+) (\S+)", (C_DIR / "ah_field_equations.h").read_text(encoding="utf-8")))
#: The field kinds the C has (AhField.kind), by GravityField.kind.
FIELD_KINDS = {name[len("AH_GRAVITY_"):].lower(): int(v) for name, v in FIELD_DEFINES.items()
               if name.startswith("AH_GRAVITY_") and name != "AH_GRAVITY_DEGREE2"}
#: The size of the environment data (ah_forces.h; core.environment.plant.ENVIRONMENT_DATA).
NENV = int(re.search(r"#define AH_NENV (\d+)", (C_DIR / "ah_forces.h").read_text(encoding="utf-8")).group(1))
#: AH_ODE_MAX (ah_ode.h) and AH_MSG (ah_model.h).
ODE_MAX = int(re.search(r"#define AH_ODE_MAX (\d+)", (C_DIR / "ah_ode.h").read_text(encoding="utf-8")).group(1))
MSG = int(re.search(r"#define AH_MSG (\d+)", (C_DIR / "ah_model.h").read_text(encoding="utf-8")).group(1))
#: The constants of the C master (ah_coupled.h): AH_SCHEME_*, AH_COUPLED_* (statuses) and AH_FAIL_*.
COUPLED = {name: int(value) for name, value in
           re.findall(r"(AH_(?:SCHEME|COUPLED|FAIL)_\w+) = (\d+)", (C_DIR / "ah_coupled.h").read_text(encoding="utf-8"))}
#: A run's status codes (AH_ODE_* of ah_ode.h, AH_LOOP_* of ah_loop.h).
STATUS_NAMES = {0: "ok", 1: "collapse", 2: "budget", 3: "non-finite", 4: "interrupted", 5: "invalid"}
#: The status codes by name.
STATUS_CODES = {name: code for code, name in STATUS_NAMES.items()}

D = ctypes.c_double


_PD, _PI = ctypes.POINTER(D), ctypes.POINTER(ctypes.c_int)


class Field(ctypes.Structure):
    """ah_field.h's AhField (its arrays point into numpy arrays it keeps: ``_keep``)."""

    _fields_ = [("kind", ctypes.c_int), ("point_mass_inertia", ctypes.c_int), ("mu", D), ("semi_axes", D * 3),
                ("degree", ctypes.c_int), ("radius", D), ("rows3", _PD), ("rows4", _PD), ("nv", ctypes.c_int),
                ("nf", ctypes.c_int), ("ne", ctypes.c_int), ("volume", D), ("vertices", _PD), ("faces", _PI),
                ("edge_ends", _PI), ("edge_length", _PD), ("edge_rows", _PD), ("face_rows", _PD),
                ("edge_dyads", _PD), ("face_dyad_difference", _PD)]


class Reference(ctypes.Structure):
    _fields_ = [("k", D * NK), ("R_e", D), ("z_e", D * 18), ("mu", D * 6)]


class Controller(ctypes.Structure):
    _fields_ = [("ref", Reference), ("g", D * NG), ("law", ctypes.c_int), ("x", D * NX), ("have_x", ctypes.c_int),
                ("field", ctypes.POINTER(Field))]


class Dop853(ctypes.Structure):
    _fields_ = [("rtol", D), ("atol", D * ODE_MAX), ("max_step", D), ("min_step", D), ("h", D), ("err_old", D)]


class Counters(ctypes.Structure):
    _fields_ = [("nfev", D), ("njev", D), ("naccept", D), ("nreject", D), ("ndecomp", D)]


class Plant(ctypes.Structure):
    _fields_ = [("ref", Reference), ("ode", Dop853), ("count", Counters), ("t", D), ("z", D * 18), ("u", D * 6),
                ("field", ctypes.POINTER(Field)), ("forced", ctypes.c_int), ("sun_input", ctypes.c_int),
                ("env", D * NENV), ("sun", D * 4)]


class LoopCase(ctypes.Structure):
    _fields_ = [("k", D * NK), ("ctl", Controller), ("sensor", ctypes.c_int), ("s", D * NS),
                ("sigma", D * N_NOISE), ("key", ctypes.c_ulonglong), ("z0", D * 18), ("field", ctypes.POINTER(Field)),
                ("env", ctypes.POINTER(D))]


class LoopSpec(ctypes.Structure):
    _fields_ = [("method", ctypes.c_int), ("rtol", D), ("atol", D * ODE_MAX), ("min_step", D), ("max_step", D),
                ("interval_steps", D), ("total_steps", D), ("n_land", ctypes.c_int),
                ("t_land", ctypes.POINTER(D)), ("record", ctypes.POINTER(ctypes.c_int)), ("n_out", ctypes.c_int)]


class LoopResult(ctypes.Structure):
    _fields_ = [("status", ctypes.c_int), ("n_recorded", ctypes.c_int), ("t_reached", D), ("h", D),
                ("y_final", D * ODE_MAX), ("count", Counters), ("method_time", D * 2), ("method_steps", D * 2),
                ("switches", D), ("t_first_stiff", D), ("message", ctypes.c_char * MSG)]


class LoopControl(ctypes.Structure):
    _fields_ = [("stop", ctypes.c_int), ("intervals", ctypes.c_long), ("cases", ctypes.c_long)]


class CoupledSpec(ctypes.Structure):
    _fields_ = [("scheme", ctypes.c_int), ("h", D), ("n_steps", ctypes.c_long), ("record_every", ctypes.c_long),
                ("have_initial_z", ctypes.c_int), ("have_initial_u", ctypes.c_int), ("initial_z", D * 18),
                ("initial_u", D * 6)]


class CoupledResult(ctypes.Structure):
    _fields_ = [("status", ctypes.c_int), ("failure", ctypes.c_int), ("cause", ctypes.c_int), ("failed_at", D),
                ("bad", D * 18),
                ("n_recorded", ctypes.c_long), ("steps", ctypes.c_long), ("plant_steps", ctypes.c_long),
                ("rollbacks", ctypes.c_long), ("message", ctypes.c_char * MSG)]


_P = ctypes.POINTER
_SIGNATURES: dict[str, tuple[Any, list[Any]]] = {
    "ah_loop_run": (ctypes.c_int, [_P(LoopCase), _P(LoopSpec), _P(D), _P(D), _P(LoopResult), _P(LoopControl)]),
    "ah_loop_run_batch": (None, [ctypes.c_int, _P(LoopCase), _P(LoopSpec), _P(D), _P(D), _P(LoopResult),
                                 _P(LoopControl)]),
    "ah_loop_sizes": (None, [_P(ctypes.c_size_t)]),
    "ah_loop_derivatives": (ctypes.c_int, [_P(LoopCase), _P(D), D, _P(D), _P(D), _P(D)]),
    "ah_rhs_repeat": (None, [_P(D), _P(D), _P(D), ctypes.c_long, _P(D)]),
    "ah_field_repeat": (ctypes.c_int, [_P(Field), _P(D), ctypes.c_int, ctypes.c_long, _P(D)]),
    "ah_field_derivatives": (ctypes.c_int, [_P(Field), _P(D), ctypes.c_int, _P(D)]),
    "ah_polyhedron_field": (ctypes.c_int, [_P(Field), _P(D), _P(D)]),
    "ah_carlson_rf": (D, [D, D, D]),
    "ah_carlson_rd": (D, [D, D, D]),
    "ah_loop_rhs_repeat": (ctypes.c_int, [_P(LoopCase), D, _P(D), ctypes.c_long, _P(D)]),
    "ah_counter_normals": (None, [ctypes.c_ulonglong, ctypes.c_long, _P(D)]),
    "ah_rhs": (None, [_P(D), _P(D), _P(D), _P(D)]),
    "ah_sun_direction": (None, [_P(D), D, _P(D)]),
    "ah_environment_wrench": (None, [_P(D), _P(D), _P(D), _P(D), _P(D)]),
    "ah_environment_jacobian": (None, [_P(D), _P(D), _P(D), _P(D), _P(D)]),
    "ah_rhs_forced": (None, [_P(D), _P(D), _P(D), _P(D), _P(D), _P(D)]),
    "ah_plant_step": (ctypes.c_int, [_P(Plant), D, D, ctypes.c_char_p, ctypes.c_size_t]),
    "ah_controller_output": (None, [_P(Controller), D, _P(D), _P(D)]),
    "ah_controller_step": (ctypes.c_int, [_P(Controller), D, D, _P(D), ctypes.c_char_p, ctypes.c_size_t]),
    "ah_coupled_run": (ctypes.c_int, [_P(Plant), _P(Controller), _P(D), _P(CoupledSpec), _P(D), _P(D), _P(D), _P(D),
                                      _P(CoupledResult), _P(LoopControl)]),
    "ah_coupled_sizes": (None, [_P(ctypes.c_size_t)]),
}
#: The shared structs, in the order each size function of the library lists them.
_SIZES = {"ah_loop_sizes": (LoopCase, LoopSpec, LoopResult, LoopControl, Plant, Controller, Field),
          "ah_coupled_sizes": (CoupledSpec, CoupledResult)}


def library() -> ctypes.CDLL | None:
    """The compiled library with its functions' signatures set (None without a compiler: one warning)."""
    lib = load_library()
    if lib is not None and not getattr(lib, "_ah_checked", False):
        for name, (restype, argtypes) in _SIGNATURES.items():
            fn = getattr(lib, name)
            fn.restype, fn.argtypes = restype, argtypes
        for function, structs in _SIZES.items():
            sizes = (ctypes.c_size_t * len(structs))()
            getattr(lib, function)(sizes)
            ours = [ctypes.sizeof(s) for s in structs]
            if list(sizes) != ours:
                raise RuntimeError(f"asteroid_hover.compiled: the C structs ({list(sizes)} bytes) and their ctypes "
                                   f"declarations ({ours} bytes) differ: {', '.join(s.__name__ for s in structs)}")
        lib._ah_checked = True
    return lib


def pointer(a: np.ndarray, ctype: Any = D) -> Any:
    """A ctypes pointer to the data of the C-contiguous array ``a`` (which must outlive its use)."""
    return a.ctypes.data_as(ctypes.POINTER(ctype))


def model_constants(model: Any) -> np.ndarray:
    """The model constants k (``AH_K_*``) of a Model or of one case of a PlantBatch."""
    k = np.empty(NK)
    for key, value in DEFINES.items():
        if key.startswith("AH_K_"):
            k[int(value)] = float(getattr(model, key[5:]))
    return k


def unsupported(controller: HoveringController) -> str | None:
    """Why the compiled engine cannot run this controller (None: it can).

    The generated laws take the diagonal shaping gains eta_k of params.LOOP_GAIN_INDICES (eq 48's
    six, then eta5, eta9);
    another entry of W, or a field the C does not have (:data:`FIELD_KINDS`), needs the Python engine.
    """
    why = unsupported_model(controller.model)
    if why is not None:
        return f"its model {why}"
    if controller.shaping.off_gains(LOOP_GAIN_INDICES):
        return ("its shaping matrix W has entries off the diagonal gains eta_k, k in "
                f"{list(LOOP_GAIN_INDICES)} that the generated control laws take")
    return None


def unsupported_model(model: Any) -> str | None:
    """Why the generated C cannot take this model's field (None: eq 7's, or a truth field it has)."""
    field = getattr(model, "field", None)
    if field is not None and field.kind not in FIELD_KINDS:
        return f"has the {field.kind} field, and the generated C has {', '.join(FIELD_KINDS)} and degree 2 only"
    return None


#: The C form of each field, by its inertia term (kept as long as the field lives).
_FIELDS: "weakref.WeakKeyDictionary[Any, dict[str, Field]]" = weakref.WeakKeyDictionary()


def field_struct(model: Any) -> Any:
    """A pointer to the AhField of ``model``'s truth field (a NULL pointer for eq 7's field).

    The struct and the arrays it points into live as long as the field (one per field and inertia
    term: the cases of an ensemble share it; the C only reads it).

    Raises
    ------
    ValueError
        A field the C does not have (:func:`unsupported_model`).
    """
    field = getattr(model, "field", None)
    if field is None:
        return ctypes.POINTER(Field)()
    why = unsupported_model(model)
    if why is not None:
        raise ValueError(f"the compiled engine cannot run this model: it {why}")
    by_term = _FIELDS.setdefault(field, {})
    if model.inertia_term not in by_term:
        by_term[model.inertia_term] = _field(field, model.inertia_term == "point_mass")
    return ctypes.pointer(by_term[model.inertia_term])


def _field(field: Any, point_mass_inertia: bool) -> Field:
    f = Field()
    f.kind, f.point_mass_inertia, f.mu = FIELD_KINDS[field.kind], int(point_mass_inertia), float(field.mu)
    keep: list[np.ndarray] = []

    def ptr(a: Any, dtype: Any = float) -> Any:
        a = np.ascontiguousarray(a, dtype=dtype)
        keep.append(a)
        return pointer(a, ctypes.c_int if dtype is np.intc else D)

    if field.kind == "ellipsoid":
        f.semi_axes[:] = [float(a) for a in field.semi_axes]
    elif field.kind == "harmonics":
        f.degree, f.radius = int(field.degree), float(field.radius)
        f.rows3, f.rows4 = ptr(field._rows3), ptr(field._rows4)
    else:
        a = field.arrays
        f.nv, f.nf, f.ne, f.volume = len(a.vertices), len(a.faces), len(a.edge_ends), float(a.volume)
        f.vertices, f.faces, f.edge_ends = ptr(a.vertices), ptr(a.faces, np.intc), ptr(a.edge_ends, np.intc)
        f.edge_length, f.edge_rows, f.face_rows = ptr(a.edge_length), ptr(a.edge_rows), ptr(a.face_rows)
        f.edge_dyads, f.face_dyad_difference = ptr(a.edge_dyads), ptr(a.face_dyad_difference)
    f._keep = keep
    return f


def _put(g: ctypes.Array, name: str, values: Any) -> None:
    at = int(DEFINES[f"AH_G_{name}"])
    for i, v in enumerate(np.ravel(np.asarray(values, dtype=float))):
        g[at + i] = float(v)


def controller_struct(controller: HoveringController) -> Controller:
    """The controller in C form (ah_model.h's AhController): its nominal model, z_e, gains and limits
    exactly as the Python controller holds them, the law code; the internal states not started."""
    why = unsupported(controller)
    if why is not None:
        raise ValueError(f"the compiled engine cannot run this controller: {why}")
    c = Controller()
    eq, d = controller.equilibrium, controller.dissipation
    c.ref.k[:] = model_constants(controller.model).tolist()
    c.ref.R_e = float(eq.R_e)
    c.ref.z_e[:] = np.asarray(eq.z_e, dtype=float).tolist()
    c.ref.mu[:] = np.asarray(eq.multipliers, dtype=float).tolist()
    values = {
        "z_e": eq.z_e, "R_e": eq.R_e, "mu": eq.multipliers,
        "eta": [controller.shaping.eta(k) for k in LOOP_GAIN_INDICES],
        "eta13_base": d.eta13_base, "eta13_growth": d.eta13_growth, "eta13_time": d.eta13_time,
        "epsilon": d.epsilon, "damping_w": d.damping_w, "damping_v": d.damping_v,
        "max_torque": controller.max_torque, "max_force": controller.max_force,
        "F_e": controller.energy_at_equilibrium, "robust_damping_w": d.robust_damping_w,
        "robust_damping_v": d.robust_damping_v, "observer_l1": d.observer_l1, "observer_l2": d.observer_l2,
        "dob_torque": d.dob_torque, "dob_force": d.dob_force, "rest_rates": controller._rest_rates,
    }
    for name, value in values.items():
        _put(c.g, name, value)
    c.law = LAW_CODES[d.law]
    c.have_x = 0
    c.field = field_struct(controller.model)
    return c
