"""The stiff integrator, the closed-loop Jacobian and a closed-loop harness (tests/c_stiff) compiled
with ``cc`` and bound with ctypes, for tests/test_stiff.py and benchmarks/bench_stiff.py.

Until the compiled engine (``ah_loop.c``) runs RODAS4, :class:`Loop` is its stand-in: the closed
loop y = [z, int |T| dt, int |F| dt, x] of a true plant and the nominal controller, reading the
dispersed spacecraft's sensors (core.sensing, the generated ``ah_sensed_state``) or the state,
every equation from the generated C; :func:`integrate_auto` drives DOP853 and RODAS4 stretch
by stretch with the rule of ``ah_stiff_choice.h``.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path
from typing import Callable

import numpy as np

from asteroid_hover.codegen import C_DIR
from asteroid_hover.codegen.symbolic import CONTROLLER_DATA, MODEL_CONSTANTS, SENSOR_DATA
from asteroid_hover.core.controllers import LAW_CODES, HoveringController
from asteroid_hover.core.dynamics import Model
from asteroid_hover.core.params import GAIN_INDICES
from asteroid_hover.core.sensing import N_NOISE, scaled_noise, sensed_components, sensor_data

D = ctypes.c_double
P = ctypes.POINTER(D)
NK, NG = len(MODEL_CONSTANTS), sum(s for _, s in CONTROLLER_DATA.values())
NS = sum(s for _, s in SENSOR_DATA.values())
ODE_MAX = 32
FUN = ctypes.CFUNCTYPE(None, ctypes.c_void_p, D, P, P)
JAC = ctypes.CFUNCTYPE(None, ctypes.c_void_p, D, P, P)
STATUS = {0: "ok", 1: "collapse", 2: "budget", 3: "nonfinite"}
HERE = Path(__file__).resolve().parent
SOURCES = [C_DIR / f for f in ("ah_equations.c", "ah_closed_loop_jac.c", "ah_rosenbrock.c", "ah_stiff_choice.c",
                                "ah_dop853.c")]


class AhOde(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("fun", ctypes.c_void_p), ("jac", ctypes.c_void_p), ("ctx", ctypes.c_void_p)]


class Counters(ctypes.Structure):
    _fields_ = [(k, D) for k in ("nfev", "njev", "naccept", "nreject", "ndecomp")]

    def as_dict(self) -> dict[str, float]:
        return {k: getattr(self, k) for k, _ in self._fields_}


class Rosenbrock(ctypes.Structure):
    _fields_ = [("rtol", D), ("atol", D * ODE_MAX), ("max_step", D), ("min_step", D), ("h", D), ("h_prev", D),
                ("err_prev", D)]


class StiffChoice(ctypes.Structure):
    _fields_ = [("method", ctypes.c_int), ("hits", ctypes.c_int), ("switches", D), ("sigma", D)]


class Dop853(ctypes.Structure):
    _fields_ = [("rtol", D), ("atol", D * ODE_MAX), ("max_step", D), ("min_step", D), ("h", D)]


class HarnessLoop(ctypes.Structure):
    _fields_ = [("k_plant", D * NK), ("k_ctrl", D * NK), ("g", D * NG), ("law", ctypes.c_int),
                ("sensor", ctypes.c_int), ("s", D * NS), ("normals", D * N_NOISE), ("sigma", D * N_NOISE)]


def compile_library(out_dir: Path) -> ctypes.CDLL:
    """cc -O2 the generated equations, the Jacobian, the integrator, the choice rule and the harness."""
    if shutil.which("cc") is None:
        import pytest
        pytest.skip("no C compiler (cc) on this machine")
    lib_path = out_dir / "libah_stiff.so"
    subprocess.run(["cc", "-O2", "-std=c99", "-fPIC", "-shared", "-I", str(C_DIR), "-o", str(lib_path),
                    *map(str, SOURCES), str(HERE / "c_stiff" / "loop_harness.c"), "-lm"], check=True)
    lib = ctypes.CDLL(str(lib_path))
    lib.ah_spectral_radius.restype = D
    for name in ("ah_rosenbrock_integrate", "ah_rosenbrock_init", "ah_stiff_choice_update", "harness_ode",
                 "ah_dop853_integrate", "ah_closed_loop_jacobian"):
        getattr(lib, name).restype = ctypes.c_int
    return lib


def arr(values, n: int | None = None) -> ctypes.Array:
    values = np.asarray(values, dtype=float).ravel()
    return (D * (n or values.size))(*values.tolist())


def constants(model: Model) -> list[float]:
    """The model constants k (ah_model_constants' order) of a Model."""
    return [float(getattr(model, name)) for name in MODEL_CONSTANTS]


def controller_data(ctrl: HoveringController) -> np.ndarray:
    """The controller data g of the generated laws (ah_controller_finish's layout) from a HoveringController."""
    d, eq, model = ctrl.dissipation, ctrl.equilibrium, ctrl.model
    rest = model.vector_field(eq.z_e)
    values = {"z_e": eq.z_e, "R_e": eq.R_e, "mu": eq.multipliers, "eta": [ctrl.shaping.eta(i) for i in GAIN_INDICES],
              "eta13_base": d.eta13_base, "eta13_growth": d.eta13_growth, "eta13_time": d.eta13_time,
              "epsilon": d.epsilon, "damping_w": d.damping_w, "damping_v": d.damping_v,
              "max_torque": ctrl.max_torque, "max_force": ctrl.max_force, "F_e": ctrl.energy_at_equilibrium,
              "robust_damping_w": d.robust_damping_w, "robust_damping_v": d.robust_damping_v,
              "observer_l1": d.observer_l1, "observer_l2": d.observer_l2, "dob_torque": d.dob_torque,
              "dob_force": d.dob_force, "rest_rates": np.r_[rest[0:3], rest[15:18]]}
    g = np.zeros(NG)
    for name, value in values.items():
        at, size = CONTROLLER_DATA[name]
        g[at:at + size] = value
    return g


class Ode:
    """An AhOde over Python callbacks ``fun(t, y) -> dy`` and optionally ``jac(t, y) -> J`` (tests)."""

    def __init__(self, n: int, fun: Callable, jac: Callable | None = None) -> None:
        def cfun(ctx, t, y, dy):
            out = fun(t, np.ctypeslib.as_array(y, (n,)).copy())
            for i in range(n):
                dy[i] = out[i]

        def cjac(ctx, t, y, J):
            out = np.asarray(jac(t, np.ctypeslib.as_array(y, (n,)).copy()), dtype=float).ravel()
            np.ctypeslib.as_array(J, (n * n,))[:] = out

        self._keep = [FUN(cfun)] + ([JAC(cjac)] if jac is not None else [])
        self.ode = AhOde(n, ctypes.cast(self._keep[0], ctypes.c_void_p).value,
                         ctypes.cast(self._keep[1], ctypes.c_void_p).value if jac is not None else None, None)


class Loop:
    """The harness closed loop of ``plant`` (true) and ``ctrl`` (nominal); with ``sensed=True`` the
    controller reads the dispersed spacecraft's sensors (core.sensing) with the noise ``normals * sigma``
    (held: :meth:`set_noise`), else the plant's state."""

    def __init__(self, lib: ctypes.CDLL, plant: Model, ctrl: HoveringController, sensed: bool = False,
                 sigma: np.ndarray | None = None, with_jac: bool = True) -> None:
        self.lib, self.plant, self.ctrl = lib, plant, ctrl
        self.h = HarnessLoop()
        self.h.k_plant = arr(constants(plant))
        self.h.k_ctrl = arr(constants(ctrl.model))
        self.h.g = arr(controller_data(ctrl))
        self.h.law = LAW_CODES[ctrl.dissipation.law]
        self.sensed = sensed
        self.data = sensor_data(ctrl.model, [plant])[0]
        self.sigma = np.zeros(N_NOISE) if sigma is None else np.asarray(sigma, dtype=float)
        self.normals = np.zeros(N_NOISE)
        if sensed:
            self.h.sensor = 1
            self.h.s = arr(self.data)
            self.h.sigma = arr(self.sigma)
        self.ode = AhOde()
        self.n = lib.harness_ode(ctypes.byref(self.h), ctypes.byref(self.ode), int(with_jac))

    def set_noise(self, normals: np.ndarray) -> None:
        """The noise normals of the controller sample that starts now (held until the next call)."""
        self.normals = np.asarray(normals, dtype=float)
        self.h.normals = arr(self.normals)

    def measure(self, t: float, z: np.ndarray) -> np.ndarray:
        """What the controller reads (core.sensing.sensed_components, as the generated ah_sensed_state)."""
        if not self.sensed:
            return z
        d = self.data
        noise = scaled_noise(self.normals, self.sigma) if np.any(self.sigma) else None
        return np.array(sensed_components(np.asarray(z, dtype=float).tolist(), d[0:3], d[3], d[4:7], d[7], noise))

    def y0(self, z0: np.ndarray) -> np.ndarray:
        """[z0, 0, 0, x0] with the robust law's states from the first reading."""
        return np.r_[z0, 0.0, 0.0, self.ctrl.initial_state(self.measure(0.0, z0))]

    def fun(self, t: float, y: np.ndarray) -> np.ndarray:
        out = (D * self.n)()
        self.lib.harness_fun(ctypes.byref(self.h), D(t), arr(y), out)
        return np.array(out[:])

    def jac(self, t: float, y: np.ndarray) -> np.ndarray:
        out = (D * (self.n * self.n))()
        self.lib.harness_jac(ctypes.byref(self.h), D(t), arr(y), out)
        return np.array(out[:]).reshape(self.n, self.n)


def rosenbrock(lib: ctypes.CDLL, n: int, rtol: float, atol: np.ndarray, max_step: float = np.inf,
               min_step: float = 1e-9) -> Rosenbrock:
    s = Rosenbrock()
    msg = ctypes.create_string_buffer(512)
    assert lib.ah_rosenbrock_init(ctypes.byref(s), n, D(rtol), arr(atol, ODE_MAX), D(max_step), D(min_step), msg,
                                  512) == 0, msg.value
    return s


def integrate_grid(lib: ctypes.CDLL, ode: AhOde, y0: np.ndarray, t_out: np.ndarray, solver: Rosenbrock,
                   max_steps: float = 1e6) -> dict:
    """Rosenbrock from t_out[0] landing on each output time: states (len(t_out), n), status, message, counters."""
    n = ode.n
    y = arr(y0, n)
    t = D(t_out[0])
    Y = np.full((t_out.size, n), np.nan)
    Y[0] = y0
    count = Counters()
    msg = ctypes.create_string_buffer(512)
    status = 0
    for k in range(1, t_out.size):
        status = lib.ah_rosenbrock_integrate(ctypes.byref(solver), ctypes.byref(ode), ctypes.byref(t), y,
                                             D(t_out[k]), D(max_steps), ctypes.byref(count), msg, 512)
        if status:
            break
        Y[k] = y[:n]
    return {"Y": Y, "status": STATUS[status], "message": msg.value.decode(), "t": t.value, **count.as_dict()}


def integrate_auto(lib: ctypes.CDLL, ode: AhOde, y0: np.ndarray, t_out: np.ndarray, rtol: float, atol: np.ndarray,
                   min_step: float = 1e-6, interval_steps: float = 1e5,
                   before: Callable[[int], None] | None = None, explicit_only: bool = False) -> dict:
    """The closed loop over the stretches t_out[k] -> t_out[k + 1] with the automatic choice of
    ah_stiff_choice.h: DOP853 first, RODAS4 when the rule says so.  ``before(k)`` runs before
    stretch k (e.g. the noise of that controller sample).  Returns the states, the status, the
    method of each stretch (0 DOP853, 1 RODAS4, 2 DOP853 then RODAS4 within it), the switches and
    both methods' counters.  ``explicit_only``: DOP853 throughout (the rule not applied)."""
    n = ode.n
    dop, ros = Dop853(), rosenbrock(lib, n, rtol, atol, min_step=min_step)
    dop.rtol, dop.atol, dop.min_step, dop.max_step, dop.h = rtol, arr(atol, ODE_MAX), min_step, np.inf, np.nan
    choice = StiffChoice()
    lib.ah_stiff_choice_init(ctypes.byref(choice))
    counts = [Counters(), Counters()]
    scale = arr(atol / rtol)
    y, t = arr(y0, n), D(t_out[0])
    Y = np.full((t_out.size, n), np.nan)
    Y[0] = y0
    methods = np.full(t_out.size - 1, -1)
    msg = ctypes.create_string_buffer(512)
    status = 0
    for k in range(t_out.size - 1):
        if before is not None:
            before(k)
        methods[k] = choice.method
        while True:
            m = choice.method
            c = counts[m]
            steps0 = c.naccept
            if m == 0:
                status = lib.ah_dop853_integrate(ctypes.byref(dop), ctypes.byref(ode), ctypes.byref(t), y,
                                                 D(t_out[k + 1]), D(interval_steps), ctypes.byref(c), msg, 512)
            else:
                status = lib.ah_rosenbrock_integrate(ctypes.byref(ros), ctypes.byref(ode), ctypes.byref(t), y,
                                                     D(t_out[k + 1]), D(interval_steps), ctypes.byref(c), msg, 512)
            h = dop.h if m == 0 else ros.h
            if explicit_only:
                break
            new = lib.ah_stiff_choice_update(ctypes.byref(choice), ctypes.byref(ode), t, y, scale, status, D(h),
                                             D(c.naccept - steps0), ctypes.byref(c))
            if new != m and new == 0:
                dop.h = ros.h
            if new != m and status != 0:
                methods[k] = 2  # DOP853 gave up within the stretch, RODAS4 finished it
            if status == 0 or new == m:
                break
        if status:
            break
        Y[k + 1] = y[:n]
    return {"Y": Y, "status": STATUS[status], "message": msg.value.decode(), "t": t.value, "methods": methods,
            "switches": choice.switches, "dop853": counts[0].as_dict(), "rodas4": counts[1].as_dict()}
