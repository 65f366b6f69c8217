"""ctypes views of the compiled engine's stiff numerics for tests/test_stiff.py: RODAS4 and the
explicit/stiff choice (``ah_rosenbrock.h``, ``ah_stiff_choice.h``) on ODEs given as Python
callbacks, and the closed loop of one case of the real engine (``ah_loop_derivatives`` of
``ah_loop.c``: its right-hand side and analytic Jacobian at any (t, y)).  The library is the
compiled engine's own (:func:`asteroid_hover.compiled.library.library`).
"""

from __future__ import annotations

import ctypes
from typing import Callable

import numpy as np

from asteroid_hover.compiled import library as L
from asteroid_hover.compiled.loop import _cases, plant_constants
from asteroid_hover.core.controllers import HoveringController
from asteroid_hover.core.dynamics import Model
from asteroid_hover.core.sensing import N_NOISE, Sensors, scaled_noise, sensed_components

D = ctypes.c_double
P = ctypes.POINTER(D)
ODE_MAX = L.ODE_MAX
FUN = ctypes.CFUNCTYPE(None, ctypes.c_void_p, D, P, P)
JAC = ctypes.CFUNCTYPE(None, ctypes.c_void_p, D, P, P)
STATUS = {0: "ok", 1: "collapse", 2: "budget", 3: "nonfinite"}


class AhOde(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("fun", ctypes.c_void_p), ("jac", ctypes.c_void_p), ("ctx", ctypes.c_void_p)]


class Rosenbrock(ctypes.Structure):
    _fields_ = [("rtol", D), ("atol", D * ODE_MAX), ("max_step", D), ("min_step", D), ("h", D), ("h_prev", D),
                ("err_prev", D)]


class Radau(ctypes.Structure):
    """ah_radau.h's AhRadau."""
    _fields_ = [("rtol", D), ("atol", D * ODE_MAX), ("max_step", D), ("min_step", D), ("newton_tol", D), ("h", D),
                ("h_prev", D), ("err_prev", D), ("J", D * (ODE_MAX * ODE_MAX)), ("jac", ctypes.c_int),
                ("m", ctypes.c_int), ("lu_h", D), ("lu_re", D * (ODE_MAX * ODE_MAX)),
                ("lu_cr", D * (ODE_MAX * ODE_MAX)), ("lu_ci", D * (ODE_MAX * ODE_MAX)),
                ("piv_re", ctypes.c_int * ODE_MAX), ("piv_c", ctypes.c_int * ODE_MAX), ("t_old", D), ("h_old", D),
                ("t_q", D), ("y_old", D * ODE_MAX), ("q", (D * ODE_MAX) * 3), ("have_q", ctypes.c_int)]


#: ah_stiff_choice.h's power iterations from a cold start.
POWER_ITERATIONS = 40
I = ctypes.c_int


class StiffChoice(ctypes.Structure):
    """ah_stiff_choice.h's AhStiffChoice."""
    _fields_ = [("method", I), ("stiff", I), ("nonstiff", I), ("needed", I), ("hits", I)] + \
        [(name, D) for name in ("since_check", "run_time", "run_attempts", "explicit_h", "stiff_time",
                                "stiff_attempts", "stiff_steps", "window_time", "window_attempts", "pay_h",
                                "stiff_h", "pay_time", "pay_attempts", "switches", "sigma", "rho")] + \
        [("scale", D * ODE_MAX), ("v", D * ODE_MAX), ("have_v", I), ("n", I), ("used_stiff", I), ("held", I)]


def library() -> ctypes.CDLL:
    """The compiled engine's library with the return types of the stiff functions set (skip without cc)."""
    lib = L.library()
    if lib is None:
        import pytest
        pytest.skip("no C compiler: the compiled engine is not available")
    lib.ah_spectral_radius.restype = D
    for name in ("ah_rosenbrock_integrate", "ah_rosenbrock_init", "ah_radau_integrate", "ah_radau_init",
                 "ah_stiff_choice_explicit_step",
                 "ah_stiff_choice_stiff_step", "ah_stiff_choice_restart", "ah_closed_loop_jacobian"):
        getattr(lib, name).restype = ctypes.c_int
    return lib


def arr(values, n: int | None = None) -> ctypes.Array:
    values = np.asarray(values, dtype=float).ravel()
    return (D * (n or values.size))(*values.tolist())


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
    """One case of the compiled engine's closed loop: the true ``plant``, the nominal ``ctrl``; with
    ``sensed=True`` the controller reads the dispersed spacecraft's sensors (core.sensing) with the
    noise ``normals * sigma`` (held: :meth:`set_noise`), else the plant's state."""

    def __init__(self, lib: ctypes.CDLL, plant: Model, ctrl: HoveringController, sensed: bool = False,
                 sigma: np.ndarray | None = None) -> None:
        self.lib, self.plant, self.ctrl = lib, plant, ctrl
        self.sensors = Sensors(ctrl.model, [plant], np.zeros(1, dtype=np.uint64), sigma,
                               None if sigma is None else np.array([0.0, 1.0])) if sensed else None
        self.data = None if self.sensors is None else self.sensors.data[0]
        self.sigma = np.zeros(N_NOISE) if sigma is None else np.asarray(sigma, dtype=float)
        self.case = _cases(ctrl, [plant], plant_constants([plant]), np.zeros((1, 18)), self.sensors)
        self.normals = np.zeros(N_NOISE)
        self.n = 20 + ctrl.n_states

    def set_noise(self, normals: np.ndarray) -> None:
        """The noise normals of the controller sample that starts now (held until the next call)."""
        self.normals = np.asarray(normals, dtype=float)

    def measure(self, t: float, z: np.ndarray) -> np.ndarray:
        """What the controller reads (core.sensing.sensed_components, as the generated ah_sensed_state)."""
        if self.sensors is None:
            return z
        d = self.data
        noise = scaled_noise(self.normals, self.sigma) if np.any(self.sigma) else None
        return np.array(sensed_components(np.asarray(z, dtype=float).tolist(), d[0:3], d[3], d[4:7], d[7], noise))

    def y0(self, z0: np.ndarray) -> np.ndarray:
        """[z0, 0, 0, x0] with the robust law's states from the first reading."""
        return np.r_[z0, 0.0, 0.0, self.ctrl.initial_state(self.measure(0.0, z0))]

    def _eval(self, t: float, y: np.ndarray, jac: bool) -> np.ndarray:
        out = np.empty(self.n * self.n if jac else self.n)
        normals, yy = np.ascontiguousarray(self.normals), np.ascontiguousarray(y, dtype=float)
        p = L.pointer(out)
        assert self.lib.ah_loop_derivatives(self.case, L.pointer(normals), t, L.pointer(yy), None if jac else p,
                                            p if jac else None) == self.n
        return out.reshape(self.n, self.n) if jac else out

    def fun(self, t: float, y: np.ndarray) -> np.ndarray:
        return self._eval(t, y, False)

    def jac(self, t: float, y: np.ndarray) -> np.ndarray:
        return self._eval(t, y, True)


def _initialised(lib: ctypes.CDLL, method: str, s: ctypes.Structure, n: int, rtol: float, atol: np.ndarray,
                 max_step: float, min_step: float) -> ctypes.Structure:
    """``s`` set up by ``ah_<method>_init`` (asserted to succeed)."""
    msg = ctypes.create_string_buffer(512)
    init = getattr(lib, f"ah_{method}_init")
    assert init(ctypes.byref(s), n, D(rtol), arr(atol, ODE_MAX), D(max_step), D(min_step), msg, 512) == 0, msg.value
    return s


def rosenbrock(lib: ctypes.CDLL, n: int, rtol: float, atol: np.ndarray, max_step: float = np.inf,
               min_step: float = 1e-9) -> Rosenbrock:
    return _initialised(lib, "rosenbrock", Rosenbrock(), n, rtol, atol, max_step, min_step)


def radau(lib: ctypes.CDLL, n: int, rtol: float, atol: np.ndarray, max_step: float = np.inf,
          min_step: float = 1e-9) -> Radau:
    return _initialised(lib, "radau", Radau(), n, rtol, atol, max_step, min_step)


def integrate_grid(lib: ctypes.CDLL, ode: AhOde, y0: np.ndarray, t_out: np.ndarray, solver: Rosenbrock | Radau,
                   max_steps: float = 1e6) -> dict:
    """RODAS4 or Radau (by the solver's type) from t_out[0] landing on each output time: states
    (len(t_out), n), status, message, counters."""
    n = ode.n
    y = arr(y0, n)
    t = D(t_out[0])
    Y = np.full((t_out.size, n), np.nan)
    Y[0] = y0
    count = L.Counters()
    msg = ctypes.create_string_buffer(512)
    status = 0
    integrate = lib.ah_radau_integrate if isinstance(solver, Radau) else lib.ah_rosenbrock_integrate
    for k in range(1, t_out.size):
        status = integrate(ctypes.byref(solver), ctypes.byref(ode), ctypes.byref(t), y, D(t_out[k]), D(max_steps),
                           ctypes.byref(count), msg, 512)
        if status:
            break
        Y[k] = y[:n]
    return {"Y": Y, "status": STATUS[status], "message": msg.value.decode(), "t": t.value,
            **{k: getattr(count, k) for k, _ in count._fields_}}


def van_der_pol():
    """(f, J) of Van der Pol with mu = 1e3 in Hairer's scaling (eps = 1 / mu^2), t in [0, 2]."""
    eps = 1e-6
    return (lambda t, y: [y[1], ((1 - y[0] ** 2) * y[1] - y[0]) / eps],
            lambda t, y: [[0.0, 1.0], [(-2 * y[0] * y[1] - 1) / eps, (1 - y[0] ** 2) / eps]])


def check_budgets_and_messages(lib: ctypes.CDLL, method: str) -> ctypes.Array:
    """The step budget, a step-size collapse and a non-finite derivative of ``method`` ("rosenbrock" or
    "radau"): each a status, a message naming it, and the last accepted point kept; a call ending before
    its start refused.  Returns the message buffer for the caller's own checks."""
    make = {"rosenbrock": rosenbrock, "radau": radau}[method]
    f, j = van_der_pol()
    ode = Ode(2, f, j)
    msg = ctypes.create_string_buffer(512)
    for kwargs, steps, status, words in (({}, 5, "budget", "more than 5 steps"),
                                         ({"min_step": 0.5}, 1e6, "collapse", "below min_step")):
        s = make(lib, 2, 1e-6, np.full(2, 1e-6), **kwargs)
        r = integrate_grid(lib, ode.ode, np.array([2.0, -0.66]), np.array([0.0, 2.0]), s, max_steps=steps)
        assert r["status"] == status and words in r["message"], r
        assert 0.0 <= r["t"] < 2.0
    bad = Ode(1, lambda t, y: [np.nan if t > 0.5 else -y[0]], lambda t, y: [[-1.0]])
    s = make(lib, 1, 1e-6, np.array([1e-6]))
    r = integrate_grid(lib, bad.ode, np.array([1.0]), np.array([0.0, 1.0]), s)
    assert r["status"] == "nonfinite" and "non-finite" in r["message"] and r["t"] <= 0.5
    t = D(1.0)
    assert getattr(lib, f"ah_{method}_integrate")(ctypes.byref(s), ctypes.byref(bad.ode), ctypes.byref(t), arr([1.0]),
                                                  D(0.5), D(10), None, msg, 512) == -1 and t.value == 1.0
    assert msg.value.decode() == "t1 = 0.5 s is before t = 1 s (or not a number)"
    return msg
