"""HoveringController: the paper's hovering controller as an FMI 2.0 co-simulation slave.

A thin wrapper over :class:`asteroid_hover.core.components.ControllerComponent`
(:class:`asteroid_hover.core.controllers.HoveringController`): potential shaping
(eqs 41-48) plus an energy-dissipation law (``law``: 0 none, 1 the paper's
scheduled law eqs 68-69, 2 linear damping, 3 the robust law), about the relative
equilibrium z_e that it computes itself from the same asteroid and spacecraft
parameters as the plant.  It has direct feedthrough: the outputs T, F and the
monitored F_C - F_C(z_e) at the current communication point depend on the inputs
(the 18 state components) set at that point.  ``doStep`` advances the time that the
paper's gain schedule eta13(t) uses and, for law 3, integrates the observers' eight
internal states over the step with the inputs held (they start from the first
measurement after initialisation); getFMUstate/setFMUstate and the serialised state
carry them bit for bit.

Built into ``HoveringController.fmu`` by :func:`asteroid_hover.fmu.build.build_fmus`,
which bundles asteroid_hover.core under a unique name and sets ``_BUNDLED_PACKAGE``.

Failures never raise into pythonfmu (see :mod:`slave_base`): invalid parameters are
logged with status Error when the FMU leaves initialisation and every following
``doStep`` returns fmi2Discard; non-finite inputs, or a control law without a finite
value (an overflowing input, the gain schedule overflowing late in a run), give
outputs that read as 0 with a logged Error and a discarded step; ``doStep`` also
discards a step into a time where the scheduled law (law 1) has no finite value, and a
step whose observers (law 3) would need more RK4 sub-steps than the step budget
(:func:`~asteroid_hover.core.components.step_budget`).  The native controller FMU
reports each of these with the same status class and the same words.  An input state off
the Casimir manifold by more than :data:`OFF_MANIFOLD` (no measurement: e.g. the
all-zero initial connector values of fmpy's SSP runner) gives T = F = 0 (and
energy_error 0) and one logged Warning.
"""

from __future__ import annotations

import importlib
import math
import sys
import traceback
from pathlib import Path

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Initial, Fmi2Variability
from pythonfmu.enums import Fmi2Status

# Replaced at build time by the unique name of the FMU's copy of asteroid_hover.core
# (see asteroid_hover.fmu.build).
_BUNDLED_PACKAGE = None


def _import_package():
    """The bundle modules this slave uses: the FMU's own copy of :mod:`asteroid_hover.core`.

    The bundle's name is unique to its content, so it cannot collide with an
    ``asteroid_hover`` the host imported, nor with another build's bundle
    (pythonfmu issue 228: modules are cached by name per process).  Both slaves
    need this bootstrap before the bundle (and its shared :mod:`slave_base`) exists.
    """
    if _BUNDLED_PACKAGE is None:
        raise ImportError("this slave source runs only inside an FMU: build it with `asteroid-hover build-fmus`")
    here = Path(__file__).resolve().parent
    if not sys.path or sys.path[0] != str(here):
        sys.path.insert(0, str(here))
    try:
        pkg = importlib.import_module(_BUNDLED_PACKAGE)
        # Same hash, same code: if another extraction of this build was imported first
        # (and perhaps deleted since), let its submodules also load from ours.
        own = str(here / _BUNDLED_PACKAGE)
        if own not in pkg.__path__:
            pkg.__path__.append(own)
        importlib.import_module("scipy.optimize")  # the model solves eq 16 with it (imported where it solves)
        return [importlib.import_module(f"{_BUNDLED_PACKAGE}.{sub}") for sub in _MODULES]
    except ImportError as exc:
        # No FMI logger exists yet (the class is being loaded): say it on stderr, which a
        # host shows even when it reports only that it could not instantiate, and in the error.
        message = (f"{Path(__file__).stem}: the Python running this FMU ({sys.executable}, Python "
                   f"{sys.version.split()[0]}) cannot import {exc.name or 'a module'!r}, which the model "
                   f"needs ({exc}). The FMU needs numpy and scipy importable by that Python; a native "
                   "(non-Python) importer also needs LD_PRELOAD and PYTHONPATH: see the FMU's "
                   "documentation/index.html or run `asteroid-hover doctor`.")
        print(message, file=sys.stderr, flush=True)
        raise ImportError(message, name=exc.name) from exc


_MODULES = ("params", "dynamics", "controllers", "components", "fmu_parameters", "slave_base")
params, dynamics, controllers, components, fmu_parameters, slave_base = _import_package()
try:
    slave_base.finalize_python_before_library_teardown(Path(__file__).resolve().parents[1])
except Exception:  # never let this stop the FMU from loading
    pass

TypedReal, TypedInteger = slave_base.TypedReal, slave_base.TypedInteger

#: The paper's gains (eq 66) by parameter name; the other diagonal gains of eqs 45-48 are zero.
PAPER_GAINS = {f"eta{k}": value for k, value in params.PAPER_GAINS.items()}
#: Off-manifold threshold of the input state (see components.OFF_MANIFOLD).
OFF_MANIFOLD = components.OFF_MANIFOLD


class HoveringController(slave_base.SlaveBase):
    """Potential shaping plus energy dissipation about a relative equilibrium (eqs 28-48, 68-72)."""

    author = "asteroid-hover"
    description = ("Hovering controller of Wang & Xu: potential shaping (eqs 41-48) plus energy "
                   "dissipation (the paper's scheduled law eqs 68-69, or linear damping), about the "
                   "relative equilibrium z_e it computes from the asteroid and spacecraft parameters; "
                   "inputs the 18-component plant state, outputs the control torque T and force F "
                   "(body frame) and the energy error F_C - F_C(z_e).")
    license = "MIT"
    component_kind = "the controller"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=2e5, step_size=1.0)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.version = getattr(sys.modules[components.__package__], "__version__", None)
        # Defaults: the paper's gains and law on the default body, no actuator limits.
        defaults = params.Config(shaping=params.Shaping.from_etas(**PAPER_GAINS))
        p = {**fmu_parameters.controller_values(defaults, "paper"), "max_torque": 0.0, "max_force": 0.0}
        self._p = p
        self._start_time = 0.0
        self._time = 0.0
        self._phase = slave_base.PHASE_INSTANTIATED
        self._component = None
        self._built_from = None
        self._failure = None
        self._input_error = None
        self._warned_off_manifold = False
        self._out = None
        # Inputs start at z_e of the default parameters: zero control at start.
        self._z = self._default_inputs()
        self._register_all()
        self._real_accessors()

    # ----------------------------------------------------------------- variables
    def _register_all(self):
        R, I = TypedReal, TypedInteger
        self._register_body_parameters("relative equilibrium z_e to hover at: asteroid axis 0 = +u, "
                                       "1 = -u, 2 = +v, 3 = -v (outer root of eq 16)")
        for name, (dtype, text) in fmu_parameters.GAIN_PARAMETERS.items():
            self._param(name, R, text, declared_type=dtype)
        self._param("law", I, "energy dissipation law: 0 = potential shaping only, 1 = the paper's scheduled "
                    "law (eqs 68-69, full law eqs 71-72), 2 = shaping plus linear damping "
                    "T = -D_w w_rel, F = -D_v v_rel, 3 = the robust law (damping on rates formed with an "
                    "omega_T estimate, hover feedforward, disturbance observers; internal states)", min=0, max=3)
        self._param("eta13_base", R, "law 1: gain eta13 at t = 0 (< 0); the schedule is eta13(t) = eta13_base "
                    "eta13_growth^(t / eta13_time); torque = eta13 (F_C - F_C(z_e)) w/|w| [N m per J], force "
                    "likewise [N per J]", declared_type="EnergyGain", max=0.0)
        self._param("eta13_growth", R, "law 1: growth factor of |eta13| per eta13_time (the paper: 1.6)",
                    declared_type="Dimensionless", min=0.0)
        self._param("eta13_time", R, "law 1: time constant of the gain schedule (the paper: 1e4 s)",
                    declared_type="Time", min=0.0)
        self._param("epsilon", R, "law 1: regularisation of the unit vectors v/sqrt(|v|^2 + e^2) with "
                    "e = epsilon omega_T (angular) and e = epsilon omega_T R_e (linear); 0 = the paper's "
                    "exact (discontinuous) law", declared_type="Dimensionless", min=0.0)
        for i in range(3):
            self._param(f"damping_w[{i + 1}]", R, f"law 2: angular damping D_w, diagonal entry {i + 1} (>= 0)",
                        declared_type="AngularDamping", min=0.0)
        for i in range(3):
            self._param(f"damping_v[{i + 1}]", R, f"law 2: linear damping D_v, diagonal entry {i + 1} (>= 0)",
                        declared_type="LinearDamping", min=0.0)
        for i in range(3):
            self._param(f"robust_damping_w[{i + 1}]", R, f"law 3: angular damping D_w, diagonal entry {i + 1} "
                        "(>= 0)", declared_type="AngularDamping", min=0.0)
        for i in range(3):
            self._param(f"robust_damping_v[{i + 1}]", R, f"law 3: linear damping D_v, diagonal entry {i + 1} "
                        "(>= 0)", declared_type="LinearDamping", min=0.0)
        self._param("observer_l1", R, "law 3: omega_T observer gain l1 (> 0; error s^2 + l1 s + l2)",
                    declared_type="ObserverRate", min=0.0)
        self._param("observer_l2", R, "law 3: omega_T observer gain l2 (> 0)", declared_type="ObserverRate2",
                    min=0.0)
        self._param("dob_torque", R, "law 3: bandwidth of the residual-torque observer (> 0)",
                    declared_type="ObserverRate", min=0.0)
        self._param("dob_force", R, "law 3: bandwidth of the residual-force observer (> 0)",
                    declared_type="ObserverRate", min=0.0)
        self._param("max_torque", R, "actuator limit on |T| (the vector is scaled down, direction kept); "
                    "0 = unlimited", declared_type="Torque", min=0.0)
        self._param("max_force", R, "actuator limit on |F| (the vector is scaled down, direction kept); "
                    "0 = unlimited", declared_type="Force", min=0.0)

        for k, name in enumerate(dynamics.STATE_NAMES):
            block, idx = name.split("[")
            dtype, text = slave_base.STATE_DOC[block]
            self.register_variable(TypedReal(
                name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                description=f"measured plant state: {text}, component {idx[0]}", declared_type=dtype,
                getter=lambda k=k: self._z[k], setter=lambda v, k=k: self._set_input(k, v)))

        outputs = {}
        for i in range(3):
            outputs[f"T[{i + 1}]"] = ("Torque", f"control torque T_C = T_C1 + T_C2 (eq 71), body frame, "
                                      f"component {i + 1}")
        for i in range(3):
            outputs[f"F[{i + 1}]"] = ("Force", f"control force F_C = F_C1 + F_C2 (eq 72), body frame, "
                                      f"component {i + 1}")
        outputs["energy_error"] = ("Energy", "F_C(z) - F_C(z_e): modified energy (eq 36) above its "
                                   "equilibrium value; conserved by shaping, driven to 0 by dissipation")
        assert tuple(outputs) == components.CONTROLLER_OUTPUT_NAMES
        for name, (dtype, text) in outputs.items():
            self.register_variable(TypedReal(
                name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.calculated, description=text, declared_type=dtype,
                getter=(self._energy_error if name == "energy_error" else lambda name=name: self._outputs()[name])))

    def _invalidate(self):
        self._out = None

    def _set_input(self, k, value):
        self._z[k] = value
        self._out = None

    # ----------------------------------------------------------------- building
    def _default_inputs(self):
        try:
            return self._build(dict(self._p)).controller.equilibrium.z_e.tolist()
        except Exception:
            return [0.0] * 18

    def _build(self, p):
        """HoveringController and ControllerComponent from parameter values p.

        Raises ParameterError (or ValueError) with a message naming the parameter.
        """
        fmu_parameters.check_parameters(fmu_parameters.CONTROLLER_RULES, p)
        config = fmu_parameters.controller_config(p)
        setup = self._setup(config)
        limits = {key: float(p[key]) if float(p[key]) > 0.0 else math.inf for key in ("max_torque", "max_force")}
        ctrl = controllers.HoveringController(setup.model, setup.equilibrium, config.shaping, config.dissipation,
                                             **limits)
        return components.ControllerComponent(ctrl)

    # ----------------------------------------------------------------- FMI (hooks of SlaveBase)
    def _on_setup_experiment(self, start_time):
        self._start_time = start_time
        self._time = start_time
        self._out = None  # the outputs follow the time (the schedule eta13)

    def _on_exit_initialization(self):
        if self._component is not None:
            self._component.reset_states()  # law 3: the observers start from the first measurement
        self._time = self._start_time
        self._out = None

    def _on_do_step(self, t, h):
        # the outputs at this communication point must have had a value
        out = self._outputs()
        if not all(math.isfinite(out[n]) for n in components.INPUT_NAMES):
            self._error("doStep", f"{self._input_error} at t = {t:.9g} s; step discarded")
            return False
        if dynamics.casimir_residual_components(*self._z[3:12]) <= OFF_MANIFOLD:  # a measurement
            comp = self._component
            comp.set_inputs(self._z)
            if comp.controller.dissipation.law == "paper":  # never into a time where the scheduled law has no value
                try:
                    u = comp.read_outputs(t + h).tolist()
                except ArithmeticError:  # the gain schedule eta13 overflowing
                    u = [math.nan]
                if not all(map(math.isfinite, u)):
                    self._error("doStep", f"the control law has no finite value at t = {t + h:.9g} s; step discarded")
                    return False
            try:  # law 3: the observers over the step
                comp.do_step(t, h)
            except ValueError as exc:  # over the step budget, or the states became non-finite: nothing changed
                self._error("doStep", f"{exc}; step discarded")
                return False
        self._time = t + h
        self._out = None
        return True

    def _check_inputs(self):
        for name, v in zip(dynamics.STATE_NAMES, self._z):
            if not math.isfinite(v):
                return f"non-finite input {name} = {v!r}"
        return None

    def _outputs(self):
        """T, F (and energy_error, computed when read) for the inputs at the current time.

        ``self._input_error`` says why they have no value (non-finite inputs, a control law
        without a finite value: then none of them has one); an input off the Casimir manifold
        is no measurement: T = F = 0, energy_error 0, and one Warning an instance.
        """
        out = self._out
        if out is None:
            comp = self._ensure_component() if self._phase != slave_base.PHASE_STEPPING else self._component
            if comp is not None:
                error = self._check_inputs()
                if error is None and (residual := dynamics.casimir_residual_components(*self._z[3:12])) > OFF_MANIFOLD:
                    if not self._warned_off_manifold:  # once per instance
                        self.log(f"{self.instance_name}: the input state is off the Casimir manifold by "
                                 f"{residual:.3g} (> {OFF_MANIFOLD}) at t = {self._time:.9g} s: "
                                 "not a measurement; T = F = 0 until a valid state arrives", Fmi2Status.warning)
                        self._warned_off_manifold = True
                    out = dict.fromkeys(components.CONTROLLER_OUTPUT_NAMES, 0.0)  # energy_error too
                elif error is None:
                    try:
                        if self._phase != slave_base.PHASE_STEPPING:
                            comp.reset_states()  # law 3: before the first step the states follow the inputs
                        comp.set_inputs(self._z)
                        u = comp.read_outputs(self._time).tolist()
                    except ArithmeticError:  # e.g. the gain schedule overflowing
                        u = [math.nan]
                    if all(map(math.isfinite, u)):
                        out = dict(zip(components.INPUT_NAMES, u))
                        out["energy_error"] = None  # computed when read: the loop reads only T, F
                    else:
                        error = "the control law has no finite value"
                self._input_error = error
            if out is None:
                out = dict.fromkeys(components.CONTROLLER_OUTPUT_NAMES, math.nan)
            self._out = out
        return out

    def _energy_error(self):
        out = self._outputs()
        if out["energy_error"] is None:
            out["energy_error"] = math.nan
            try:
                out["energy_error"] = self._component.energy_error()
            except Exception:
                self._error("getReal", f"cannot evaluate F_C:\n{traceback.format_exc()}")
        return out["energy_error"]

    # ----------------------------------------------------------------- FMU state (hooks of SlaveBase)
    def _state(self):
        return {
            "params": dict(self._p), "inputs": list(self._z), "time": self._time,
            "start_time": self._start_time, "phase": self._phase, "failure": self._failure,
            "built": self._component is not None and self._built_from == self._p,
            "component": None if self._component is None else self._component.get_state(),
        }

    def _check_state(self, state):
        numbers = slave_base.numbers
        if not numbers(state.get("inputs"), 18, finite=False):
            return "malformed inputs"
        if not numbers([state.get("time"), state.get("start_time")], 2):
            return "malformed time"
        if not isinstance(state.get("built"), bool):
            return "malformed built flag"
        comp = state.get("component")
        n = len(controllers.ROBUST_STATE_NAMES) if state["params"].get("law") == controllers.LAW_CODES["robust"] else 0
        if comp is not None and not (isinstance(comp, dict) and numbers(comp.get("inputs"), 18, finite=False)
                                     and (comp.get("states") is None or numbers(comp.get("states"), n))):
            return f"malformed controller states (law {state['params'].get('law')} has {n})"
        return None

    def _restore(self, state):
        self._p = dict(state["params"])
        self._z = [float(v) for v in state["inputs"]]
        self._time = float(state["time"])
        self._start_time = float(state["start_time"])
        self._phase = state["phase"]
        self._input_error = None
        self._out = None
        if not state["built"]:
            self._component, self._built_from, self._failure = None, None, state["failure"]
            return
        if self._ensure_component() is None:
            self._error("setFMUstate", f"cannot restore the FMU state: {self._failure}")
        elif state.get("component") is not None:  # the observers' states (law 3), bit for bit
            self._component.set_state(state["component"])

