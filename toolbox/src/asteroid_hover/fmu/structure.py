"""The FMUs' ModelStructure: which knowns each unknown depends on, and how.

Composed from ``codegen/c/ah_structure.json``, the dependencies of the traced functions the
generated C computes every variable with (:mod:`asteroid_hover.codegen.fmu_structure`), and
the wiring of those functions in the hand-written C (``ah_fmu.c``: which parameter fills which
element of the model constants' parameters ``p``, the controller data ``g`` and the initial
state; ``ah_model.c``: the equilibrium R_e, z_e and the multipliers of eq 17 from the body).
One source for the native FMUs (FMI 2.0 and 3.0, CoSimulation and ModelExchange) and the
pythonfmu FMUs, whose Python runs the same functions.

The knowns are named by their FMU variable names, and ``time`` for the independent variable
(declared in FMI 3.0 only):

* in continuous time (ModelExchange) and at communication points (CoSimulation), the knowns
  are the inputs, the continuous states and the time.  A plant output that is a state depends
  on itself (kind ``constant``: its directional derivative by itself is 1);
* in initialisation mode, the inputs, the parameters (every parameter is ``initial="exact"``)
  and the time.  Only the kinds ``dependent`` and ``constant`` apply there.  In a plant that
  carries a truth field, its choice ``gravity_model`` and the reference ``Pi_e[1]`` ... ``P_e[3]``
  are dependencies of every unknown there (over both choices of the field).

A dependency that holds for some value of a parameter is declared (the controller's outputs:
the union over its laws; the plant's initial state: over both ``use_offsets``; the plant's
derivatives: over the forces' switches, every force off, on with the Sun of the orbit at the
time, on with the Sun inputs), and so is the controller's switch to T = F = 0 off the Casimir
manifold (on the attitude inputs).

With a force on (``ah_plant_rhs``, ``ah_model.c``), der(z) is eq 9 at u + w, w the environment's
wrench (``ah_environment_wrench``) at the Sun ``ah_sun_direction(env, t)`` or at the Sun inputs
(``ah_environment_wrench_held``: normalised), ``env`` worked out from the forces' parameters by
``ah_environment_setup``.  Its dependencies are composed by the chain rule on the structure: a
row depends on what it depends on directly and on what the wrench's components it reads
(through u) depend on, with the least specific kind of the two factors.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Iterable

from ..codegen import C_DIR
from ..codegen.layout import CONTROLLER_DATA, MODEL_PARAMETERS
from ..core.components import CONTROLLER_OUTPUT_NAMES, DERIVED_NAMES, INPUT_NAMES
from ..core.controllers import LAW_CODES
from ..core.dynamics import STATE_NAMES
from ..core.fmu_parameters import (ENVIRONMENT_NAMES, INITIAL_STATE_NAMES, REFERENCE_STATE_NAMES, SHADOW_AXES_NAMES,
                                   SUN_INPUT_NAMES)
from ..core.params import LOOP_GAIN_INDICES

__all__ = ["STRUCTURE", "TIME", "Unknown", "plant_unknowns", "controller_unknowns", "unknowns", "dependency_attributes"]

#: The dependency data generated with the C.
STRUCTURE = C_DIR / "ah_structure.json"
#: The name of the independent variable as a known.
TIME = "time"
_SIZES = {"rotation_deg": 3, "position_offset": 3}


@dataclass(frozen=True)
class Unknown:
    """One unknown of the ModelStructure.

    Attributes
    ----------
    name
        The FMU variable.
    continuous
        Known -> dependency kind in continuous time and at communication points.
    initial
        Known -> dependency kind in initialisation mode.
    cancelled, initial_cancelled
        Knowns that are no dependency although the generated C computes with them: they enter
        only through terms that cancel identically, so a change moves the unknown by round-off.
    """

    name: str
    continuous: dict[str, str]
    initial: dict[str, str]
    cancelled: frozenset[str] = frozenset()
    initial_cancelled: frozenset[str] = frozenset()


@lru_cache(maxsize=1)
def _functions() -> dict:
    return json.loads(STRUCTURE.read_text(encoding="utf-8"))["functions"]


def _index(symbol: str) -> int:
    return int(symbol.split("[")[1].rstrip("]"))


class _Wiring:
    """Data symbols of the traced functions -> the parameters they are worked out from."""

    def __init__(self) -> None:
        self.f = _functions()

    def params(self, symbols: Iterable[str]) -> set[str]:
        out: set[str] = set()
        for s in symbols:
            out |= self.symbol(s)
        return out

    @lru_cache(maxsize=None)  # noqa: B019 (one wiring per composition)
    def symbol(self, s: str) -> frozenset[str]:
        base = s.split("[")[0]
        if base == "p":
            return frozenset({MODEL_PARAMETERS[_index(s)]})
        if base == "k":
            return frozenset(self.params(self.f["ah_model_constants"][_index(s)]["data"]))
        if base == "n":  # the axis direction of the `axis` parameter
            return frozenset({"axis"})
        if base == "R_e":  # the outer root of the radial balance on a grid scaled by the synchronous radius
            used = self.f["ah_radial_balance"][0]["data"] + self.f["ah_synchronous_radius"][0]["data"]
            return frozenset(self.params(used) | {"axis"})
        if base == "z_e":
            return frozenset(self.params(self.f["ah_equilibrium_state"][_index(s)]["data"]))
        if base in _SIZES:
            return frozenset({f"{base}[{_index(s) + 1}]"})
        if base == "rate_scale":
            return frozenset({base})
        if base == "g":
            return frozenset(self._controller_data(_index(s)))
        if base == "env":  # the forces' data (ah_fmu.c: ah_environment_setup(ep, omega))
            return frozenset(self.params(self.f["ah_environment_setup"][_index(s)]["data"]))
        if base == "ep":  # codegen.forces.ENV_PARAMETERS
            return frozenset({(ENVIRONMENT_NAMES + SHADOW_AXES_NAMES)[_index(s)]})
        if base == "omega":
            return frozenset({"omega"})
        raise KeyError(f"ah_structure.json: no wiring for the data symbol {s!r}")

    def _controller_data(self, i: int) -> set[str]:
        """What g[i] is filled from (ah_fmu.c build, ah_controller_finish)."""
        name, at = next((n, i - at) for n, (at, size) in CONTROLLER_DATA.items() if at <= i < at + size)
        z_e = self.params(f"z_e[{j}]" for j in range(18))
        if name == "z_e":
            return set(self.symbol(f"z_e[{at}]"))
        if name == "R_e":
            return set(self.symbol("R_e"))
        if name == "mu":  # least squares of eq 17 at z_e: grad H(z_e) on the Casimir gradients
            return z_e | self.params(f"k[{j}]" for j in range(len(self.f["ah_model_constants"])))
        if name == "F_e":  # F_C(z_e) with g[F_e] = 0
            e = self.f["ah_energy_error"][0]
            own = f"g[{CONTROLLER_DATA['F_e'][0]}]"
            return z_e | self.params(d for d in e["data"] if d != own)
        if name == "rest_rates":  # eq 9's Pi and P rates at z_e with u = 0
            row = self.f["ah_rhs"][at if at < 3 else 12 + at]
            return self.params(row["data"]) | self.params(f"z_e[{_index(v)}]" for v in row["vars"] if v[0] == "z")
        if name == "eta":  # the FMU's parameter of the same gain
            return {f"eta{LOOP_GAIN_INDICES[at]}"}
        if CONTROLLER_DATA[name][1] == 3:
            return {f"{name}[{at + 1}]"}
        return {name}


def _initial_kind(kind: str) -> str:
    """A continuous-time kind as an initialisation kind: only a numeric factor stays constant."""
    return "constant" if kind == "constant" else "dependent"


def _merge(kinds: list[dict[str, str]]) -> dict[str, str]:
    """The dependencies that hold whichever of several alternatives (laws) is chosen."""
    out: dict[str, str] = {}
    for known in sorted(set().union(*kinds)):
        seen = [k.get(known) for k in kinds]
        present = {s for s in seen if s is not None}
        if len(present) == 1 and None not in seen:
            out[known] = present.pop()
        elif present <= {"constant", "fixed"}:
            out[known] = "fixed"  # a factor that depends on the parameter choosing the alternative
        else:
            out[known] = "dependent"
    return out


def _vars(entry: dict, names: dict[str, str], key: str = "vars") -> dict[str, str]:
    """An entry's continuous-time dependencies (or its cancelled arguments) renamed ("z[3]" -> "alpha[1]")."""
    out = {}
    for sym in entry[key]:
        base = sym.split("[")[0]
        if base in names:
            out[names[base] if base == "t" else names[base][_index(sym)]] = entry["vars"].get(sym, "")
    return out


_VARYING = ("z", "u", "t", "x", "r", "s", "sun")
#: The dependency kinds from the most to the least specific.
_KINDS = ("constant", "fixed", "dependent")
#: The parameter choosing the Sun of the forces (ah_fmu.c: the inputs or the orbit), read by no traced function.
_SUN_SOURCE = "sun.source"


def _least(*kinds: str) -> str:
    """The kind of a sum or a product of factors of ``kinds``: the least specific."""
    return max(kinds, key=_KINDS.index)


def _chain(outer: dict[str, str], inner: list[dict[str, str]], through: str) -> dict[str, str]:
    """``outer``'s dependencies (symbol -> kind) with each argument ``through``[j] it has replaced by what
    ``inner``[j] depends on (the chain rule: d f(x, g(x))/dx = f_x + f_g g_x)."""
    out = {s: k for s, k in outer.items() if s.split("[")[0] != through}
    for s, k in outer.items():
        if s.split("[")[0] == through:
            for v, kv in inner[_index(s)].items():
                out[v] = _least(out.get(v, "constant"), k, kv)
    return out


def _forced_rhs(f: dict, i: int) -> list[dict]:
    """Row i of eq 9 with the environment's wrench in u (ah_model.c's plant_input), as the entries
    {"vars", "data", "cancelled"} of its two Sun sources: the orbit at the time, the Sun inputs."""
    rhs = f["ah_rhs"][i]
    u = {s: k for s, k in rhs["vars"].items() if s[0] == "u"}
    if not u:  # a row the input does not enter
        return []
    sun_at_t = [e["vars"] for e in f["ah_sun_direction"]]
    out = []
    for wrench, at_t in ((f["ah_environment_wrench"], True), (f["ah_environment_wrench_held"], False)):
        rows = [_chain(e["vars"], sun_at_t, "sun") if at_t else e["vars"] for e in wrench]
        read = [wrench[_index(s)] for s in u]   # the wrench's components this row reads
        data = set(rhs["data"]).union(*(e["data"] for e in read))
        if at_t:  # the Sun's components they read
            data |= set().union(*(f["ah_sun_direction"][_index(v)]["data"] for e in read for v in e["vars"]
                                  if v.startswith("sun[")))
        row = dict(rhs["vars"])
        for v, k in _chain(u, rows, "u").items():
            row[v] = _least(row.get(v, "constant"), k)
        cancelled = set().union(*(e["cancelled"] for e in read))   # e.g. the tide's torque (see docs/fmus.md)
        out.append({"vars": row, "data": sorted(data), "cancelled": sorted(cancelled)})
    return out


def _cancelled_data(w: _Wiring, *entries: dict) -> set[str]:
    return w.params(s for e in entries for s in e["cancelled"] if s.split("[")[0] not in _VARYING)


def plant_unknowns(truth: bool = False) -> list[Unknown]:
    """The plant's outputs (the 18 states, the derived outputs) and the derivatives ``der(x)``; ``truth``:
    of a plant that carries a truth field (its ``gravity_model`` chooses it or degree 2)."""
    f, w = _functions(), _Wiring()
    names = {"z": STATE_NAMES, "u": INPUT_NAMES}
    forced_names = {**names, "sun": SUN_INPUT_NAMES, "t": TIME}
    at_body = f["ah_initial_state_at_body"]

    def z0(i: int) -> set[str]:  # the initial state: eq 67's offsets about z_e, or the explicit state
        return {"use_offsets", INITIAL_STATE_NAMES[i]} | w.params(at_body[i]["data"])

    def initial(entry: dict, at_start: dict) -> dict[str, str]:
        """Either branch of the initial state: eq 67's offsets (at_start: the composition) or explicit."""
        out = {n: "dependent" for n in w.params(at_start["data"]) | w.params(entry["data"]) | {"use_offsets"}}
        out.update((INITIAL_STATE_NAMES[_index(sym)], "dependent") for sym in entry["vars"] if sym[0] == "z")
        for known, kind in _vars(entry, {"u": INPUT_NAMES}).items():
            out[known] = _initial_kind(kind)
        return out

    def unknown(name: str, entry: dict, at_start: dict, forced: list[dict] = ()) -> Unknown:
        init = initial(entry, at_start)
        noise = (_cancelled_data(w, entry, at_start) | set(_vars(entry, {"u": INPUT_NAMES}, "cancelled"))
                 | {INITIAL_STATE_NAMES[_index(s)] for s in entry["cancelled"] if s[0] == "z"})
        continuous = _vars(entry, names)
        cancelled = set(_vars(entry, names, "cancelled"))
        if forced:  # the union over the forces off and on with either Sun
            continuous = _merge([continuous, *(_vars(e, forced_names) for e in forced)])
            for e in forced:
                noise |= _cancelled_data(w, e)
                cancelled |= {STATE_NAMES[_index(s)] for s in e["cancelled"] if s[0] == "z"}
                init.update((n, "dependent") for n in w.params(e["data"]) | {_SUN_SOURCE})
                for sym, kind in e["vars"].items():
                    base = sym.split("[")[0]
                    if base == "z" and sym not in entry["vars"]:   # a state the wrench alone reads
                        init.update((n, "dependent") for n in z0(_index(sym)))
                    elif base in ("sun", "t"):
                        init[forced_names[base] if base == "t" else forced_names[base][_index(sym)]] = \
                            _initial_kind(kind)
        return Unknown(name, continuous, init, frozenset(cancelled - set(continuous)), frozenset(noise - set(init)))

    out = [Unknown(name, {name: "constant"}, {n: "dependent" for n in z0(i)},
                   initial_cancelled=frozenset(_cancelled_data(w, at_body[i]) - z0(i)))
           for i, name in enumerate(STATE_NAMES)]
    out += [unknown(name, e, s) for name, e, s in zip(DERIVED_NAMES, f["ah_plant_outputs"],
                                                      f["ah_plant_outputs_at_start"])]
    out += [unknown(f"der({name})", e, s, _forced_rhs(f, i))
            for i, (name, e, s) in enumerate(zip(STATE_NAMES, f["ah_rhs"], f["ah_rhs_at_start"]))]
    return [_in_a_truth_field(u) for u in out] if truth else out


def _reference_initial(i: int) -> set[str]:
    """What state component i of z0 is worked out from in a truth field (``core.scenarios.initial_components``
    about the reference parameters Pi_e ... P_e): Pi0 = s Pi_e, the triad rotated by the rotation vector
    rotation_deg (each component of all three of each vector), R0 = R_e + |R_e| position_offset, P0 = s P_e;
    or the explicit state."""
    block = STATE_NAMES[i].split("[")[0]
    k = i % 3
    own = {"use_offsets", INITIAL_STATE_NAMES[i]}
    if block in ("Pi", "P"):
        return own | {"rate_scale", REFERENCE_STATE_NAMES[i]}
    first = i - k
    vector = set(REFERENCE_STATE_NAMES[first:first + 3])
    if block == "R":
        return own | vector | {f"position_offset[{k + 1}]"}
    return own | vector | {f"rotation_deg[{j}]" for j in (1, 2, 3)}


#: The derived outputs that read z_e itself (besides the state): |R - R_e| and the attitude error.
_READS_REFERENCE = {"position_error": REFERENCE_STATE_NAMES[12:15], "attitude_error_deg": REFERENCE_STATE_NAMES[3:12]}


def _in_a_truth_field(u: Unknown) -> Unknown:
    """A plant unknown of an FMU that carries a truth field: the dependencies over both choices of
    ``gravity_model`` (degree 2: ``u``; the field: below).

    In the field, z_e is the parameters Pi_e ... P_e (the offsets' and the error outputs' reference) and
    the potential the field's.  The inertia term of the whole field gives a torque of the attitude, which
    cancels identically in eq 7 (whose inertia term sees the point mass only): eq 9's Pi rates depend on
    alpha, beta, gamma there (``dependent``; a field with the paper's truncation ``point_mass`` keeps the
    cancellation, so its ModelStructure declares more than it uses, never less).  In initialisation an
    unknown depends on ``gravity_model``, on what the z0 components its continuous-time knowns are
    depend on (:func:`_reference_initial`), on its own inputs and body parameters (as in degree 2) and,
    for the error outputs, on z_e.
    """
    continuous = {**dict.fromkeys(u.cancelled, "dependent"), **u.continuous}
    if u.name in STATE_NAMES:
        field_initial = _reference_initial(STATE_NAMES.index(u.name))
    else:
        field_initial = set(_READS_REFERENCE.get(u.name, ()))
        for known in continuous:
            if known in STATE_NAMES:
                field_initial |= _reference_initial(STATE_NAMES.index(known))
    initial = {**dict.fromkeys(field_initial | {"gravity_model"}, "dependent"), **u.initial}
    return replace(u, continuous=continuous, initial=initial, cancelled=frozenset(),
                   initial_cancelled=u.initial_cancelled - set(initial))


def controller_unknowns(laws: Iterable[str] = tuple(LAW_CODES)) -> list[Unknown]:
    """The controller's outputs T, F (over ``laws``, by default every law: ``law`` chooses; the
    ModelExchange interface runs laws 0-2) and F_C - F_C(z_e)."""
    f, w = _functions(), _Wiring()
    names = {"z": STATE_NAMES, "t": TIME}
    switch = {n: "dependent" for n in _vars(f["ah_casimir_residual"][0], names)}  # T = F = 0 off the manifold

    def unknown(name: str, now: list[dict], at_start: list[dict], extra: dict[str, str]) -> Unknown:
        continuous = _merge([{**switch, **_vars(e, names)} for e in now])
        initial = {**extra, **{n: "dependent" for e in at_start for n in w.params(e["data"])}}
        initial.update((n, _initial_kind(k)) for n, k in _merge(
            [{**switch, **_vars(e, names)} for e in at_start]).items())
        cancelled = {n for e in now for n in _vars(e, names, "cancelled")} - set(continuous)
        noise = ({n for e in at_start for n in _vars(e, names, "cancelled")} | _cancelled_data(w, *at_start))
        return Unknown(name, continuous, initial, frozenset(cancelled), frozenset(noise - set(initial)))

    laws = {law: f"ah_control_{law}" for law in laws}
    out = []
    for i, name in enumerate(CONTROLLER_OUTPUT_NAMES[:6]):
        now = [f[fn][i] for fn in laws.values()]
        at_start = [f[fn if law != "robust" else "ah_control_robust_at_start"][i] for law, fn in laws.items()]
        out.append(unknown(name, now, at_start, {"law": "dependent"}))
    e = f["ah_energy_error"]
    out.append(unknown(CONTROLLER_OUTPUT_NAMES[6], e, e, {}))
    return out


def unknowns(model_id: str, laws: Iterable[str] = tuple(LAW_CODES), truth: bool = False) -> dict[str, Unknown]:
    """The unknowns of ``AsteroidSpacecraft`` (``truth``: carrying a truth field) or ``HoveringController``
    (over ``laws``) by variable name."""
    made = plant_unknowns(truth) if model_id == "AsteroidSpacecraft" else controller_unknowns(laws)
    return {u.name: u for u in made}


def dependency_attributes(deps: dict[str, str], ref: dict[str, int]) -> dict[str, str]:
    """The ``dependencies`` and ``dependenciesKind`` of an unknown: its knowns that the model
    description can name (``ref``: name -> index in FMI 2.0, value reference in FMI 3.0), ascending."""
    known = sorted((ref[name], kind) for name, kind in deps.items() if name in ref)
    return {"dependencies": " ".join(str(r) for r, _ in known), "dependenciesKind": " ".join(k for _, k in known)}
