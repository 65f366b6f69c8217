"""Monte Carlo robustness of the hovering laws: dispersed insertion, a wrong asteroid model, a
dispersed spacecraft, noisy sensors, limited actuators.

Each case is one closed-loop run from a dispersed initial state, with a *dispersed
plant* (mu, C20, C22, omega of the asteroid, and the spacecraft's mass and principal
inertias, off by a few percent) and the *nominal controller* (it is designed on the
parameter file's model and hovers at its z_e), reading the plant through
:class:`~asteroid_hover.core.sensing.Sensors` (the dispersed spacecraft's true gyro and
velocity readings, seeded white noise held over each controller sample: :class:`Noise`),
with saturated actuators (``max_force`` [N] on |F|, ``max_torque`` [N m] on |T|, direction
kept; :data:`DEFAULT_MAX_FORCE`, :data:`DEFAULT_MAX_TORQUE`).  The same samples (sample i
has the same dispersions and noise for every law) are run for each law, so the laws are
compared on identical cases: the paper's law (eqs 68-72), the damping law and the robust law
side by side.  :meth:`MonteCarloSpec.asteroid_errors_only` switches the spacecraft
dispersions, the noise and the limits off.

Dispersions (1-sigma per axis, ``normal``; or half-widths, ``uniform``):

* position [m]: R0 = R0_nominal + d;
* attitude [deg]: the attitude triad rotated by an extra rotation vector;
* angular rate [rad/s]: Pi0 = Pi0_nominal + I dw;
* velocity [m/s]: P0 = P0_nominal + m dv;
* asteroid parameter errors (relative): mu (1 + e_mu), C20 (1 + e_C20), ...

The nominal initial state is the parameter file's ``[initial]`` (the paper's eq 67)
or, with ``around="equilibrium"``, z_e itself.

Success: the run reached the horizon, and from the ``deadline`` on every recorded
sample is within ``position_bound`` [m] of R_e and ``attitude_bound`` [deg] of the
equilibrium attitude (errors measured against the controller's target z_e).  The
convergence time is the first output time after which the bounds hold to the end.
The success rate is given with its Wilson 95 % interval.

Integration: :func:`asteroid_hover.sim.ensemble.run_closed_loop` (per-case adaptive
DOP853) on ``engine``: the compiled loop, case by case in C (the default when it builds), or
the Python ensemble on (N, 18) arrays.  The paper's law is discontinuous in
the relative velocities (unit vectors of eqs 68-69); its regularisation ``epsilon``
(v/sqrt(|v|^2 + e^2), e = epsilon omega_T or epsilon omega_T R_e) sets how stiff the
closed loop is near w_rel = 0 or v_rel = 0.  There the law acts like Coulomb friction
of magnitude |eta13 (F_C - F_C(z_e))|, growing as 1.6^(t/1e4): when the energy error
does not vanish (model errors, or energy held in one degree of freedom while another
has stopped) the relative rate is pinned near zero and the loop is stiff (time
constants well below a second).  Two measures keep a 1000-case run affordable:

* the Monte Carlo uses ``epsilon = 1e-2`` (:data:`MC_EPSILON`) instead of the parameter
  file's 1e-6; in the paper's nominal case this moves the time to 1 m / 0.1 deg from
  1.43e5 s to 1.24e5 s and the delta-v from 0.195 to 0.231 m/s (docs/studies.md);
  ``epsilon=None`` takes the file's value;
* a case that needs more than its step budget (a stiff stretch; :func:`step_budget`) is
  finished alone by ``solve_ivp(method="LSODA")`` from its last output time
  (``stiff_fallback``); on a stuck case LSODA agrees with a 22 000-step explicit run to
  4 digits in position, attitude and energy.

A case whose integration stops (the fallback failing too, or the compiled engine's stiff
method) is reported with ``integration = "failed"`` and counts as a failure; one that had left
its commanded point by more than the body's circumscribing radius before it stopped with
``integration = "diverged"`` (:func:`integration_verdict`: the law failed first).

**In a truth environment** (``truth``, the CLI's ``--truth``: a gravity field and any of
``srp``, ``tide``, ``shadow``; docs/environment.md) the controller is designed on the
``design`` model (eq 7 by default: its z_e is the commanded point, success is judged against
it) and each case's plant is the truth: the field (its GM dispersed by ``mu``; ``c20``,
``c22`` disperse a degree-2 truth only), the spacecraft dispersed as above, the Sun's forces
with the dispersed spin in the ephemeris.  Each case then also reports its station keeping
(:mod:`asteroid_hover.sim.stationkeeping`) over [deadline, horizon]: the steady hovering error,
the delta-v per day, the peaks against the limits and the time saturated.  These plants run on the compiled engine
(the fused loops with the Sun's tide and SRP in eq 7's or the truth field, codegen/forces.py), or on the
Python engine (case by case in the ensemble, :class:`~asteroid_hover.core.environment.plant.TruthBatch`).
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..compiled.engine import ENGINES, METHODS, resolve_engine, resolve_method
from ..core.controllers import HoveringController
from ..core.dynamics import Model
from ..core.environment.build import parse_truth, truth_config, truth_plant
from ..core.environment.plant import TruthBatch
from ..core.params import DISSIPATION_LAWS, GRAVITY_MODELS, Config, ParameterError, Spacecraft, config_from_dict
from ..core.sensing import Sensors, counter_normals
from ..core.scenarios import MAX_SAMPLES
from ..core.setup import AROUND, Setup, dispersed_state
from ..io import write_json, write_table
from ..sim.ensemble import PlantBatch, output_grid, run_closed_loop
from ..sim.stationkeeping import station_keeping
from .batch import MAX_CASES, Study, StudySpecError, run_study
from .design import default_out, load_base

__all__ = ["Dispersion", "Noise", "MonteCarloSpec", "Sensors", "monte_carlo_study", "monte_carlo_chunk",
           "run_monte_carlo", "wilson_interval", "judge", "integration_verdict", "counter_normals", "MC_EPSILON", "DEFAULT_MAX_FORCE",
           "DEFAULT_MAX_TORQUE", "MAX_STEPS", "MIN_STEP", "TRUTH_METHOD", "step_budget", "min_step", "resolved",
           "summarise", "dispersed", "nominal_controller", "summary_stats", "draw_sample", "noise_key", "truth_dispersed",
           "STATION_KEEPING_KEYS"]

#: The per-case station-keeping figures of a truth study, summarised per law.
STATION_KEEPING_KEYS = ("position_error_mean_m", "position_error_max_m", "attitude_error_mean_deg",
                        "attitude_error_max_deg", "delta_v_per_day_m_s", "peak_force_ratio", "peak_torque_ratio",
                        "saturated_force_fraction", "saturated_torque_fraction")


#: Regularisation of the paper's law in the Monte Carlo (fraction of omega_T, omega_T R_e).
MC_EPSILON = 1e-2
#: The compiled engine's default method in a truth environment: the paper's law there crawls with RODAS4
#: along its saturation kink after each noise jump, which Radau's Newton iterations step into (docs/stiff.md:
#: 3.1 s of CPU a case against 19 s on the first three cases of the paper's asteroid with SRP and the tide).
TRUTH_METHOD = "auto-radau"
#: The default smallest step [s] (``MonteCarloSpec.min_step_s`` None) of each method: an explicit
#: step below 1 ms means a stiff stretch (the fallback takes the case); the stiff method resolves the
#: paper's law's Coulomb-like stretches under noise with steps below 1 ms (a 1 ms floor stopped 953
#: of its 1000 runs of the defaults), so its floor only guards against a real collapse.
MIN_STEP = {"dop853": 1e-3, "auto": 1e-6, "rosenbrock": 1e-6, "radau": 1e-6, "auto-radau": 1e-6}
#: The default step budget per case (``MonteCarloSpec.max_steps`` None): the Python ensemble, the
#: compiled loop, and the compiled loop with measurement noise (see :func:`step_budget`).
MAX_STEPS = {"python": 6_000, "compiled": 6_000, "compiled+noise": 10_000_000}


#: The largest dispersions (1 sigma, or half-widths) of the initial state: 1000 km, a half turn,
#: 1 rad/s, 1 km/s (the relative errors of the model: 1000, refused earlier by their own rules).
_DISPERSION_LIMITS = {"position_m": 1e6, "attitude_deg": 180.0, "rate_rad_s": 1.0, "velocity_m_s": 1e3}


@dataclass(frozen=True)
class Dispersion:
    """Dispersions of a Monte Carlo (1-sigma per axis, or half-widths for ``uniform``).

    Attributes
    ----------
    position_m : float
        Initial position error per axis [m].
    attitude_deg : float
        Initial attitude error per axis (rotation vector) [deg].
    rate_rad_s : float
        Initial angular-velocity error per axis [rad/s].
    velocity_m_s : float
        Initial velocity error per axis [m/s].
    mu, c20, c22, omega : float
        Relative errors of the plant's asteroid parameters [-] (0.02 = 2 %).
    mass, inertia : float
        Relative errors of the plant's spacecraft mass and of each principal moment of
        inertia [-] (the controller keeps the nominal values).
    distribution : {"normal", "uniform"}
    """

    position_m: float = 10.0
    attitude_deg: float = 2.0
    rate_rad_s: float = 1e-5
    velocity_m_s: float = 1e-3
    mu: float = 0.02
    c20: float = 0.02
    c22: float = 0.02
    omega: float = 0.02
    mass: float = 0.02
    inertia: float = 0.02
    distribution: str = "normal"

    def __post_init__(self) -> None:
        for key in ("position_m", "attitude_deg", "rate_rad_s", "velocity_m_s", "mu", "c20", "c22", "omega",
                    "mass", "inertia"):
            v = getattr(self, key)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v)) or v < 0:
                raise StudySpecError(f"monte-carlo: dispersion {key} must be a finite number >= 0, got {v!r}")
            if v > _DISPERSION_LIMITS.get(key, 1e3):
                raise StudySpecError(f"monte-carlo: dispersion {key} must be <= {_DISPERSION_LIMITS.get(key, 1e3):g} "
                                     f"(no hovering case disperses more), got {v:g}")
        if self.distribution not in ("normal", "uniform"):
            raise StudySpecError(f"monte-carlo: distribution must be 'normal' or 'uniform', got {self.distribution!r}")
        for key in ("mu", "omega", "mass", "inertia"):
            if getattr(self, key) >= (0.3 if self.distribution == "normal" else 1.0):
                raise StudySpecError(f"monte-carlo: dispersion {key} = {getattr(self, key)} would give "
                                     f"non-positive {key} (use a relative error below 0.3)")


@dataclass(frozen=True)
class Noise:
    """White measurement noise on what the controller reads, 1-sigma per axis, drawn once per
    controller sample and held over it (seeded per sample i: the same sequence for every law).

    Attributes
    ----------
    position_m : float
        On R [m].
    velocity_m_s : float
        On the velocity P/m [m/s].
    attitude_deg : float
        On the attitude triad alpha, beta, gamma: a rotation vector [deg].
    rate_rad_s : float
        On the gyros' angular velocity I^-1 Pi [rad/s].
    sample_step_s : float
        The controller's sample period [s]: the noise is white at this rate.
    """

    position_m: float = 1.0
    velocity_m_s: float = 1e-3
    attitude_deg: float = 0.05
    rate_rad_s: float = 1e-6
    sample_step_s: float = 50.0

    def __post_init__(self) -> None:
        for key in ("position_m", "velocity_m_s", "attitude_deg", "rate_rad_s"):
            v = getattr(self, key)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v)) or v < 0:
                raise StudySpecError(f"monte-carlo: noise {key} must be a finite number >= 0, got {v!r}")
        h = self.sample_step_s
        if isinstance(h, bool) or not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
            raise StudySpecError(f"monte-carlo: noise sample_step_s must be finite and > 0, got {self.sample_step_s}")

    @property
    def is_zero(self) -> bool:
        return not any((self.position_m, self.velocity_m_s, self.attitude_deg, self.rate_rad_s))

    @property
    def sigma(self) -> np.ndarray:
        """1-sigma of the 12 noise components of :mod:`asteroid_hover.core.sensing` (n_R, n_v, n_theta [rad], n_w)."""
        return np.r_[[self.position_m] * 3, [self.velocity_m_s] * 3, [math.radians(self.attitude_deg)] * 3,
                     [self.rate_rad_s] * 3]


#: Actuator limits of a 5 t spacecraft (docs/studies.md): |T| from four reaction wheels of
#: 0.2 N m class in a pyramid, |F| from a pair of 1 N-class hydrazine thrusters per direction.
DEFAULT_MAX_TORQUE = 0.2
DEFAULT_MAX_FORCE = 2.0


@dataclass(frozen=True)
class MonteCarloSpec:
    """A Monte Carlo study.

    Attributes
    ----------
    n : int
        Samples per law.
    laws : tuple of str
        Dissipation laws ("paper", "damping"; "none" = potential shaping only).
    seed : int
    dispersion : Dispersion
    max_force, max_torque : float
        Actuator limits [N], [N m] (inf: unlimited; defaults :data:`DEFAULT_MAX_FORCE`,
        :data:`DEFAULT_MAX_TORQUE`).
    noise : Noise or None
        Measurement noise (None: the controller reads the plant's state exactly).
    position_bound_m, attitude_bound_deg : float
        Success bounds [m], [deg].
    deadline_s, horizon_s : float
        Bounds must hold from the deadline to the horizon [s] (horizon >= deadline).
    output_step_s : float
        Recording step (resolution of the convergence time) [s].
    rtol : float
        Relative tolerance of the integration (absolute: rtol x the state scales).
    epsilon : float or None
        Regularisation of the paper's law (None: the parameter file's).
    around : {"initial", "equilibrium"}
        Nominal initial state: the file's [initial] (eq 67) or z_e.
    ensemble_size : int or None
        Cases integrated together in one task (default: n / workers, at most 500; at most 100 with
        the compiled engine).
    max_steps : int or None
        Step budget per case in the ensemble; a case that needs more (a stiff stretch) is
        finished alone by ``stiff_fallback``.  None: :data:`MAX_STEPS` of the engine
        (:func:`step_budget` says why).
    stiff_fallback : str or None
        ``solve_ivp`` method for those cases ("LSODA"; None: they count as failures).
    fallback_timeout_s : float
        Wall-time limit of one fallback run [s].
    engine : {"compiled", "python"} or None
        Who integrates the ensembles (None: the compiled core when it builds, else the Python
        ensemble; :func:`asteroid_hover.compiled.engine.resolve_engine`).  Each case records the
        engine that ran it, ``summary.json`` the engines of the study.
    method : {"auto", "dop853", "rosenbrock", "radau", "auto-radau"} or None
        The compiled engine's integration method (None: "auto", DOP853 switching to RODAS4 where
        the loop turns stiff, and in a truth environment "auto-radau", with Radau IIA in RODAS4's place:
        :data:`TRUTH_METHOD`; the Python engine: "dop853";
        :func:`~asteroid_hover.compiled.engine.resolve_method`).
    min_step_s : float or None
        A step below it is a collapse [s] (the case goes to the fallback, or fails); None:
        :data:`MIN_STEP` of the method.
    truth : tuple of str
        The truth environment: at most one gravity field (``GRAVITY_MODELS``; none: the config's)
        and any of :data:`~asteroid_hover.core.environment.build.TRUTH_FORCES` (turning on the config's ``[srp]``, ``[tide]``, ``[shadow]``);
        empty: the paper's plant (the study above).
    design : str
        The gravity model the controller is designed on, with ``truth`` (default "degree2", eq 7).
    """

    n: int = 1000
    laws: tuple[str, ...] = ("paper", "damping", "robust")
    seed: int = 1
    dispersion: Dispersion = field(default_factory=Dispersion)
    max_force: float = DEFAULT_MAX_FORCE
    max_torque: float = DEFAULT_MAX_TORQUE
    noise: Noise | None = field(default_factory=Noise)
    position_bound_m: float = 5.0
    attitude_bound_deg: float = 1.0
    deadline_s: float = 2e5
    horizon_s: float = 2e5
    output_step_s: float = 500.0
    rtol: float = 1e-6
    epsilon: float | None = MC_EPSILON
    around: str = "initial"
    ensemble_size: int | None = None
    max_steps: int | None = None
    stiff_fallback: str | None = "LSODA"
    fallback_timeout_s: float = 300.0
    engine: str | None = None
    method: str | None = None
    min_step_s: float | None = None
    truth: tuple[str, ...] = ()
    design: str = "degree2"

    def __post_init__(self) -> None:
        if not isinstance(self.n, int) or isinstance(self.n, bool) or self.n < 1:
            raise StudySpecError(f"monte-carlo: N must be an integer >= 1, got {self.n!r}")
        laws = tuple(self.laws)
        if self.n * max(len(laws), 1) > MAX_CASES:
            raise StudySpecError(f"monte-carlo: N = {self.n:,} runs for {len(laws)} law(s) are more than a study's "
                                 f"limit of {MAX_CASES:,} cases")
        if not laws:
            raise StudySpecError("monte-carlo: no law given")
        for law in laws:
            if law not in DISSIPATION_LAWS:
                raise StudySpecError(f"monte-carlo: unknown law {law!r} (known: {', '.join(DISSIPATION_LAWS)})")
        if len(set(laws)) != len(laws):
            raise StudySpecError("monte-carlo: a law is given twice")
        object.__setattr__(self, "laws", laws)
        for key in ("max_force", "max_torque"):
            v = getattr(self, key)
            if not v > 0:
                raise StudySpecError(f"monte-carlo: {key} must be > 0 (inf for unlimited), got {v}")
        for key in ("position_bound_m", "attitude_bound_deg", "deadline_s", "horizon_s", "output_step_s", "rtol"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise StudySpecError(f"monte-carlo: {key} must be finite and > 0, got {v}")
        if not (isinstance(self.seed, int) and not isinstance(self.seed, bool) and 0 <= self.seed < 2**63):
            raise StudySpecError(f"monte-carlo: seed must be an integer >= 0 and < 2^63, got {self.seed!r}")
        if self.horizon_s / self.output_step_s + 1 > MAX_SAMPLES:
            raise StudySpecError(f"monte-carlo: the horizon {self.horizon_s:g} s every {self.output_step_s:g} s would "
                                 f"record {self.horizon_s / self.output_step_s + 1:.3g} samples a case (limit "
                                 f"{MAX_SAMPLES:,}); shorten the horizon or record less often")
        if self.horizon_s < self.deadline_s:
            raise StudySpecError(f"monte-carlo: horizon ({self.horizon_s} s) must be >= the deadline "
                                 f"({self.deadline_s} s)")
        if self.output_step_s > self.deadline_s:
            raise StudySpecError("monte-carlo: the output step must not exceed the deadline")
        if self.epsilon is not None and not (math.isfinite(self.epsilon) and self.epsilon >= 0):
            raise StudySpecError(f"monte-carlo: epsilon must be >= 0, got {self.epsilon}")
        if self.around not in AROUND:
            raise StudySpecError(f"monte-carlo: around must be 'initial' or 'equilibrium', got {self.around!r}")
        if self.stiff_fallback not in (None, "LSODA", "Radau", "BDF"):
            raise StudySpecError(f"monte-carlo: stiff_fallback must be LSODA, Radau, BDF or None, got "
                                 f"{self.stiff_fallback!r}")
        if self.method not in (None, *METHODS):
            raise StudySpecError(f"monte-carlo: method must be one of {', '.join(METHODS)} or None, got "
                                 f"{self.method!r}")
        if self.min_step_s is not None and not (math.isfinite(self.min_step_s) and self.min_step_s > 0):
            raise StudySpecError(f"monte-carlo: min_step_s must be finite and > 0, got {self.min_step_s}")
        if self.engine not in (None, *ENGINES):
            raise StudySpecError(f"monte-carlo: engine must be one of {', '.join(ENGINES)} or None, got "
                                 f"{self.engine!r}")
        if self.max_steps is not None and self.max_steps < 1:
            raise StudySpecError(f"monte-carlo: max_steps must be >= 1, got {self.max_steps}")
        try:
            object.__setattr__(self, "truth", parse_truth(self.truth, "monte-carlo: truth"))
        except ParameterError as exc:
            raise StudySpecError(str(exc)) from None
        if self.design not in GRAVITY_MODELS:
            raise StudySpecError(f"monte-carlo: design must be one of {', '.join(GRAVITY_MODELS)}, got {self.design!r}")
        if self.ensemble_size is not None and self.ensemble_size < 1:
            raise StudySpecError(f"monte-carlo: ensemble size must be >= 1, got {self.ensemble_size}")
        if not isinstance(self.dispersion, Dispersion):
            object.__setattr__(self, "dispersion", Dispersion(**dict(self.dispersion)))
        if self.noise is not None and not isinstance(self.noise, Noise):
            object.__setattr__(self, "noise", Noise(**dict(self.noise)))
        if self.noise is not None:
            ratio = self.output_step_s / self.noise.sample_step_s
            if abs(ratio - round(ratio)) > 1e-9 * ratio or ratio < 1:
                raise StudySpecError(f"monte-carlo: the output step ({self.output_step_s} s) must be a multiple of "
                                     f"the noise sample step ({self.noise.sample_step_s} s)")

    def asteroid_errors_only(self) -> "MonteCarloSpec":
        """This study without issue 18's dispersions: the spacecraft exact, no measurement noise,
        unlimited actuators (insertion and asteroid errors only, the study of issue 7)."""
        return replace(self, dispersion=replace(self.dispersion, mass=0.0, inertia=0.0), noise=None,
                       max_force=math.inf, max_torque=math.inf)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["laws"] = list(self.laws)
        d["truth"] = list(self.truth)
        if not self.truth:  # the study without a truth environment keeps its fingerprint
            del d["truth"], d["design"]
        return d

    def context(self, base: Mapping[str, Any]) -> dict[str, Any]:
        """What the runner needs, and the study's fingerprint: N, the laws and the ensemble size are left
        out, so that a larger N or another law reuses the finished samples of the same folder."""
        d = self.as_dict()
        for key in ("n", "laws", "ensemble_size"):
            d.pop(key)
        return {"study": "monte-carlo", "base": dict(base), "spec": d}


_DRAW_KEYS = ("dx_m", "dy_m", "dz_m", "rx_deg", "ry_deg", "rz_deg", "wx_rad_s", "wy_rad_s", "wz_rad_s",
              "vx_m_s", "vy_m_s", "vz_m_s", "mu_err", "c20_err", "c22_err", "omega_err",
              "mass_err", "ixx_err", "iyy_err", "izz_err")


def draw_sample(dispersion: Dispersion, seed: int, i: int) -> dict[str, float]:
    """Dispersions of sample i (independent of N and of the chunking: its own generator).

    The first 16 draws are those of the asteroid and insertion errors; the spacecraft's
    four come after them, so a sample's other dispersions do not depend on whether the
    spacecraft is dispersed.
    """
    rng = np.random.default_rng([seed, i])
    n = len(_DRAW_KEYS)
    x = rng.standard_normal(n) if dispersion.distribution == "normal" else rng.uniform(-1.0, 1.0, n)
    s = np.r_[[dispersion.position_m] * 3, [dispersion.attitude_deg] * 3, [dispersion.rate_rad_s] * 3,
              [dispersion.velocity_m_s] * 3, dispersion.mu, dispersion.c20, dispersion.c22, dispersion.omega,
              dispersion.mass, [dispersion.inertia] * 3]
    return {k: float(v) for k, v in zip(_DRAW_KEYS, x * s)}


def monte_carlo_study(base: Mapping[str, Any], spec: MonteCarloSpec, workers: int | None = None) -> Study:
    """The Monte Carlo as a batch study: one case per (law, sample), chunks of ``ensemble_size`` cases."""
    try:
        config_from_dict(base)
    except ParameterError as exc:
        raise StudySpecError(f"monte-carlo: invalid parameter file: {exc}") from None
    cases = [{"law": law, "sample": i, **draw_sample(spec.dispersion, spec.seed, i)}
             for law in spec.laws for i in range(spec.n)]
    w = workers or os.cpu_count() or 1
    # the Python ensemble gains from large ensembles; the compiled loop runs case by case, and
    # smaller tasks share the cores better (the paper's law's stiff fallbacks take longer)
    most = 100 if spec.engine == "compiled" else 500
    size = spec.ensemble_size or max(1, min(most, math.ceil(spec.n / w)))
    return Study("monte-carlo", monte_carlo_chunk, cases, context=spec.context(base), chunk_size=size,
                 table_exclude=("series_position_m", "series_attitude_deg"))


def nominal_controller(setup: Setup, spec: Mapping[str, Any], law: str) -> tuple[HoveringController, np.ndarray]:
    """The controller of ``law`` (nominal model, the spec's epsilon and actuator limits) and the nominal z0."""
    diss = replace(setup.config.dissipation, law=law)
    if spec["epsilon"] is not None:
        diss = replace(diss, epsilon=spec["epsilon"])
    ctrl = HoveringController(setup.model, setup.equilibrium, setup.config.shaping, diss,
                              max_torque=spec["max_torque"], max_force=spec["max_force"])
    return ctrl, setup.nominal(spec["around"])


def truth_dispersed(cfg: Config, model: Model, z_nom: np.ndarray, p: Mapping[str, float]):
    """Case ``p`` of a truth study: its plant (the truth environment of ``cfg`` with the dispersed GM,
    spin and spacecraft; C20, C22 for a degree-2 truth only) and its initial state."""
    a, sc = cfg.asteroid, cfg.spacecraft
    ast = replace(a, mu=a.mu * (1 + p["mu_err"]), omega=a.omega * (1 + p["omega_err"]),
                  **({} if cfg.gravity.truth else {"c20": a.c20 * (1 + p["c20_err"]), "c22": a.c22 * (1 + p["c22_err"])}))
    plant = truth_plant(replace(cfg, asteroid=ast, spacecraft=_dispersed_spacecraft(sc, p)))
    return plant, dispersed_state(plant, model, z_nom, p)


def _dispersed_spacecraft(sc: Spacecraft, p: Mapping[str, float]) -> Spacecraft:
    return Spacecraft(mass=sc.mass * (1 + p.get("mass_err", 0.0)),
                      inertia=tuple(I * (1 + p.get(k, 0.0)) for I, k in zip(sc.inertia, ("ixx_err", "iyy_err", "izz_err"))))


def dispersed(cfg, model, z_nom: np.ndarray, p: Mapping[str, float]):
    if cfg.gravity.truth:  # the dispersed plants below are eq 7's
        raise ParameterError(f"gravity.model: the Monte Carlo disperses the degree-2 field (eq 7) only, got "
                             f"{cfg.gravity.model}")
    if cfg.forces:
        raise ParameterError("srp.enabled, tide.enabled: the forces of a truth environment need the study's truth "
                             "(--truth srp,tide); the dispersed plants here are eq 7's")
    a, sc = cfg.asteroid, cfg.spacecraft
    ast = replace(a, mu=a.mu * (1 + p["mu_err"]), c20=a.c20 * (1 + p["c20_err"]), c22=a.c22 * (1 + p["c22_err"]),
                  omega=a.omega * (1 + p["omega_err"]))
    plant = Model(ast, _dispersed_spacecraft(sc, p))
    # the insertion is dispersed in angular velocity and velocity, the momenta are the plant's
    return plant, dispersed_state(plant, model, z_nom, p)


def noise_key(seed: int, i: int) -> int:
    """The noise key of sample i (its own stream, independent of the dispersions' generator)."""
    return int(np.random.default_rng([seed, i, 0x5E4]).integers(0, 2**63))


def resolved(spec: MonteCarloSpec) -> MonteCarloSpec:
    """``spec`` with the engine and method that run it, its smallest step and its step budget
    (all part of the fingerprint).  A truth study runs where the others do: the compiled engine has
    every truth field with the Sun's forces; its default method is :data:`TRUTH_METHOD`."""
    engine = resolve_engine(spec.engine)
    method = spec.method or (TRUTH_METHOD if spec.truth and engine == "compiled" else None)
    spec = replace(spec, engine=engine, method=resolve_method(method, engine))
    return replace(spec, min_step_s=min_step(spec.as_dict()), max_steps=step_budget(spec.as_dict()))


def min_step(spec: Mapping[str, Any]) -> float:
    """The spec's ``min_step_s``, or the :data:`MIN_STEP` of its method when it is None."""
    return spec.get("min_step_s") or MIN_STEP[resolve_method(spec.get("method"), resolve_engine(spec.get("engine")))]


def step_budget(spec: Mapping[str, Any]) -> int:
    """The spec's ``max_steps``, or the :data:`MAX_STEPS` of its engine when it is None.

    A case over budget goes to the stiff fallback (``solve_ivp``, Python, one case at a time).
    The Python ensemble advances its cases in lock step, so one stiff case would hold all:
    6000 steps.  The compiled loop runs each case alone: without noise the fallback is cheap
    (the paper's law: 10 cases in 1.9 s with 6000 steps, against 512 s for explicit steps to
    the end, the same results to 1e-4 m), with noise it must cross a jump of the input at every
    controller sample, and explicit steps in C cost less (the paper's law needs up to 6.4e6).
    """
    if spec["max_steps"]:
        return int(spec["max_steps"])
    engine = resolve_engine(spec.get("engine"))
    noise = spec["noise"]
    noisy = noise is not None and not Noise(**noise).is_zero
    return MAX_STEPS["compiled+noise" if engine == "compiled" and noisy else engine]


def _sensing(spec: Mapping[str, Any], model: Model, plants: Sequence[Model], samples: Sequence[int]) -> dict:
    """run_closed_loop's sensor, sample step and step budget for these cases (no sensor when
    the controller reads the plant's state exactly: no noise, no spacecraft dispersion)."""
    noise = None if spec["noise"] is None else Noise(**spec["noise"])
    noisy = noise is not None and not noise.is_zero
    same_body = all(np.array_equal(p.inertia, model.inertia) and p.m == model.m for p in plants)
    if not noisy and same_body:
        return {"max_steps": step_budget(spec)}
    step = noise.sample_step_s if noisy else None
    times = output_grid(spec["horizon_s"], step) if noisy else None
    keys = np.array([noise_key(spec["seed"], i) for i in samples], dtype=np.uint64)
    # every sample time is a step end, and a step restarts after each (the input jumps): up to three
    # steps per sample interval, measured, before the budget sends a smooth case to the stiff fallback
    budget = step_budget(spec) + (0 if times is None else 3 * times.size)
    return {"sensor": Sensors(model, plants, keys, noise.sigma if noisy else None, times), "sample_step": step,
            "max_steps": budget}


def monte_carlo_chunk(params_list: Sequence[dict], context: dict) -> list[dict]:
    """Batch runner: the chunk's cases as vectorised ensembles (one per law)."""
    spec = context["spec"]
    truth = tuple(spec.get("truth", ()))
    cfg = config_from_dict(context["base"])
    if truth:
        cfg = truth_config(cfg, truth, spec["design"])
    setup = Setup.from_config(cfg)  # one nominal (design) setup for all the chunk's cases
    cfg, model = setup.config, setup.model
    disperse = truth_dispersed if truth else dispersed
    out: list[dict | None] = [None] * len(params_list)
    laws = list(dict.fromkeys(p["law"] for p in params_list))
    for law in laws:
        idx = [i for i, p in enumerate(params_list) if p["law"] == law]
        ctrl, z_nom = nominal_controller(setup, spec, law)
        plants, z0s, ok_idx = [], [], []
        for i in idx:
            try:
                plant, z0 = disperse(cfg, model, z_nom, params_list[i])
            except ParameterError as exc:
                out[i] = {"status": "error", "error": f"ParameterError: {exc}", "result": {}}
                continue
            plants.append(plant)
            z0s.append(z0)
            ok_idx.append(i)
        if not ok_idx:
            continue
        res = run_closed_loop(TruthBatch(plants) if truth else PlantBatch(plants), ctrl, np.array(z0s), spec["horizon_s"], spec["output_step_s"],
                              rtol=spec["rtol"], min_step=min_step(spec), stiff_fallback=spec["stiff_fallback"],
                              fallback_timeout=spec["fallback_timeout_s"], engine=spec.get("engine"),
                              method=spec.get("method"), threads=1,
                              **_sensing(spec, model, plants, [params_list[i]["sample"] for i in ok_idx]))
        wall = res.stats["wall_s"] / len(ok_idx)  # ensemble + fallback, shared out evenly
        t = res.t
        keep = np.unique(np.linspace(0, t.size - 1, min(t.size, 201)).round().astype(int))
        for k, i in enumerate(ok_idx):
            pos, att = res.position_error[k], res.attitude_error_deg[k]
            success, conv = judge(t, pos, att, spec) if res.status[k] == "ok" else (False, math.nan)
            last = np.flatnonzero(np.isfinite(pos))[-1]
            integ, why = integration_verdict(res.status[k], res.message[k], t[last], pos[last],
                                             cfg.asteroid.body_radius)
            m_plant = plants[k].m
            result = {
                "success": success, "convergence_time_s": conv,
                "delta_v_m_s": float(res.force_impulse_Ns[k] / m_plant),
                "torque_impulse_Nms": float(res.torque_impulse_Nms[k]),
                "peak_force_N": float(res.peak_force_N[k]), "peak_torque_Nm": float(res.peak_torque_Nm[k]),
                "final_position_error_m": float(pos[last]), "final_attitude_error_deg": float(att[last]),
                "max_position_error_m": float(np.nanmax(pos)), "max_attitude_error_deg": float(np.nanmax(att)),
                "final_energy_error_J": float(res.energy_error[k, last]),
                "integration": integ, "engine": res.stats["engine"], "method": res.method[k],
                "integration_message": why,
                "t_reached_s": float(res.t_reached[k]), "steps": int(res.solution.steps[k]),
                "series_position_m": [float(f"{v:.4g}") for v in pos[keep]],
                "series_attitude_deg": [float(f"{v:.4g}") for v in att[keep]],
            }
            if truth:
                result.update(station_keeping(t, pos, att, res.impulse[k, :, 1], m_plant, spec["deadline_s"],
                                              (result["peak_torque_Nm"], result["peak_force_N"]),
                                              (spec["max_torque"], spec["max_force"]),
                                              tuple(res.saturated_fraction[k])))
            out[i] = {"status": "ok", "error": "", "result": result, "elapsed_s": wall}
    return [r if r is not None else {"status": "error", "error": "not run", "result": {}} for r in out]


def integration_verdict(status: str, message: str, t_last: float, error_last_m: float,
                        body_radius_m: float) -> tuple[str, str]:
    """A run's ``integration`` column and its message: "ok"; "diverged" when the integration stopped after
    the spacecraft had left its commanded point by more than the body's circumscribing radius at the last
    recorded sample (the law failed first: the stop is a consequence, e.g. the paper's law whose
    dissipation |eta13(t) (F_C - F_C(z_e))| grows without bound far from z_e, docs/studies.md); else
    "failed" (a numerical failure of a run that was still near its point)."""
    if status == "ok":
        return "ok", message
    if error_last_m > body_radius_m:
        return "diverged", (f"diverged: {error_last_m:.4g} m from the commanded point at t = {t_last:.6g} s (the "
                            f"last recorded sample; the body's circumscribing radius is {body_radius_m:g} m) when "
                            f"the integration stopped: {message}")
    return "failed", message


def judge(t: np.ndarray, position_error: np.ndarray, attitude_error_deg: np.ndarray,
          spec: Mapping[str, Any]) -> tuple[bool, float]:
    """The success test of a finished run recorded at the times t: (success, convergence time [s]).

    Success: every sample from the deadline on is within ``position_bound_m`` [m] and
    ``attitude_bound_deg`` [deg]; the convergence time is the first sample time after which
    the bounds hold to the end (NaN when the last sample is out of bounds).
    """
    inb = (position_error <= spec["position_bound_m"]) & (attitude_error_deg <= spec["attitude_bound_deg"])
    late = t >= spec["deadline_s"] - 1e-9 * spec["deadline_s"]
    bad = np.flatnonzero(~inb)
    conv = 0.0 if bad.size == 0 else (float(t[bad[-1] + 1]) if bad[-1] < t.size - 1 else math.nan)
    return bool(np.all(inb[late])), conv


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default)."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


def summary_stats(x: np.ndarray) -> dict[str, float]:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"n": 0}
    q = np.percentile(x, [5, 50, 95])
    return {"n": int(x.size), "min": float(x.min()), "p5": float(q[0]), "median": float(q[1]), "p95": float(q[2]),
            "max": float(x.max()), "mean": float(x.mean())}


def summarise(table, spec: MonteCarloSpec) -> dict[str, Any]:
    """Per law: success rate with its Wilson 95 % interval, convergence-time and delta-v distributions."""
    out = {}
    for law in spec.laws:
        sub = table[table["law"] == law]
        ran = sub[sub["status"] == "ok"]
        succ = ran["success"].fillna(False).astype(bool) if "success" in ran else ran["status"] != "ok"
        k, n = int(succ.sum()), int(len(sub))
        lo, hi = wilson_interval(k, n)
        out[law] = {
            "cases": n, "errors": int((sub["status"] != "ok").sum()),
            "integration_failures": int((ran["integration"] == "failed").sum()) if len(ran) else 0,
            "diverged": int((ran["integration"] == "diverged").sum()) if len(ran) else 0,
            "stiff_fallbacks": int(ran["method"].astype(str).str.contains(r"\+").sum()) if len(ran) else 0,
            "successes": k, "success_rate": k / n if n else math.nan, "wilson95": [lo, hi],
            "convergence_time_s": summary_stats(ran.loc[succ.values, "convergence_time_s"]) if k else {"n": 0},
            "delta_v_m_s": summary_stats(ran["delta_v_m_s"]) if len(ran) else {"n": 0},
            "delta_v_m_s_successes": summary_stats(ran.loc[succ.values, "delta_v_m_s"]) if k else {"n": 0},
            "peak_force_N": summary_stats(ran["peak_force_N"]) if len(ran) else {"n": 0},
            "peak_torque_Nm": summary_stats(ran["peak_torque_Nm"]) if len(ran) else {"n": 0},
            "final_position_error_m": summary_stats(ran["final_position_error_m"]) if len(ran) else {"n": 0},
            "final_attitude_error_deg": summary_stats(ran["final_attitude_error_deg"]) if len(ran) else {"n": 0},
        }
        if spec.truth:  # station keeping over [deadline, horizon]
            out[law]["station_keeping"] = {key: summary_stats(ran[key]) if len(ran) else {"n": 0}
                                           for key in STATION_KEEPING_KEYS}
    return out


def run_monte_carlo(base_path: str | Path, spec: MonteCarloSpec, out_dir: str | Path | None = None, *,
                    figures: bool = True, **run_kwargs: Any) -> dict[str, Any]:
    """Run the Monte Carlo and write ``table.csv``, ``summary.json``, ``distributions.png``, ``envelopes.png``."""
    base = load_base(base_path)
    spec = resolved(spec)
    study = monte_carlo_study(base, spec, workers=run_kwargs.get("workers"))
    out = Path(out_dir) if out_dir is not None else default_out("monte-carlo")
    run = run_study(study, out, **run_kwargs)
    table = run.table
    paths = {"table": str(write_table(out / "table.csv", table))}
    per_law = summarise(table, spec)
    if spec.truth:
        paths["station_keeping"] = str(write_table(out / "station_keeping.csv", station_keeping_table(per_law)))
    if figures:
        paths.update(plot_monte_carlo(table, run.records, spec, out))
        if spec.truth:
            paths.update(plot_station_keeping(table, spec, out))
    engines = table["engine"].value_counts().to_dict() if "engine" in table else {}
    summary = {"study": "monte-carlo", "config": str(base_path), "spec": spec.as_dict(),
               "engine": spec.engine, "engines": {str(k): int(v) for k, v in engines.items()},
               "ensemble_size": study.chunk_size, "laws": per_law, "run": run.stats, "files": paths}
    paths["summary"] = str(write_json(out / "summary.json", summary))
    return summary


def station_keeping_table(per_law: Mapping[str, Any]):
    """One row per law of a truth study: the success rate with its Wilson interval and the median, p95 and
    worst of each station-keeping figure (:data:`STATION_KEEPING_KEYS`)."""
    import pandas as pd  # the studies extra

    rows = []
    for law, s in per_law.items():
        row = {"law": law, "cases": s["cases"], "successes": s["successes"], "success_rate": s["success_rate"],
               "wilson95_low": s["wilson95"][0], "wilson95_high": s["wilson95"][1]}
        for key in STATION_KEEPING_KEYS:
            st = s["station_keeping"][key]
            row.update({f"{key}_median": st.get("median", math.nan), f"{key}_p95": st.get("p95", math.nan),
                        f"{key}_max": st.get("max", math.nan)})
        rows.append(row)
    return pd.DataFrame(rows)


def plot_station_keeping(table, spec: MonteCarloSpec, out: Path) -> dict[str, str]:
    """``station_keeping.png`` of a truth study: per law, the delta-v per day, the worst steady hovering
    error and the fraction of the samples saturated (all runs)."""
    from matplotlib.figure import Figure

    from ..sim.plots import save_figure

    ok = table[table["status"] == "ok"]
    fig = Figure(figsize=(16, 4.5), layout="constrained")
    axes = fig.subplots(1, 3)
    panels = (("delta_v_per_day_m_s", "delta-v per day [m/s/day]"),
              ("position_error_max_m", "worst |R - R_e| over [deadline, horizon] [m]"),
              ("saturated_force_fraction", "fraction of the samples with |F| at its limit"))
    for ax, (key, name) in zip(axes, panels):
        values = ok[key].dropna() if key in ok else ok.index[:0]
        bins = np.histogram_bin_edges(values, bins=40) if len(values) else 10
        for law in spec.laws:
            sub = ok[ok["law"] == law][key].dropna() if key in ok else []
            if len(sub):
                ax.hist(sub, bins=bins, alpha=0.55, label=law)
        ax.set_xlabel(name)
        ax.set_ylabel("cases")
        ax.legend(fontsize=8)
    axes[1].axvline(spec.position_bound_m, color="k", ls=":", lw=1)
    fig.suptitle(f"Station keeping in the truth environment ({', '.join(spec.truth)}; design {spec.design}), "
                 f"N = {spec.n} per law")
    return {"station_keeping_figure": str(save_figure(fig, out / "station_keeping.png"))}


def plot_monte_carlo(table, records: Mapping[str, dict], spec: MonteCarloSpec, out: Path) -> dict[str, str]:
    """``distributions.png`` (convergence time, delta-v, success rates) and ``envelopes.png``."""
    from matplotlib.figure import Figure

    from ..sim.plots import save_figure

    colors = {"paper": "#d62728", "damping": "#1f77b4", "none": "#7f7f7f", "robust": "#17a589"}
    label = {"paper": "paper's law (eqs 68-72)", "damping": "damping law", "none": "shaping only",
             "robust": "robust law"}
    fig = Figure(figsize=(16, 8.5), layout="constrained")
    grid = fig.subplots(2, 3)
    axes = grid[0]
    ok = table[table["status"] == "ok"]
    summ = summarise(table, spec)
    succ_all = ok[ok["success"].fillna(False).astype(bool)]
    ct_bins = np.histogram_bin_edges(succ_all["convergence_time_s"].dropna() / 1e3, bins=40) if len(succ_all) else 10
    dv_bins = np.histogram_bin_edges(ok["delta_v_m_s"].dropna(), bins=40) if len(ok) else 10
    for law in spec.laws:
        sub = ok[ok["law"] == law]
        succ = sub[sub["success"].fillna(False).astype(bool)]
        if len(succ):
            axes[0].hist(succ["convergence_time_s"] / 1e3, bins=ct_bins, alpha=0.55, color=colors[law],
                         label=label[law])
        if len(sub):
            axes[1].hist(sub["delta_v_m_s"], bins=dv_bins, alpha=0.55, color=colors[law], label=label[law])
    if not len(succ_all):
        axes[0].text(0.5, 0.5, "no successful case:\nno convergence time to show", ha="center", va="center",
                     transform=axes[0].transAxes, fontsize=11, color="#666")
    axes[0].axvline(spec.deadline_s / 1e3, color="k", ls="--", lw=1, label="deadline")
    axes[0].set_xlabel("convergence time [ks] (successful cases)")
    axes[1].set_xlabel("delta-v = integral |F| dt / m [m/s]")
    for ax in axes[:2]:
        ax.set_ylabel("cases")
        ax.legend(fontsize=8)
    names = list(spec.laws)
    rates = [summ[l]["success_rate"] for l in names]
    lo = [summ[l]["success_rate"] - summ[l]["wilson95"][0] for l in names]
    hi = [summ[l]["wilson95"][1] - summ[l]["success_rate"] for l in names]
    axes[2].bar([label[l] for l in names], rates, yerr=[lo, hi], capsize=8, color=[colors[l] for l in names])
    axes[2].set_ylim(0, 1.05)
    axes[2].set_ylabel("success rate (Wilson 95 % interval)")
    for x, r in enumerate(rates):
        inside = r > 0.2
        axes[2].text(x, r / 2 if inside else r + hi[x] + 0.02, f"{r:.3f}", ha="center",
                     color="white" if inside else "black", fontweight="bold")
    for ax, key, name in zip(grid[1], ("peak_force_N", "peak_torque_Nm", "final_position_error_m"),
                             ("peak |F| [N]", "peak |T| [N m]", "final |R - R_e| [m]")):
        values = ok[key].dropna()
        values = values[values > 0]
        if not len(values):
            continue
        bins = np.geomspace(values.min(), values.max() * 1.0001, 40) if values.max() > values.min() else 10
        for law in spec.laws:
            sub = ok[(ok["law"] == law) & (ok[key] > 0)]
            if len(sub):
                ax.hist(sub[key], bins=bins, alpha=0.55, color=colors[law], label=label[law])
        ax.set_xscale("log")
        ax.set_xlabel(name + " (all runs)")
        ax.set_ylabel("cases")
        ax.legend(fontsize=8)
    for limit, ax in ((spec.max_force, grid[1][0]), (spec.max_torque, grid[1][1])):
        if math.isfinite(limit):
            ax.axvline(limit, color="k", ls="--", lw=1, label="actuator limit")
    fig.suptitle(f"Monte Carlo, N = {spec.n} per law: within {spec.position_bound_m:g} m and "
                 f"{spec.attitude_bound_deg:g} deg from {spec.deadline_s:g} s on")
    paths = {"distributions": str(save_figure(fig, out / "distributions.png"))}

    t = output_grid(spec.horizon_s, spec.output_step_s)
    keep = np.unique(np.linspace(0, t.size - 1, min(t.size, 201)).round().astype(int))
    ts = t[keep] / 1e3
    fig = Figure(figsize=(14, 4.5), layout="constrained")
    axes = fig.subplots(1, 2)
    for law in spec.laws:
        for ax, key in zip(axes, ("series_position_m", "series_attitude_deg")):
            rows = [r["result"][key] for r in records.values()
                    if r.get("status") == "ok" and r["params"]["law"] == law and key in r.get("result", {})]
            if not rows:
                continue
            A = np.array([np.r_[row, [np.nan] * (len(ts) - len(row))][:len(ts)] for row in rows], dtype=float)
            with np.errstate(all="ignore"):
                q = np.nanpercentile(A, [5, 50, 95], axis=0)
            ax.fill_between(ts, np.maximum(q[0], 1e-6), np.maximum(q[2], 1e-6), color=colors[law], alpha=0.2)
            ax.plot(ts, np.maximum(q[1], 1e-6), color=colors[law], label=f"{label[law]}: median, 5-95 %")
    for ax, bound, name in zip(axes, (spec.position_bound_m, spec.attitude_bound_deg),
                               ("|R - R_e| [m]", "attitude error [deg]")):
        ax.set_yscale("log")
        ax.axhline(bound, color="k", ls=":", lw=1, label="bound")
        ax.axvline(spec.deadline_s / 1e3, color="k", ls="--", lw=1, label="deadline")
        ax.set_xlabel("t [ks]")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle("Distance to the controller's z_e across the ensemble")
    paths["envelopes"] = str(save_figure(fig, out / "envelopes.png"))
    return paths
