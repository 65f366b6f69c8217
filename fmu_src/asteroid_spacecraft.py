"""AsteroidSpacecraft: the asteroid-spacecraft plant as an FMI 2.0 co-simulation slave.

A thin wrapper over :class:`asteroid_hover.core.components.PlantComponent`: the
parameters build a :class:`~asteroid_hover.core.dynamics.Model`, the reference
equilibrium z_e and the initial state; ``do_step`` integrates eq 9 over the
communication step with the inputs T, F held (error-controlled DOP853); the
outputs are :meth:`PlantComponent.outputs`.

Built into ``AsteroidSpacecraft.fmu`` by :func:`asteroid_hover.fmu.build.build_fmus`,
which bundles asteroid_hover.core under a unique name and sets ``_BUNDLED_PACKAGE``.

Failures never raise into pythonfmu (see :mod:`slave_base`): invalid parameters are
logged with status Error when the FMU leaves initialisation (pythonfmu 0.7.0 cannot
return fmi2Error from Python), the outputs then read as 0 with an Error line, and
every following ``doStep`` returns fmi2Discard with the reason logged again; a
non-finite input, a step that does not advance time, an integration failure or a
state whose energy overflows logs the reason and discards that step, leaving the
state at the last good time.
"""

from __future__ import annotations

import copy
import importlib
import json
import math
import sys
import traceback
from pathlib import Path

from pythonfmu import Boolean, DefaultExperiment, Fmi2Causality, Fmi2Initial, Fmi2Variability
from pythonfmu.enums import Fmi2Status

# Replaced at build time by the unique name of the FMU's copy of asteroid_hover.core
# (see asteroid_hover.fmu.build).
_BUNDLED_PACKAGE = None
# Replaced at build time by the truth field's model ("harmonics", "ellipsoid", "polyhedron") when
# the FMU carries one in resources/ (asteroid_hover.core.gravity.serial.FIELD_FILE).
_FIELD_MODEL = None
# Replaced at build time by the parameter values of the build config's forces beyond gravity
# (asteroid_hover.core.fmu_parameters.environment_values); None: the default config's (all off).
_ENVIRONMENT = None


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


_MODULES = ("params", "dynamics", "integrator", "components", "fmu_parameters", "fmu_types", "slave_base",
            "gravity.serial", "environment.build", "environment.plant")
(params, dynamics, integrator, components, fmu_parameters, fmu_types, slave_base, serial, build,
 plant) = _import_package()
try:
    slave_base.finalize_python_before_library_teardown(Path(__file__).resolve().parents[1])
except Exception:  # never let this stop the FMU from loading
    pass

TypedReal = slave_base.TypedReal


def _read_field(folder):
    """(field, inertia term, the file's data, None) of the truth field in ``folder`` (the FMU's resources/),
    or (None, None, the data read, why not) -- (None, None, {}, None) for a degree-2 FMU.  Never raises: a
    failure is reported when the field is used (pythonfmu cannot refuse an instance with a message)."""
    if _FIELD_MODEL is None:
        return None, None, {}, None
    name = f"resources/{serial.FIELD_FILE}"
    built = {}
    try:
        built = json.loads((Path(folder) / serial.FIELD_FILE).read_text(encoding="utf-8"))
        field, term = serial.field_from_data(built.get("field", {}), name)
        return field, term, built, None
    except FileNotFoundError:
        return None, None, {}, f"{name}: missing (this FMU's {_FIELD_MODEL} field)"
    except params.ParameterError as exc:  # malformed data (the message names the file)
        return None, None, built, str(exc)
    except Exception as exc:  # unreadable, not JSON
        return None, None, built if isinstance(built, dict) else {}, f"{name}: {exc}"


class AsteroidSpacecraft(slave_base.SlaveBase):
    """Rigid spacecraft hovering near a uniformly rotating asteroid (orbit-attitude, eq 9)."""

    author = "asteroid-hover"
    description = ("Full orbit-attitude dynamics of a rigid spacecraft in the second degree and order "
                   "gravity field of a uniformly rotating asteroid (Wang & Xu, eq 9), body frame, or in the "
                   "truth field (harmonics, ellipsoid, polyhedron) the FMU carries in resources/ (parameter "
                   "gravity_model; its reference z_e the parameters Pi_e ... P_e, the continued equilibrium "
                   "written at build); the forces beyond gravity of the config's [srp], [tide], [shadow] with the "
                   "Sun of [sun] (parameters of the same names, defaults the build config's; the Sun from the "
                   "orbit or the inputs sun_direction, sun_distance); inputs control torque T and force F, outputs the "
                   "18-component state and derived signals relative to a relative equilibrium z_e.")
    license = "MIT"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=2e5, step_size=1.0)
    component_kind = "the plant"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.version = getattr(sys.modules[components.__package__], "__version__", None)
        ic = params.InitialCondition()
        # this instance's resources/ (pythonfmu caches the module of the first extraction: not __file__'s)
        folder = Path(self.resources) if self.resources else Path(__file__).resolve().parent
        self._field, self._field_term, built, self._field_failure = _read_field(folder)
        body = built.get("body") if isinstance(built, dict) else None
        p = {**(body if isinstance(body, dict) else fmu_parameters.body_values(params.Config())),
             "use_offsets": True, "rate_scale": ic.rate_scale, "rtol": 1e-10, "max_step": 0.0, "min_step": 1e-9,
             "gravity_model": params.GRAVITY_MODELS.index(_FIELD_MODEL or "degree2")}
        for i in range(3):
            p[f"rotation_deg[{i + 1}]"] = ic.rotation_deg[i]
            p[f"position_offset[{i + 1}]"] = ic.position_offset[i]
        p.update(_ENVIRONMENT or fmu_parameters.environment_values(params.Config()))   # PLANT_RULES check them
        # The explicit initial state defaults to the paper's z0 (eq 67), so that switching
        # use_offsets off without changing anything gives the same run.
        # z_e: the build's continued equilibrium in a truth field, else eq 7's (which degree2 works out itself).
        z_e = built.get("z_e") if isinstance(built, dict) else None
        if not (isinstance(z_e, list) and len(z_e) == 18):
            z_e = self._default_reference(p)
        p.update(zip(fmu_parameters.REFERENCE_STATE_NAMES, map(float, z_e)))
        p.update(zip(fmu_parameters.INITIAL_STATE_NAMES, map(float, self._default_state(p))))
        self._p = p
        self._u = [0.0] * 6
        self._sun_in = fmu_parameters.sun_input_start(p)   # sun_direction[1..3], sun_distance (sun.source = 1)
        self._held_sun = None                 # the plant's Sun with sun.source = 1 (plant.HeldSun)
        self._start_time = 0.0
        self._phase = slave_base.PHASE_INSTANTIATED
        self._component = None
        self._built_from = None    # the parameter values the component was built from
        self._failure = None       # reason the instance cannot step (invalid parameters)
        self._zl = None            # cached state outputs (list), invalidated by steps and state changes
        self._derived = None       # cached derived outputs (dict), computed only when one is read
        self._register_all()
        self._real_accessors()

    # ----------------------------------------------------------------- variables
    def _register_all(self):
        R = TypedReal
        self._register_body_parameters(
            "reference relative equilibrium z_e for the error outputs and the offsets: hovering on "
            "asteroid axis 0 = +u, 1 = -u, 2 = +v, 3 = -v (outer root of eq 16)")
        self.register_variable(Boolean(
            "use_offsets", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
            description="true: initial state from the offsets rotation_deg, position_offset, rate_scale "
                        "applied to z_e (the paper's eq 67, asteroid_hover.core.scenarios.initial_state); "
                        "false: the explicit Pi0 ... P0",
            getter=lambda: self._p["use_offsets"], setter=lambda v: self._set_param("setBoolean", "use_offsets", bool(v))))
        for i in range(3):
            self._param(f"rotation_deg[{i + 1}]", R, f"initial attitude offset: component {i + 1} of the rotation "
                        "vector applied to the equilibrium triad alpha_e, beta_e, gamma_e (use_offsets)",
                        declared_type="AngleDeg")
        for i in range(3):
            self._param(f"position_offset[{i + 1}]", R, f"initial position offset, component {i + 1}, as a "
                        "fraction of R_e: R0 = R_e + |R_e| position_offset (use_offsets)",
                        declared_type="Dimensionless")
        self._param("rate_scale", R, "initial rates Pi0 = rate_scale Pi_e, P0 = rate_scale P_e, i.e. "
                    "Omega_e / omega_T (use_offsets)", declared_type="Dimensionless")
        for name in dynamics.STATE_NAMES:
            block, idx = name.split("[")
            dtype, text = slave_base.STATE_DOC[block]
            self._param(f"{block}0[{idx}", R, f"initial {text}, component {idx[0]} (used when use_offsets = "
                        "false)", declared_type=dtype)
        self._param("rtol", R, "relative tolerance of the internal DOP853 integrator (absolute tolerances "
                    "rtol times 1e2 N m s, 1, 1e3 m, 1e3 kg m/s per state block)",
                    declared_type="Dimensionless", min=0.0, max=1.0)
        self._param("max_step", R, "largest internal integration step; 0 = no limit",
                    declared_type="Time", min=0.0)
        self._param("min_step", R, "smallest internal step: a step-size collapse below it fails the "
                    "communication step (fmi2Discard) instead of crawling on", declared_type="Time", min=0.0)
        self._param("gravity_model", slave_base.TypedInteger, "the asteroid's gravity field: 0 = degree2 (eq 7 "
                    "of mu, c20, c22, radius: the paper's), or the truth field this FMU carries in resources/ (1 = "
                    "harmonics, 2 = ellipsoid, 3 = polyhedron; the default when it carries one; mu, c20, c22, radius "
                    "then describe eq 7 only, the field has its own G M)", min=0, max=3)
        for name in dynamics.STATE_NAMES:
            block, idx = name.split("[")
            dtype, text = slave_base.STATE_DOC[block]
            self._param(f"{block}_e[{idx}", R, f"reference equilibrium z_e in the truth field: {text}, component "
                        f"{idx[0]} (the Python continuation's, written at build; gravity_model > 0 only: degree2 "
                        "works z_e out of eqs 12-17)", declared_type=dtype)

        for i, name in enumerate(components.INPUT_NAMES):
            kind, idx = name[0], name[2]
            text = (f"control torque T, body frame, component {idx}, held over the step" if kind == "T"
                    else f"control force F, body frame, component {idx}, held over the step")
            self.register_variable(TypedReal(
                name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                description=text, declared_type="Torque" if kind == "T" else "Force",
                getter=lambda i=i: self._u[i], setter=lambda v, i=i: self._u.__setitem__(i, v)))

        derived = {
            "H": ("Energy", "Hamiltonian H(z) (eq 6): total energy in the rotating frame"),
            "casimir_residual": ("Dimensionless", "max |C_i(z) - C_i(Sigma)| of the six Casimirs (eq 5): "
                                 "drift of the attitude triad from orthonormality"),
            "position_error": ("Length", "|R - R_e|: distance from the reference equilibrium position"),
            "attitude_error_deg": ("AngleDeg", "rotation angle between the attitude triad and that of z_e, "
                                   "in degrees"),
        }
        for i in range(3):
            derived[f"w_rel[{i + 1}]"] = ("AngularVelocity", f"relative angular velocity I^-1 Pi - omega_T gamma, "
                                          f"component {i + 1}")
        for i in range(3):
            derived[f"v_rel[{i + 1}]"] = ("Velocity", f"velocity relative to the asteroid P/m - omega_T gamma x R, "
                                          f"body frame, component {i + 1}")
        for k, name in enumerate(components.PLANT_OUTPUT_NAMES):
            if name in derived:
                dtype, text = derived[name]
                getter = (lambda name=name: (self._derived or self._derived_outputs())[name])
            else:
                block, idx = name.split("[")
                dtype, text = slave_base.STATE_DOC[block]
                text = f"{text}, component {idx[0]}"
                getter = (lambda k=k: (self._zl or self._state_outputs())[k])
            self.register_variable(TypedReal(
                name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.calculated, description=text, declared_type=dtype, getter=getter))
        self._register_environment()

    def _register_environment(self):
        """The parameters of [sun], [srp], [tide], [shadow] (the config's names, units and meanings:
        params.ENVIRONMENT_FIELDS) and the Sun inputs."""
        names = iter(fmu_parameters.ENVIRONMENT_NAMES)
        for field, n, unit, meaning in params.ENVIRONMENT_FIELDS:
            for i in range(n):
                name = next(names)
                text = f"[{field.split('.')[0]}] {meaning}" + (f", component {i + 1}" if n > 1 else "")
                if field.endswith(".enabled"):
                    self.register_variable(Boolean(
                        name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                        description=text, getter=lambda name=name: self._p[name],
                        setter=lambda v, name=name: self._set_param("setBoolean", name, bool(v))))
                elif field == "sun.source":
                    self._param(name, slave_base.TypedInteger, text, min=0, max=1)
                else:
                    rule = params.RULES[field]
                    self._param(name, TypedReal, text, declared_type=fmu_types.ENVIRONMENT_TYPES[unit],
                                min=rule.low, max=rule.high)
        for i, name in enumerate(fmu_parameters.SHADOW_AXES_NAMES):
            self._param(name, TypedReal, f"[shadow] semi-axis {i + 1} of the body's ellipsoid casting the shadow "
                        "(the build config's: its [gravity] ellipsoid, or the sphere of asteroid.body_radius)",
                        declared_type="Length", min=0.0, max=params.RULES["fmu.shadow_semi_axes"].high)
        for i, name in enumerate(fmu_parameters.SUN_INPUT_NAMES):
            text = (f"the unit vector to the Sun in the asteroid frame (u, v, w), component {i + 1}, held over the "
                    "step (used when sun.source = 1; normalised; zero or non-finite: the step is discarded)"
                    if i < 3 else "the distance to the Sun, held over the step (used when sun.source = 1; > 0)")
            self.register_variable(TypedReal(
                name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous, description=text,
                declared_type="DirectionCosine" if i < 3 else "Length",
                getter=lambda i=i: self._sun_in[i], setter=lambda v, i=i: self._sun_in.__setitem__(i, v)))

    # ----------------------------------------------------------------- building
    def _default_state(self, p):
        try:
            return self._build(p, z0_only=True)
        except Exception:
            return [0.0] * 18

    def _default_reference(self, p):
        try:
            return self._setup(fmu_parameters.body_config(p)).z_e
        except Exception:
            return [0.0] * 18

    def _field_for(self, code):
        """The truth field that ``gravity_model`` = code selects (ParameterError naming it if none)."""
        got = params.GRAVITY_MODELS[code]
        if _FIELD_MODEL is None:
            raise params.ParameterError(f"gravity_model: this FMU carries no truth field (built for degree2); 0 = "
                                        f"degree2, got {code} ({got})")
        own = params.GRAVITY_MODELS.index(_FIELD_MODEL)
        if code != own:
            raise params.ParameterError(f"gravity_model: this FMU carries the {_FIELD_MODEL} field: 0 (degree2) or "
                                        f"{own}, got {code} ({got})")
        if self._field_failure is not None:
            raise params.ParameterError(f"gravity_model: {self._field_failure}")
        return self._field

    def _build(self, p, z0_only=False):
        """Model, equilibrium, initial state and PlantComponent from parameter values p.

        Raises ParameterError (or ValueError) with a message naming the parameter.
        """
        fmu_parameters.check_parameters(fmu_parameters.PLANT_RULES, p)
        explicit = None if p["use_offsets"] else [p[n] for n in fmu_parameters.INITIAL_STATE_NAMES]
        initial = params.InitialCondition(
            rotation_deg=[p[f"rotation_deg[{i}]"] for i in (1, 2, 3)],
            position_offset=[p[f"position_offset[{i}]"] for i in (1, 2, 3)],
            rate_scale=p["rate_scale"], state=explicit)
        config = fmu_parameters.body_config(p).with_(initial=initial)
        code = int(p["gravity_model"])
        if code == 0:
            setup = self._setup(config)  # eq 67 offsets about eq 7's z_e, or explicit
        else:
            z_e = [p[n] for n in fmu_parameters.REFERENCE_STATE_NAMES]
            setup = fmu_parameters.field_setup(config, self._field_for(code), self._field_term, z_e)
        z0 = setup.z0
        if z0_only:
            return z0
        model = self._forced(setup.model, config, fmu_parameters.environment_sections(p))
        rtol, max_step, min_step = float(p["rtol"]), float(p["max_step"]), float(p["min_step"])
        comp = components.PlantComponent(model, z0, setup.equilibrium, rtol=rtol,
                                         max_step=max_step if max_step > 0.0 else math.inf, min_step=min_step)
        comp.time = self._start_time
        return comp

    def _forced(self, base, config, env):
        """``base`` with the forces of the parameters (core.environment.build.forced): the Sun from the
        orbit (sun.source = 0) or this instance's held inputs (sun.source = 1: plant.HeldSun)."""
        self._held_sun = plant.HeldSun() if env["sun"].source == "input" else None
        config = config.with_(sun=env["sun"], srp=env["srp"], tide=env["tide"], shadow=env["shadow"])
        return build.forced(config, base, env["shadow_axes"], self._held_sun)

    # ----------------------------------------------------------------- FMI (hooks of SlaveBase)
    def _on_setup_experiment(self, start_time):
        self._start_time = start_time

    def _on_exit_initialization(self):
        if self._failure is None:
            self._component.time = self._start_time

    def _on_do_step(self, t, h):
        comp = self._component
        try:
            comp.set_inputs(self._u)  # raises ValueError naming a non-finite input
            if self._held_sun is not None:
                self._held_sun.set(self._sun_in[:3], self._sun_in[3])
        except ValueError as exc:
            self._error("doStep", f"{exc} at t = {t:.9g} s; step discarded")
            return False
        saved = comp.get_state()
        try:
            comp.do_step(t, h)
        except integrator.IntegrationError as exc:
            comp.set_state(saved)
            self._error("doStep", f"integration failed on [{t:.9g}, {t + h:.9g}] s: {exc}; step discarded")
            return False
        if not math.isfinite(float(comp.model.hamiltonian(comp.state))):  # the state overflowed its energy
            comp.set_state(saved)
            self._error("doStep", f"the state at t = {t + h:.9g} s has a non-finite energy H; step discarded")
            return False
        self._invalidate()
        return True

    def _invalidate(self):
        self._zl = None
        self._derived = None

    def _current_component(self):
        # In initialisation mode the outputs follow the parameters set so far.
        return self._ensure_component() if self._phase != slave_base.PHASE_STEPPING else self._component

    def _state_outputs(self):
        comp = self._current_component()
        self._zl = comp.state.tolist() if comp is not None else [math.nan] * 18
        return self._zl

    def _derived_outputs(self):
        comp = self._current_component()
        out = None
        if comp is not None:
            try:
                out = comp.outputs()
            except Exception:
                self.log(f"{self.instance_name}: cannot evaluate the outputs:\n{traceback.format_exc()}",
                         Fmi2Status.error)
        self._derived = out if out is not None else dict.fromkeys(components.PLANT_OUTPUT_NAMES, math.nan)
        return self._derived

    # ----------------------------------------------------------------- FMU state (hooks of SlaveBase)
    def _state(self):
        comp = self._component
        return {
            "params": dict(self._p), "inputs": list(self._u), "sun_inputs": list(self._sun_in),
            "start_time": self._start_time,
            "phase": self._phase, "failure": self._failure,
            "component": comp.get_state() if comp is not None and self._built_from == self._p else None,
        }

    def _check_state(self, state):
        numbers = slave_base.numbers
        if not numbers(state.get("inputs"), 6, finite=False):
            return "malformed inputs"
        if not numbers(state.get("sun_inputs"), 4, finite=False):
            return "malformed Sun inputs"
        if not numbers([state.get("start_time")], 1):
            return "malformed start time"
        comp = state.get("component")
        if comp is None:
            return None
        if not (isinstance(comp, dict) and set(comp) == {"time", "state", "inputs", "integrator"}):
            return "malformed component state"
        if not (numbers([comp["time"]], 1) and numbers(comp["state"], 18) and numbers(comp["inputs"], 6)):
            return "the component state is not 18 finite numbers at a finite time with 6 finite inputs"
        ode = comp["integrator"]
        if not (isinstance(ode, dict) and set(ode) == {"h", "err_old"}
                and (ode["h"] is None or (numbers([ode["h"]], 1) and ode["h"] > 0))
                and numbers([ode["err_old"]], 1) and integrator.ERR_OLD_FLOOR <= ode["err_old"] < 1.0):
            return "malformed integrator state"
        return None

    def _restore(self, state):
        self._p = dict(state["params"])
        self._u = [float(v) for v in state["inputs"]]
        self._sun_in = [float(v) for v in state["sun_inputs"]]
        self._start_time = float(state["start_time"])
        self._phase = state["phase"]
        self._invalidate()
        if state["component"] is None:
            self._component, self._built_from, self._failure = None, None, state["failure"]
            return
        comp = self._ensure_component()
        if comp is None:
            self._error("setFMUstate", f"cannot restore the FMU state: {self._failure}")
            return
        comp.set_state(copy.deepcopy(state["component"]))
        self._failure = None
