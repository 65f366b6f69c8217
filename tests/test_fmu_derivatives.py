"""The native FMUs' directional and adjoint derivatives (the generated Jacobians, ah_directional.c).

* Against differences of the FMU's own outputs and state derivatives, in every interface
  (FMI 2.0 and 3.0, CoSimulation and ModelExchange), for every unknown and known: Richardson's
  extrapolation of central differences with h = 1e-6 and 5e-7 of each known's scale (a
  truncation error ~h^4 f^(5), a round-off error ~eps |f| / h) is within 1e-6 of each unknown's
  largest partial (the saturated law bends fastest: its direction turns over ~1 m of R, its |T|
  being 1e-4 of the unsaturated one); a wrong term shows at 1e-3 or more.
* The adjoint (FMI 3.0) is the transpose: v^T J for the same J to round-off.
* Used by an implicit solver: fmpy's CVode (BDF, Newton with a dense linear solver) on the
  closed loop of the two ModelExchange FMUs under the damping law, settled at z_e where the
  loop is stiff, once with CVode's difference-quotient Jacobian and once with the FMUs'
  (d der/dz + d der/du du/dz, the chain rule over the two FMUs): the same solution, fewer
  right-hand-side evaluations.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from asteroid_hover.core.components import CONTROLLER_OUTPUT_NAMES, INPUT_NAMES, STATE_SCALE
from asteroid_hover.core.dynamics import STATE_NAMES
from asteroid_hover.core.fmu_parameters import SUN_INPUT_NAMES
from asteroid_hover.core.params import Config
from fmu_driver import Instance
from test_fmu_structure import CONTROLLER, PLANT, _z_off

INTERFACES = [(v, i) for v in (2, 3) for i in ("CoSimulation", "ModelExchange")]
#: The inputs' scales for the difference steps: T [N m], F [N], the Sun's direction [-] and distance [m].
INPUT_SCALE = dict(zip((*INPUT_NAMES, *SUN_INPUT_NAMES), (0.3, 0.3, 0.3, 0.03, 0.03, 0.03, 0.1, 0.1, 0.1, 1e9)))


def _started(path, interface: str, values: dict, in_init: bool = False, states=None) -> Instance:
    """An instance at t = 1000 s with ``values`` set: in initialisation mode, or after it (then, in
    ModelExchange, at ``states`` if given)."""
    inst = Instance(path, interface)
    inst.enter_init(1000.0)
    inst.set(values)
    if not in_init:
        inst.exit_init()
        if inst.me:
            inst.set_time(1000.0)
            if states is not None:
                inst.set_states(states)
    return inst


def _off_manifold_state(config: Config) -> dict[str, float]:
    """A measured state off z_e in every block and 1e-4 off the Casimir manifold (the Casimir
    residual, a maximum of absolute values, has a kink on the manifold)."""
    z = _z_off(config)
    return {n: v * (1.0 + 1e-4 * (i % 3)) if n[0] in "abg" else v for i, (n, v) in enumerate(z.items())}


def _central(inst: Instance, unknowns: list[str], known: str, h: float) -> np.ndarray:
    states = list(STATE_NAMES[:inst.nx])
    rows = []
    if known in states:
        x = inst.states()
        for sign in (1, -1):
            xd = x.copy()
            xd[states.index(known)] += sign * h
            inst.set_states(xd)
            rows.append(inst.get(unknowns))
        inst.set_states(x)
    else:
        base = inst.value(known)
        for sign in (1, -1):
            inst.set({known: base + sign * h})
            rows.append(inst.get(unknowns))
        inst.set({known: base})
    return (rows[0] - rows[1]) / (2 * h)


def _finite_differences(inst: Instance, unknowns: list[str], knowns: list[str]) -> np.ndarray:
    """Richardson's extrapolation of central differences with h and h/2 (error ~h^4 f^(5))."""
    out = np.zeros((len(unknowns), len(knowns)))
    for j, k in enumerate(knowns):
        scale = INPUT_SCALE[k] if k in INPUT_SCALE else STATE_SCALE[STATE_NAMES.index(k)]
        h = 1e-6 * scale
        out[:, j] = (4 * _central(inst, unknowns, k, h / 2) - _central(inst, unknowns, k, h)) / 3
    return out


def _cases(config: Config):
    """(model, values, in initialisation mode, ModelExchange states)."""
    z = _off_manifold_state(config)
    plant = {f"{n[:n.index('[')]}0{n[n.index('['):]}": v for n, v in _z_off(config).items()}  # on the manifold
    plant.update(use_offsets=False, **{n: u for n, u in zip(INPUT_NAMES, [0.3, -0.2, 0.05, 0.01, 0.02, -0.015])})
    yield PLANT, plant, False, list(z.values())
    for law in (0, 1, 2, 3):
        yield CONTROLLER, {**z, "law": law}, False, None
    yield CONTROLLER, {**z, "law": 2, "max_torque": 1e-4, "max_force": 1e-5}, False, None  # the limits bind
    yield CONTROLLER, {**z, "law": 3}, True, None   # law 3 before its first step: x follows the measurement


@pytest.mark.parametrize("version,interface", INTERFACES)
def test_directional_derivatives_equal_differences(native_fmus, version, interface):
    for model, values, in_init, states in _cases(Config()):
        if interface == "ModelExchange" and values.get("law") == 3:
            continue  # ModelExchange runs laws 0-2
        inst = _started(native_fmus[version][model], interface, values, in_init, states)
        try:
            md = inst.md
            unknowns = [v.name for v in md.modelVariables if v.causality == "output" or v.derivative is not None]
            knowns = [v.name for v in md.modelVariables if v.causality == "input"] + list(STATE_NAMES[:inst.nx])
            J = inst.jacobian(unknowns, knowns)
            F = _finite_differences(inst, unknowns, knowns)
            scale = np.maximum(np.abs(F).max(axis=1, keepdims=True), 1e-300)
            err = np.abs(J - F) / scale
            worst = np.unravel_index(err.argmax(), err.shape)
            assert err.max() <= 1e-6, (model, values.get("law"), unknowns[worst[0]], knowns[worst[1]], err.max())
            assert np.any(J != 0.0)
            if version == 3:  # the adjoint: v^T J
                v = np.linspace(-1.0, 2.0, len(unknowns))
                assert inst.adjoint(unknowns, knowns, v) == pytest.approx(v @ J, rel=1e-12, abs=1e-12 * np.abs(
                    v) @ np.abs(J).max(axis=1))
        finally:
            inst.close()


@pytest.mark.parametrize("version", [2, 3])
def test_a_parameter_or_the_time_as_a_known_is_an_error(native_fmus, version):
    inst = _started(native_fmus[version][PLANT], "ModelExchange", {})
    try:
        knowns = ["mass"] + (["time"] if version == 3 else [])
        for k in knowns:
            with pytest.raises(FMICallException):
                inst.derivative(["der(P[1])"], [k], [1.0])
            assert f"{k} is not a known" in inst.log[-1], inst.log[-1]
        with pytest.raises(FMICallException):
            inst.derivative(["mass"], ["T[1]"], [1.0])
        assert "mass is not an unknown" in inst.log[-1]
        with pytest.raises(FMICallException):  # a non-finite seed
            inst.derivative(["der(Pi[1])"], ["T[1]"], [float("nan")])
    finally:
        inst.close()


@pytest.mark.parametrize("version", [2, 3])
def test_a_derivative_query_changes_no_state(native_fmus, version):
    """Law 3 after initialisation: its observers start from the first measurement the outputs
    see; a directional derivative asked before that does not start them (the outputs at a later
    measurement are bit-equal to those of an instance never asked)."""
    config = Config()
    z, z_later = _z_off(config), _off_manifold_state(config)
    z_later = {n: v * 1.001 if n[0] not in "abg" else z[n] for n, v in z_later.items()}  # on the manifold
    outputs = []
    for ask in (False, True):
        inst = _started(native_fmus[version][CONTROLLER], "CoSimulation", {**z, "law": 3})
        try:
            if ask:
                inst.jacobian(list(CONTROLLER_OUTPUT_NAMES[:6]), list(STATE_NAMES))
            inst.set(z_later)
            outputs.append(inst.get(list(CONTROLLER_OUTPUT_NAMES)))
        finally:
            inst.close()
    assert np.all(np.isfinite(outputs[0]))
    assert np.array_equal(outputs[0], outputs[1])


@pytest.mark.parametrize("version", [2, 3])
def test_invalid_parameters_are_an_error_that_names_them(native_fmus, version):
    inst = _started(native_fmus[version][CONTROLLER], "CoSimulation", {**_z_off(Config()), "law": 7}, in_init=True)
    try:
        with pytest.raises(FMICallException):
            inst.derivative([CONTROLLER_OUTPUT_NAMES[0]], [STATE_NAMES[0]], [1.0])
        assert "directional derivative: invalid parameter: law" in inst.log[-1], inst.log[-1]
    finally:
        inst.close()


# ----------------------------------------------------------------------------- an implicit solver
class ClosedLoop:
    """The plant and the controller, both ModelExchange, as one ODE x' = der(x, u(x)) for CVode."""

    def __init__(self, plant: Instance, controller: Instance) -> None:
        self.plant, self.ctrl = plant, controller
        self.rhs_calls = 0
        self.jacobians = 0
        self.x = plant.states()

    def derivatives(self, t: float, x: np.ndarray) -> np.ndarray:
        self.rhs_calls += 1
        self._at(t, x)
        return self.plant.get([f"der({n})" for n in STATE_NAMES])

    def _at(self, t: float, x: np.ndarray) -> None:
        self.plant.set_time(t)
        self.ctrl.set_time(t)
        self.plant.set_states(x)
        self.ctrl.set_reals(list(STATE_NAMES), x)
        self.plant.set_reals(list(INPUT_NAMES), self.ctrl.get(list(CONTROLLER_OUTPUT_NAMES[:6])))

    def jacobian(self, t: float, x: np.ndarray) -> np.ndarray:
        """d der/dz + d der/du du/dz from the two FMUs' directional derivatives."""
        self.jacobians += 1
        self._at(t, x)
        der = [f"der({n})" for n in STATE_NAMES]
        a = self.plant.jacobian(der, list(STATE_NAMES))
        b = self.plant.jacobian(der, list(INPUT_NAMES))
        k = self.ctrl.jacobian(list(INPUT_NAMES), list(STATE_NAMES))
        return a + b @ k


def _cvode(loop: ClosedLoop, t0: float, t1: float, n_out: int, with_jacobian: bool, rtol: float) -> np.ndarray:
    from fmpy.sundials import CVodeSolver
    from fmpy.sundials.libraries import sundials_cvode, sundials_sunmatrixdense
    from fmpy.sundials.nvector_serial import NV_DATA_S
    from fmpy.sundials.sundials_nvector import N_Vector

    def get_x(px, n):
        np.ctypeslib.as_array(px, (n,))[:] = loop.x

    def set_x(px, n):
        loop.x = np.ctypeslib.as_array(px, (n,)).copy()

    def get_dx(px, n):
        np.ctypeslib.as_array(px, (n,))[:] = loop.derivatives(loop.t, loop.x)

    def set_time(t):
        loop.t = t

    def nominals(px, n):
        np.ctypeslib.as_array(px, (n,))[:] = STATE_SCALE

    class _Input:
        def apply(self, t):
            pass

    loop.t = t0
    solver = CVodeSolver(nx=18, nz=0, get_x=get_x, set_x=set_x, get_dx=get_dx, get_z=lambda *a: None,
                         get_nominals=nominals, set_time=set_time, input=_Input(), startTime=t0,
                         relativeTolerance=rtol, maxNumSteps=100000)
    if with_jacobian:
        data = sundials_sunmatrixdense.SUNDenseMatrix_Data
        data.restype = ctypes.POINTER(ctypes.c_double)
        data.argtypes = [ctypes.c_void_p]
        # CVLsJacFn(t, y, fy, Jac, user_data, tmp1, tmp2, tmp3)
        jac_fn = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_double, N_Vector, N_Vector, ctypes.c_void_p,
                                  ctypes.c_void_p, N_Vector, N_Vector, N_Vector)

        def jac(t, y, fy, matrix, user, t1_, t2_, t3_):
            x = np.ctypeslib.as_array(NV_DATA_S(y), (18,)).copy()
            column_major = np.ctypeslib.as_array(data(matrix), (18, 18))  # [column][row]
            column_major[:, :] = loop.jacobian(t, x).T
            return 0

        solver.jac_ = jac_fn(jac)  # kept alive with the solver
        set_jac = sundials_cvode.CVodeSetJacFn
        set_jac.argtypes = [ctypes.c_void_p, jac_fn]
        assert set_jac(solver.cvode_mem, solver.jac_) == 0
    out = []
    for t_next in np.linspace(t0, t1, n_out + 1)[1:]:
        _, _, t = solver.step(loop.t, t_next)
        loop.t = t
        out.append(loop.x.copy())
    return np.array(out)


@pytest.mark.parametrize("version", [2, 3])
def test_cvode_with_the_fmus_jacobian_needs_fewer_rhs_calls(native_fmus, version):
    """The damping law (docs/control_laws.md), settled at z_e over 1e6 s (stiff: docs/simulation.md):
    CVode with the FMUs' Jacobian against its own difference quotients (18 right-hand sides per
    Jacobian).  Both runs agree to CVode's tolerance (rtol 1e-8: 1e-5 of the block scales)."""
    runs = {}
    for with_jac in (False, True):
        plant = _started(native_fmus[version][PLANT], "ModelExchange", {}, False)
        ctrl = _started(native_fmus[version][CONTROLLER], "ModelExchange", {"law": 2}, False)
        try:
            loop = ClosedLoop(plant, ctrl)
            z = _cvode(loop, 1000.0, 1e6, 10, with_jac, 1e-8)
            runs[with_jac] = (z, loop.rhs_calls, loop.jacobians)
        finally:
            plant.close()
            ctrl.close()
    (z0, n0, _), (z1, n1, jacs) = runs[False], runs[True]
    assert np.abs(z1 - z0).max(axis=0) / STATE_SCALE == pytest.approx(0.0, abs=1e-5)
    assert jacs > 0
    assert n1 < n0, (n1, n0)
    print(f"FMI {version}.0: right-hand sides {n0} without, {n1} with the Jacobian ({jacs} evaluations)")
