"""The native FMUs' ModelStructure against the FMUs themselves, in every interface.

The declared structure (fmu/structure.py, from the dependency data generated with the C)
is read back from each built model description with fmpy.  Each known is perturbed in
turn (the inputs, the parameters, in ModelExchange the continuous states, in FMI 3.0
ModelExchange the time) from several baselines that exercise every branch (each law, the
actuator limits binding, both kinds of initial state, the plant's forces on with either Sun, in
the body's shadow and at its edge), and every unknown that changes (bit
for bit, NaN-aware) must declare that known; every declared known must change its unknown
from some baseline.  A declared ``constant`` or ``fixed`` kind is checked too: the change is
linear in the perturbation, with the same factor at another state (``fixed``) and for other
parameters (``constant``).
"""

from __future__ import annotations

import numpy as np
import pytest

from asteroid_hover.core.components import STATE_SCALE
from asteroid_hover.core.controllers import LAW_CODES
from asteroid_hover.core.dynamics import STATE_NAMES
from asteroid_hover.core.params import Config
from asteroid_hover.fmu import structure
from fmu_driver import Instance

PLANT, CONTROLLER = "AsteroidSpacecraft", "HoveringController"
#: The laws the ModelExchange interface runs (law 3 has internal states only doStep integrates).
ME_LAWS = ("none", "paper", "damping")
INTERFACES = [(v, i) for v in (2, 3) for i in ("CoSimulation", "ModelExchange")]


def _declared(md, group: str) -> dict[str, dict[str, str]]:
    """Unknown -> {known: kind} of one ModelStructure group."""
    out = {}
    for u in getattr(md, group):
        assert u.dependencies is not None, f"{u.variable.name}: no dependencies (means: on every known)"
        kinds = u.dependenciesKind or ["dependent"] * len(u.dependencies)
        out[u.variable.name] = {d.name: k for d, k in zip(u.dependencies, kinds)}
    return out


def _changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return ~((a == b) | (np.isnan(a) & np.isnan(b)))


def _perturbed(var, value, sign: int = 1):
    """A nearby value of a known (an actuator limit of 0, unlimited, becomes one that binds; an
    explicit attitude stays within the Casimir tolerance of 1e-6); ``sign`` -1: the other side."""
    if var.type == "Boolean":
        return not value
    if var.name == "gravity_model":  # the carried field or degree 2 (the others are no choice of this FMU)
        return int(var.start) if value == 0 else 0
    if var.type in ("Integer", "Int32"):
        up = value + 1 if value < int(var.max) else value - 1
        return up if sign > 0 else (value - 1 if value > int(var.min) else value + 1)
    step = 1e-7 if var.name[:3] in ("alp", "bet", "gam") and ("0[" in var.name or "_e[" in var.name) else 1e-3
    return value * (1.0 + sign * step) if value != 0.0 else sign * 1e-9


def _z_off(config: Config) -> dict[str, float]:
    """A state off z_e in every block, on the Casimir manifold (for the controller's inputs)."""
    from asteroid_hover.core.dynamics import Model
    from asteroid_hover.core.equilibrium import find_equilibrium
    from asteroid_hover.core.params import InitialCondition
    from asteroid_hover.core.scenarios import initial_state

    off = InitialCondition(rotation_deg=(1.0, -2.0, 6.0), position_offset=(0.01, 0.02, -0.01), rate_scale=1.01)
    z = initial_state(config.with_(initial=off), find_equilibrium(config, Model(config.asteroid, config.spacecraft)))
    z[:2] = 0.01 * z[2]  # spin about every axis too
    return dict(zip(STATE_NAMES, map(float, z)))


def _shadow_suns(path, interface: str, baseline: dict) -> list[list[float]]:
    """Sun inputs for the plant's initial state at ``baseline``: behind the body (the spacecraft deep in its
    shadow), and grazing it from outside and from inside (the ray to the Sun misses or cuts the shadowing
    ellipsoid by 1e-9 of its size: a perturbation that moves the edge at first order flips the shadow from
    one side or the other).  In the ellipsoid's unit-sphere coordinates y = x / a, the ray's direction at
    angle asin((1 +- 1e-9) / |y|) from the centre's, its tangent point off every axis."""
    inst = Instance(path, interface)
    try:
        inst.enter_init(1000.0)
        inst.set(baseline)
        z = inst.get(list(STATE_NAMES))
        axes = inst.get([f"shadow.semi_axes_m[{i}]" for i in (1, 2, 3)])
    finally:
        inst.close()
    R = z[12:15]
    r = np.array([z[3:6] @ R, z[6:9] @ R, z[9:12] @ R])   # the asteroid frame
    y = r / axes
    n = np.linalg.norm(y)
    e = y / n
    # the tangent point ~ p: of the diagonals, the one with the largest smallest component off e
    candidates = [v - (v @ e) * e for v in np.array([[1, 1, 1], [1, -1, 1], [1, 1, -1], [-1, 1, 1]], dtype=float)]
    p = max((v / np.linalg.norm(v) for v in candidates), key=lambda v: np.min(np.abs(v)))
    out = [list(-r / np.linalg.norm(r))]
    for margin in (1e-9, -1e-9):
        sin = (1.0 + margin) / n
        s = axes * (-np.sqrt(1.0 - sin * sin) * e + sin * p)
        out.append(list(s / np.linalg.norm(s)))
    return out


def _forced(path, interface: str, offsets: dict, explicit: dict) -> list[dict]:
    """The forces on (the tide, SRP with an offset centre of pressure, the shadow; the Sun's angles off 0): the
    Sun of the orbit from eq 67's offsets and from the explicit state, and the Sun inputs behind the body (from
    the offsets) and grazing its shadow (from the explicit state: :func:`_shadow_suns`)."""
    on = {**offsets, "tide.enabled": True, "srp.enabled": True, "shadow.enabled": True, "sun.inclination_deg": 6.0,
          "sun.node_deg": 2.0, "sun.periapsis_deg": 66.0, "sun.mean_anomaly_deg": 101.7,
          "sun.pole_longitude_deg": 69.9, "sun.prime_meridian_deg": 37.0,
          "srp.centre_of_pressure_m[1]": 0.1, "srp.centre_of_pressure_m[2]": -0.2, "srp.centre_of_pressure_m[3]": 0.3}
    on_explicit = {**on, "use_offsets": False, **explicit}
    names = ("sun_direction[1]", "sun_direction[2]", "sun_direction[3]")
    behind = _shadow_suns(path, interface, on)[0]
    grazing = _shadow_suns(path, interface, on_explicit)[1:]
    return [on, on_explicit, {**on, "sun.source": 1, **dict(zip(names, behind))},
            *({**on_explicit, "sun.source": 1, **dict(zip(names, s))} for s in grazing)]


def _baselines(model: str, interface: str, config: Config, path=None) -> list[dict]:
    if model == PLANT:
        # large angles: an angle enters some components at third order only (a rotation vector)
        offsets = {"rotation_deg[1]": 20.0, "rotation_deg[2]": -30.0, "rotation_deg[3]": 40.0, "rate_scale": 1.01,
                   "position_offset[1]": 0.01, "position_offset[2]": 0.02, "position_offset[3]": -0.01}
        # an explicit state other than the offsets' in every component off the attitude (which stays
        # on the manifold)
        explicit = {n.replace("[", "0["): v if n[0] in "abg" else v * 1.001 + 1e-3 * s
                    for (n, v), s in zip(_z_off(config).items(), STATE_SCALE)}
        # axis -u and v (a perturbation of axis by 1 reaches v, -v): the v axis has an equilibrium
        # when c22 is small (the default body has none there)
        # the Sun's parameters where each perturbation is valid (a Keplerian orbit, the pole off the ecliptic's)
        offsets.update({"sun.eccentricity": 0.1, "sun.pole_latitude_deg": 45.0})
        return [offsets, {**offsets, "axis": 1, "c22": 1e-3}, {**offsets, "axis": 2, "c22": 1e-3},
                {**offsets, "use_offsets": False, **explicit}, *_forced(path, interface, offsets, explicit)]
    laws = (0, 1, 2) if interface == "ModelExchange" else (0, 1, 2, 3)
    # the roll gains eta5, eta9 (0 by default) set: they act at second order in the rotation off z_e
    z = {**_z_off(config), "eta5": 1e-2, "eta9": 1e-2}
    bases = [{**z, "law": law} for law in laws]
    bases += [{**z, "law": law, "max_torque": 1e-6, "max_force": 1e-6} for law in laws[1:]]  # the limits bind
    return bases


def _readings(path, interface: str, baseline: dict, knowns: list, unknowns: list[str], start: float,
              initial: bool) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The unknowns at the baseline, and with each known perturbed in turn (initialisation mode,
    or after it: the inputs, in ModelExchange the states and, FMI 3.0, the time)."""
    inst = Instance(path, interface)
    states = [n for n in STATE_NAMES[:inst.nx]]
    try:
        inst.enter_init(start)
        inst.set(baseline)
        if not initial:
            inst.exit_init()
            if inst.me:
                inst.set_time(start)
        ref = inst.get(unknowns)
        assert initial or np.all(np.isfinite(ref)), dict(zip(unknowns, ref))
        got = {}
        for var in knowns:
            before = inst.value(var.name)
            for sign in (1, -1):  # the other side when the first is invalid (no equilibrium, law 3 in ME)
                inst.set({var.name: _perturbed(var, before, sign)})
                got[var.name] = inst.get(unknowns)
                if not np.all(np.isnan(got[var.name])):
                    break
            inst.set({var.name: before})
        if not initial and inst.me:
            x = inst.states()
            for i, name in enumerate(states):
                xp = x.copy()
                xp[i] += 1e-6 * STATE_SCALE[i]
                inst.set_states(xp)
                got[name] = inst.get(unknowns)
            inst.set_states(x)
            if inst.version == 3:
                inst.set_time(start + 1.0)
                got["time"] = inst.get(unknowns)
                inst.set_time(start)
        assert np.array_equal(inst.get(unknowns), ref, equal_nan=True)  # restoring restores
        return ref, got
    finally:
        inst.close()


def _observed(runs: list[tuple[np.ndarray, dict[str, np.ndarray]]], unknowns: list[str],
              cancelled: dict[str, frozenset[str]]) -> dict[str, set[str]]:
    """Unknown -> the knowns that change it (bit for bit) from some baseline; a perturbation that
    makes the parameters invalid (every unknown NaN) tells nothing and is not counted.

    A known whose terms cancel identically in the generated expressions (``cancelled``, from the
    same dependency data) moves the C's result by round-off only: it must stay within 1e-9 of
    the unknown's largest magnitude over the runs, and is not counted."""
    values = np.array([r for ref, got in runs for r in (ref, *got.values())])
    scale = np.nan_to_num(np.nanmax(np.where(np.isfinite(values), np.abs(values), np.nan), axis=0))
    seen: dict[str, set[str]] = {u: set() for u in unknowns}
    for ref, got in runs:
        for known, row in got.items():
            if np.all(np.isnan(row)):
                continue
            for k, (u, changed) in enumerate(zip(unknowns, _changed(ref, row))):
                if not changed:
                    continue
                if known in cancelled[u]:
                    assert abs(row[k] - ref[k]) <= 1e-9 * scale[k], (u, known, row[k] - ref[k], scale[k])
                else:
                    seen[u].add(known)
    return seen


#: Declared dependencies that move their unknown by round-off only, so that they may not show: the
#: Casimir residual of eq 67's initial triad, an exact rotation of z_e's (orthonormal for every
#: angle; the dependency data over-approximate it through the normalised rotation axis).
ROUND_OFF_ONLY = {"casimir_residual": {f"rotation_deg[{i}]" for i in (1, 2, 3)}}


def _check(declared: dict[str, dict[str, str]], seen: dict[str, set[str]], knowns: set[str], what: str,
           inactive: dict[str, set[str]], initial: bool = False):
    """Observed == declared; ``inactive``: declared knowns that cannot act in this interface
    (ModelExchange refuses law 3: what only the robust law depends on never acts there)."""
    for u, deps in declared.items():
        assert seen[u] <= set(deps), f"{what}: {u} changes with undeclared {sorted(seen[u] - set(deps))}"
        unseen = set(deps) & knowns - inactive.get(u, set()) - seen[u] - (
            ROUND_OFF_ONLY.get(u, set()) if initial else set())
        assert not unseen, f"{what}: {u} declares {sorted(unseen)}, never seen"


@pytest.mark.parametrize("version,interface", INTERFACES)
@pytest.mark.parametrize("model", [PLANT, CONTROLLER])
def test_declared_dependencies_are_the_observed_ones(native_fmus, model, version, interface):
    """Outputs and Derivatives after initialisation, InitialUnknowns in it: declared == observed."""
    check_structure(native_fmus[version][model], model, version, interface)


def check_structure(path, model: str, version: int = 2, interface: str = "CoSimulation") -> None:
    """Declared == observed for one FMU in one interface (the pythonfmu FMUs too: tests/test_fmus.py)."""
    inst = Instance(path, interface)
    md, nx = inst.md, inst.nx
    inst.close()
    config = Config()
    start = 1000.0  # the paper's law schedules eta13(t): its time constant acts by then
    params = [v for v in md.modelVariables if v.causality == "parameter"]
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    bases = _baselines(model, interface, config, path)
    truth = any(v.name == "gravity_model" and int(v.start) != 0 for v in params)
    if truth:  # a plant carrying a truth field: it with a reference off the axes (no symmetry), and degree 2
        reference = {n.replace("[", "_e["): v if n[0] in "abg" else v * 1.001 + 1e-3 * s
                     for (n, v), s in zip(_z_off(config).items(), STATE_SCALE)}
        bases += [{**b, **reference} for b in bases] + [{**b, "gravity_model": 0} for b in bases]

    initial = _declared(md, "initialUnknowns")
    names = list(initial)
    runs = [_readings(path, interface, b, inputs + params, names, start, True) for b in bases]
    if version == 3:  # the start time is a known: the same baselines started 1 s later
        runs += [(ref, {"time": _readings(path, interface, b, [], names, start + 1.0, True)[0]})
                 for b, (ref, _) in zip(bases, runs[:len(bases)])]
    knowns = {v.name for v in inputs + params} | ({"time"} if version == 3 else set())
    made = structure.unknowns(model, truth=truth)
    acting = structure.unknowns(model, ME_LAWS if interface == "ModelExchange" else tuple(LAW_CODES), truth=truth)
    cancelled = {n: u.initial_cancelled for n, u in made.items()}
    _check(initial, _observed(runs, names, cancelled), knowns, f"{model} FMI {version}.0 {interface} InitialUnknowns",
           {n: set(u.initial) - set(acting[n].initial) for n, u in made.items()}, initial=True)

    continuous = {**_declared(md, "outputs"), **_declared(md, "derivatives")}
    names = list(continuous)
    runs = [_readings(path, interface, b, inputs, names, start, False) for b in bases]
    knowns = {v.name for v in inputs}
    if interface == "ModelExchange":
        knowns |= set(STATE_NAMES[:nx]) | ({"time"} if version == 3 else set())
    cancelled = {n: u.cancelled for n, u in made.items()}
    _check(continuous, _observed(runs, names, cancelled), knowns, f"{model} FMI {version}.0 {interface} "
           "Outputs/Derivatives", {n: set(u.continuous) - set(acting[n].continuous) for n, u in made.items()})


def _factors(path, interface, baseline: dict, unknown: str, known: str, shift: float) -> tuple[float, float]:
    """(y(v + d) - y(v)) / d and (y(v + 2d) - y(v)) / 2d at the state moved by ``shift`` (relative)."""
    inst = Instance(path, interface)
    try:
        inst.enter_init(1000.0)
        inst.set(baseline)
        inst.exit_init()
        inst.set_time(1000.0)
        x = inst.states()
        x *= 1.0 + shift * np.linspace(-1.0, 1.0, len(x))
        inst.set_states(x)
        states = list(STATE_NAMES[:inst.nx])

        def at(d: float) -> float:
            if known in states:
                xd = x.copy()
                xd[states.index(known)] += d
                inst.set_states(xd)
            else:
                inst.set({known: base + d})
            y = inst.get([unknown])[0]
            inst.set_states(x) if known in states else inst.set({known: base})
            return y

        base = 0.0 if known in states else inst.value(known)
        scale = STATE_SCALE[states.index(known)] if known in states else 1.0 + abs(base)
        d = 1e-2 * scale
        y0, y1, y2 = at(0.0), at(d), at(2.0 * d)
        return (y1 - y0) / d, (y2 - y0) / (2.0 * d)
    finally:
        inst.close()


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("model", [PLANT, CONTROLLER])
def test_constant_and_fixed_kinds_are_linear_factors(native_fmus, model, version):
    """ModelExchange: each declared constant or fixed dependency is linear in its known (the same
    factor for a step d and 2d: a nonlinear one differs by ~1e-2 here), with the same factor at
    another state; a constant one also for another mass and inertia."""
    path = native_fmus[version][model]
    inst = Instance(path, "ModelExchange")
    md = inst.md
    inst.close()
    base = {} if model == PLANT else {**_z_off(Config()), "law": 2}
    other = {**base, "mass": 1.1 * _default(md, "mass"), "Izz": 1.05 * _default(md, "Izz")}
    declared = {**_declared(md, "outputs"), **_declared(md, "derivatives")}
    linear = [(u, k, kind) for u, deps in declared.items() for k, kind in deps.items() if kind in ("constant", "fixed")]
    if model == PLANT:
        assert {k for _, k, kind in linear if kind == "constant"} >= {"T[1]", "F[3]", "Pi[1]"}
        assert any(kind == "fixed" for *_, kind in linear)
    for u, k, kind in linear:
        c1, c2 = _factors(path, "ModelExchange", base, u, k, 0.0)
        assert c1 == pytest.approx(c2, rel=1e-6, abs=1e-300), (u, k, kind)
        assert _factors(path, "ModelExchange", base, u, k, 1e-2)[0] == pytest.approx(c1, rel=1e-6), (u, k, kind)
        if kind == "constant":
            assert _factors(path, "ModelExchange", other, u, k, 0.0)[0] == pytest.approx(c1, rel=1e-6), (u, k)


def _default(md, name: str) -> float:
    return float(next(v.start for v in md.modelVariables if v.name == name))
