"""Design studies at scale: stability maps, gain studies, asteroid presets (issue 7).

Each study is a list of independent cases run by :mod:`asteroid_hover.studies.batch` (local
processes by default, Dask distributed on request) and written as a table
(``table.csv`` and ``table.parquet``), figures (PNG) and a JSON summary
(``summary.json``), each written atomically, next to the per-case store ``results.jsonl`` that makes a study
resumable.  The Monte Carlo study is in :mod:`asteroid_hover.studies.montecarlo`.

Parameters of a study are named by their TOML key (``sigma_x``, ``c20``,
``omega``, ``eta10``, ...; or the full ``section.key``), see :data:`PARAMETERS`.
A case is a dict of overrides of the base parameter file; its id is a hash of the
overrides (:func:`asteroid_hover.studies.batch.case_id`).

``map-stability``  (:func:`stability_map_study`, :func:`write_stability_map`)
    The natural (uncontrolled) relative equilibrium at each grid point: the
    energy-Casimir verdict (:func:`~asteroid_hover.analysis.energy_casimir.analyse`) and the
    linear verdict (eigenvalues of the reduced 12-state linearisation,
    :func:`~asteroid_hover.analysis.linear.reduced_plant`), with the region
    ``energy-Casimir certified`` (Lyapunov stable), ``spectrally stable (marginal), not
    certified`` (all eigenvalues on the imaginary axis, no certificate: e.g. gyroscopic
    stabilisation; undecided nonlinearly) or ``linearly unstable`` (an eigenvalue with
    Re > 0), the words of :mod:`asteroid_hover.analysis.verdicts`; grid points without
    a physical spacecraft are ``non-physical``, those where eq 16 has no root
    ``no equilibrium``.
``gain-study``  (:func:`gain_study`)
    Thresholds of each shaping gain from the sign conditions of eq 61
    (:func:`~asteroid_hover.analysis.gains.min_gains`), maps of the energy-Casimir region over
    pairs of gains, and simulations of the potential-shaping loop on either side of
    each threshold.
``presets``  (:func:`preset_report`)
    The equilibria of the paper's spacecraft at the asteroids of ``models/asteroids/``
    and their stability.
"""

from __future__ import annotations

import itertools
import math
import re
import time as _time
from copy import deepcopy
from dataclasses import replace
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ..analysis.energy_casimir import TangentForm, analyse
from ..analysis.gains import common_scale, min_gains
from ..analysis.linear import controller_jacobian
from ..analysis.reduced import REDUCED_SCALE, reduced_plant
from ..analysis.spectra import classify_spectrum, spectrum_bounds
from ..analysis.verdicts import (EC_CERTIFIED, EC_NOT_CERTIFIED, EC_UNDECIDED, LINEARLY_UNSTABLE, SPECTRALLY_STABLE,
                                combined)
from ..compiled.engine import resolve_engine, resolve_method
from ..core.controllers import HoveringController
from ..core.dynamics import Model
from ..core.equilibrium import radial_roots
from ..core.params import (GAIN_INDICES, PAPER_GAINS, Config, EquilibriumChoice, ParameterError, Shaping,
                           config_from_dict, load_config, read_toml)
from ..core.setup import Setup
from ..io import PRESET_DIR, jsonable, write_json, write_table
from ..sim.simulate import simulate
from .batch import MAX_CASES, Study, StudySpecError, clear_outputs, per_case, run_study

__all__ = [
    "PARAMETERS", "REGIONS", "StudySpecError", "resolve_name", "load_base", "apply_overrides", "parse_grid",
    "grid_cases", "natural_stability", "stability_map_study", "write_stability_map", "run_stability_map",
    "gain_pair_study", "gain_study", "preset_report",
]

#: Studyable parameters: short name -> (section.key, unit, meaning).
PARAMETERS: dict[str, tuple[str, str, str]] = {
    "mu": ("asteroid.mu", "m^3/s^2", "gravitational parameter"),
    "c20": ("asteroid.c20", "-", "harmonic C20 (unnormalised)"),
    "c22": ("asteroid.c22", "-", "harmonic C22 (unnormalised)"),
    "radius": ("asteroid.radius", "m", "reference radius"),
    "omega": ("asteroid.omega", "rad/s", "rotation rate"),
    "mass": ("spacecraft.mass", "kg", "spacecraft mass"),
    "ixx_per_mass": ("spacecraft.ixx_per_mass", "m^2", "Ixx / m (eq 64)"),
    "sigma_x": ("spacecraft.sigma_x", "-", "(Izz - Iyy)/Ixx (eq 65)"),
    "sigma_y": ("spacecraft.sigma_y", "-", "(Izz - Ixx)/Iyy (eq 65)"),
    **{f"eta{k}": (f"shaping.eta{k}", "N/m" if k >= 10 else "N m", f"shaping gain eta{k} (eqs 46-47)")
       for k in range(1, 13)},
}
_DOTTED = {v[0]: k for k, v in PARAMETERS.items()}

#: Regions of the stability map.
REGIONS = (EC_CERTIFIED, f"{SPECTRALLY_STABLE}, {EC_NOT_CERTIFIED}", LINEARLY_UNSTABLE, "non-physical",
           "no equilibrium", f"energy-Casimir {EC_UNDECIDED}")
REGION_COLORS = ("#2ca02c", "#1f77b4", "#d62728", "#bbbbbb", "#444444", "#ff7f0e")

#: The preset folder (repository layout).


# --------------------------------------------------------------------------- names and overrides
def resolve_name(name: str, allowed: Iterable[str] | None = None) -> str:
    """Short name of a parameter (``sigma_x``) from a short or dotted (``spacecraft.sigma_x``) name.

    Raises
    ------
    StudySpecError
        For an unknown name (the message lists the known ones).
    """
    short = _DOTTED.get(name, name)
    known = list(allowed) if allowed is not None else list(PARAMETERS)
    if short not in PARAMETERS or short not in known:
        raise StudySpecError(f"unknown parameter {name!r} (known: {', '.join(known)})")
    return short


def load_base(path: str | Path) -> dict[str, Any]:
    """The parsed TOML of a parameter file (validated), as a plain dict: the base of a study."""
    path = Path(path)
    data = read_toml(path)
    config_from_dict(data, source=str(path))
    data.pop("scenario", None)
    return data


def apply_overrides(base: Mapping[str, Any], overrides: Mapping[str, Any], source: str = "<study case>"):
    """The Config of ``base`` (a TOML dict) with ``overrides`` ({short or dotted name: value}) applied.

    Overriding ``sigma_x``/``sigma_y``/``ixx_per_mass`` of a base that gives ``inertia``
    first converts the base to the sigma form (eq 65).  Non-parameter keys of a case
    (``law``, ``sample``, ...) must be removed by the caller.
    """
    data = deepcopy(dict(base))
    for name, value in overrides.items():
        section, key = PARAMETERS[resolve_name(name)][0].split(".")
        table = data.setdefault(section, {})
        if section == "spacecraft" and key in ("sigma_x", "sigma_y", "ixx_per_mass") and "inertia" in table:
            ixx, iyy, izz = (float(x) for x in table.pop("inertia"))
            m = float(table.get("mass", 5000.0))
            table.update(ixx_per_mass=ixx / m, sigma_x=(izz - iyy) / ixx, sigma_y=(izz - ixx) / iyy)
        table[key] = float(value)
    return config_from_dict(data, source=source)


_RANGE = re.compile(r"^\s*([^:]+):([^:]+):([^:]+)(?::(lin|log))?\s*$")


def parse_grid(spec: str) -> tuple[str, list[float]]:
    """``NAME=START:STOP:N[:log]`` (N points, linear or geometric) or ``NAME=v1,v2,...``.

    >>> parse_grid("sigma_x=-1:1:5")
    ('sigma_x', [-1.0, -0.5, 0.0, 0.5, 1.0])
    """
    if "=" not in spec:
        raise StudySpecError(f"grid {spec!r}: expected NAME=START:STOP:N or NAME=v1,v2,...")
    name, values = spec.split("=", 1)
    name = resolve_name(name.strip())
    m = _RANGE.match(values)

    def number(text: str) -> float:
        try:
            return float(text)
        except ValueError:
            raise StudySpecError(f"grid {name}: cannot read {text.strip()!r} in {values!r} (a number expected)") \
                from None

    if m:
        start, stop, n = number(m.group(1)), number(m.group(2)), m.group(3).strip()
        if not re.fullmatch(r"-?\d+", n):
            raise StudySpecError(f"grid {name}: the number of points must be an integer, got {n!r}")
        if int(n) < 1:
            raise StudySpecError(f"grid {name}: empty grid (N = {n}; need N >= 1)")
        if int(n) > MAX_CASES:
            raise StudySpecError(f"grid {name}: N = {n} points, more than a study's limit of {MAX_CASES:,} cases")
        if m.group(4) == "log":
            if start <= 0 or stop <= 0:
                raise StudySpecError(f"grid {name}: a log grid needs START, STOP > 0")
            vals = np.geomspace(start, stop, int(n))
        else:
            vals = np.linspace(start, stop, int(n))
        out = [float(v) for v in vals]
    else:
        out = [number(v) for v in values.split(",") if v.strip()]
    return name, check_values(name, out)


def check_values(name: str, values: Sequence[float]) -> list[float]:
    """Finite values, at least one, no duplicates (rule of every grid axis)."""
    vals = [float(v) for v in values]
    if not vals:
        raise StudySpecError(f"grid {name}: empty grid (no values)")
    bad = [v for v in vals if not math.isfinite(v)]
    if bad:
        raise StudySpecError(f"grid {name}: values must be finite, got {bad[0]}")
    if len(set(vals)) != len(vals):
        raise StudySpecError(f"grid {name}: duplicate values")
    return vals


def grid_cases(grid: Mapping[str, Sequence[float]], base: Mapping[str, Any] | None = None) -> list[dict[str, float]]:
    """Cartesian product of the grid axes (first axis slowest), validated.

    Each axis's values are checked alone against the base (so that e.g. a negative
    ``omega`` fails before any work); combinations that are not physical (a sigma
    pair without a rigid body) are left to the study, which reports them as such.
    """
    if not grid:
        raise StudySpecError("grid: no parameter to vary")
    names = [resolve_name(n) for n in grid]
    if len(set(names)) != len(names):
        raise StudySpecError("grid: a parameter is given twice")
    axes = [check_values(n, grid[g]) for n, g in zip(names, grid)]
    if math.prod(map(len, axes)) > MAX_CASES:
        raise StudySpecError(f"grid: {' x '.join(str(len(a)) for a in axes)} = {math.prod(map(len, axes)):,} points, "
                             f"more than a study's limit of {MAX_CASES:,} cases")
    if base is not None:
        for n, vals in zip(names, axes):
            if PARAMETERS[n][0].startswith("spacecraft.sigma"):
                continue
            for v in vals:
                try:
                    apply_overrides(base, {n: v})
                except ParameterError as exc:
                    raise StudySpecError(f"grid {n}: value {v} is invalid: {exc}") from None
    return [dict(zip(names, combo)) for combo in itertools.product(*axes)]


# --------------------------------------------------------------------------- writers
def default_out(name: str) -> Path:
    return Path("build") / "studies" / name


# --------------------------------------------------------------------------- natural stability
def natural_stability(setup: Setup | Config, shaping: Shaping | None = None) -> dict[str, Any]:
    """Energy-Casimir and linear verdicts of the configured relative equilibrium.

    ``setup`` is the worked-out setup (a config is worked out here: once per grid
    point); ``shaping=None``: the natural (uncontrolled) equilibrium.  Returns R_e [m], the
    energy-Casimir verdict, the violated sign conditions, the number of non-positive
    tangent eigenvalues, the largest real part of the reduced linearisation [1/s],
    the linear verdict and the region (see :data:`REGIONS`).
    """
    setup = Setup.of(setup)
    model, eq = setup.model, setup.equilibrium
    form = TangentForm.at(model, eq)
    ec = analyse(model, eq, shaping, form)
    Ar, Br, V, _ = reduced_plant(model, eq.z_e)
    if shaping is not None and not shaping.is_zero:
        Ar = Ar + Br @ controller_jacobian(HoveringController(model, eq, shaping), eq.z_e) @ V
    ev, bounds = spectrum_bounds(Ar * REDUCED_SCALE[None, :] / REDUCED_SCALE[:, None], form.accuracy)
    verdict = classify_spectrum(ev, bounds=bounds)
    # Index of the projected Hessian: the tangent eigenvalues not proven positive, counted on the
    # scaled (non-dimensional, unit-diagonal) matrix of the certificate against its round-off bound.
    index = int(np.sum(ec.scaled_eigenvalues <= ec.margin_bound))
    if ec.stable:
        region = REGIONS[0]
    elif verdict == LINEARLY_UNSTABLE:
        region = REGIONS[2]
    elif ec.is_undecided:
        region = REGIONS[5]
    else:
        region = REGIONS[1]
    return {
        "R_e": eq.R_e,
        "n_roots": len(eq.roots),
        "energy_casimir_stable": bool(ec.stable),
        "energy_casimir": ec.status,
        "violated": " ".join(ec.violated),
        "n_nonpositive": index,
        "min_tangent_eigenvalue": float(ec.tangent_eigenvalues[0]),
        "energy_casimir_margin": ec.margin,
        "max_real_part": float(np.max(ev.real)),
        "linear_verdict": verdict,
        "verdict": combined(ec.status, verdict)[0],
        "region": region,
    }


def _map_point(params: dict, context: dict) -> dict:
    try:
        config = apply_overrides(context["base"], params)
    except ParameterError as exc:
        return {"region": "non-physical", "note": str(exc)}
    try:
        out = natural_stability(config)
    except ParameterError as exc:
        return {"region": "no equilibrium", "note": str(exc)}
    out["note"] = ""
    return out


def stability_map_chunk(params_list: Sequence[dict], context: dict) -> list[dict]:
    """Batch runner of map-stability (one record per grid point)."""
    return per_case(_map_point, params_list, context)


_MAP_COLUMNS = ("R_e", "n_roots", "energy_casimir_stable", "energy_casimir", "violated", "n_nonpositive", "min_tangent_eigenvalue",
                "energy_casimir_margin", "max_real_part", "linear_verdict", "verdict", "region", "note")


def stability_map_study(base: Mapping[str, Any], grid: Mapping[str, Sequence[float]], name: str = "map-stability",
                        axis: str | None = None) -> Study:
    """The stability-map study over a grid ({parameter: values}) of the base parameter file (TOML dict)."""
    base = deepcopy(dict(base))
    if axis is not None:
        base.setdefault("equilibrium", {})["axis"] = axis
        config_from_dict(base)
    allowed = [n for n in PARAMETERS if not n.startswith("eta")]
    for n in grid:
        resolve_name(n, allowed)
    cases = grid_cases(grid, base)
    return Study(name, stability_map_chunk, cases, context={"base": base, "study": "map-stability"})


def run_stability_map(base_path: str | Path, grid: Mapping[str, Sequence[float]], out_dir: str | Path | None = None,
                      *, axis: str | None = None, figures: bool = True, **run_kwargs: Any) -> dict[str, Any]:
    """Run map-stability and write ``table.csv``, ``map.png`` and ``summary.json`` into ``out_dir``."""
    base = load_base(base_path)
    study = stability_map_study(base, grid, axis=axis)
    out = Path(out_dir) if out_dir is not None else default_out("map-stability")
    run = run_study(study, out, **run_kwargs)
    return write_stability_map(run, study, out, base=study.context["base"], base_path=str(base_path),
                               figures=figures)


def write_stability_map(run, study: Study, out: Path, base: Mapping[str, Any], base_path: str = "",
                        figures: bool = True) -> dict[str, Any]:
    table = run.table
    for col in _MAP_COLUMNS:
        if col not in table.columns:
            table[col] = np.nan
    varied = list(study.cases[0].keys())
    table = table[varied + list(_MAP_COLUMNS) + ["status", "error", "case_id"]]
    run.table = table
    paths = {"table": str(write_table(out / "table.csv", table))}
    counts = {r: int((table["region"] == r).sum()) for r in REGIONS}
    base_point = {}
    try:
        cfg = config_from_dict(base)
        base_values = {n: _base_value(cfg, n, base) for n in varied}
        res = natural_stability(cfg)
        base_point = {"values": base_values, "region": res["region"], "max_real_part": res["max_real_part"],
                      "energy_casimir_stable": res["energy_casimir_stable"]}
    except ParameterError as exc:
        base_point = {"error": str(exc)}
    if figures and len(table):
        paths.update(plot_stability_map(table, varied, out, base_point.get("values")))
    summary = {
        "study": "map-stability", "config": base_path, "varied": {n: PARAMETERS[n][1] for n in varied},
        "grid_shape": [len(dict.fromkeys(c[n] for c in study.cases)) for n in varied],
        "cases": len(table), "regions": counts, "base_point": base_point,
        "errors": int((table["status"] != "ok").sum()), "run": run.stats, "files": paths,
    }
    paths["summary"] = str(write_json(out / "summary.json", summary))
    return summary


def _base_value(cfg, name: str, base: Mapping[str, Any] | None = None) -> float:
    section, key = PARAMETERS[name][0].split(".")
    if base is not None and key in base.get(section, {}):
        return float(base[section][key])
    if section == "spacecraft":
        s = cfg.spacecraft
        ixx, iyy, izz = s.inertia
        return {"mass": s.mass, "ixx_per_mass": ixx / s.mass, "sigma_x": (izz - iyy) / ixx,
                "sigma_y": (izz - ixx) / iyy}[key]
    if section == "shaping":
        return cfg.shaping.eta(int(key[3:]))
    return float(getattr(cfg.asteroid, key))


def plot_stability_map(table, varied: list[str], out: Path, base_values: dict | None = None) -> dict[str, str]:
    """``map.png``: region, Hessian index and log10 of the largest real part over the first two varied parameters.

    Panels: the region; the number of non-positive tangent eigenvalues of the
    projected Hessian (0 = energy-Casimir certified); log10 of the largest real part of
    the linearisation at the unstable points.  A third varied parameter gives one
    row of panels per value (up to 6); one varied parameter gives strips.
    """
    from matplotlib import colormaps
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from ..sim.plots import save_figure

    xs = sorted(table[varied[0]].unique())
    ys = sorted(table[varied[1]].unique()) if len(varied) > 1 else [0.0]
    facets = sorted(table[varied[2]].unique())[:6] if len(varied) > 2 else [None]
    cmap = ListedColormap(REGION_COLORS)
    norm = BoundaryNorm(np.arange(-0.5, len(REGIONS) + 0.5), cmap.N)
    fig = Figure(figsize=(17, 4.8 * len(facets)), layout="constrained")
    axes = fig.subplots(len(facets), 3, squeeze=False)

    def edges(v: list[float]) -> np.ndarray:
        v = np.asarray(v, float)
        if v.size == 1:
            return np.array([v[0] - 0.5, v[0] + 0.5])
        mid = 0.5 * (v[1:] + v[:-1])
        return np.r_[v[0] - (mid[0] - v[0]), mid, v[-1] + (v[-1] - mid[-1])]

    region_code = {r: i for i, r in enumerate(REGIONS)}
    for row, facet in zip(axes, facets):
        sub = table if facet is None else table[table[varied[2]] == facet]
        C, Nn, M = (np.full((len(ys), len(xs)), np.nan) for _ in range(3))
        ix = {v: i for i, v in enumerate(xs)}
        iy = {v: i for i, v in enumerate(ys)}
        cols = [sub[varied[0]].to_numpy(), sub[varied[1]].to_numpy() if len(varied) > 1 else np.zeros(len(sub)),
                sub["region"].to_numpy(), pd_float(sub["n_nonpositive"]), pd_float(sub["max_real_part"])]
        for x, y, reg, nn, mrp in zip(*cols):
            i, j = iy[y] if len(varied) > 1 else 0, ix[x]
            C[i, j] = region_code.get(reg, np.nan)
            Nn[i, j] = nn
            M[i, j] = np.log10(mrp) if (reg == LINEARLY_UNSTABLE and mrp > 0) else np.nan
        X, Y = edges(xs), edges(ys)
        row[0].pcolormesh(X, Y, np.ma.masked_invalid(C), cmap=cmap, norm=norm)
        top = int(np.nanmax(Nn)) if np.any(np.isfinite(Nn)) else 1
        pn = row[1].pcolormesh(X, Y, np.ma.masked_invalid(Nn), cmap=colormaps["viridis"].resampled(top + 1),
                               vmin=-0.5, vmax=top + 0.5)
        fig.colorbar(pn, ax=row[1], label="non-positive tangent eigenvalues of the Hessian",
                     ticks=range(top + 1))
        pm = row[2].pcolormesh(X, Y, np.ma.masked_invalid(M), cmap="magma")
        fig.colorbar(pm, ax=row[2], label="log10 max Re(s) [1/s]")
        titles = ("region", "Hessian index (0: energy-Casimir certified)", "largest real part (unstable points)")
        for ax, title in zip(row, titles):
            ax.set_xlabel(f"{varied[0]} [{PARAMETERS[varied[0]][1]}]")
            ax.set_ylabel(f"{varied[1]} [{PARAMETERS[varied[1]][1]}]" if len(varied) > 1 else "")
            ax.set_title(title + ("" if facet is None else f", {varied[2]} = {facet:g}"))
            if base_values is not None:
                bx = base_values[varied[0]]
                by = base_values[varied[1]] if len(varied) > 1 else 0.0
                ax.plot([bx], [by], marker="*", ms=14, mfc="yellow", mec="black", ls="none")
    handles = [Patch(color=c, label=r) for r, c in zip(REGIONS, REGION_COLORS)]
    handles.append(Line2D([], [], marker="*", ms=12, mfc="yellow", mec="black", ls="none", label="base config"))
    fig.legend(handles=handles, fontsize=8, loc="outside lower center", ncol=len(handles))
    fig.suptitle("Natural relative equilibrium: energy-Casimir and linear verdicts")
    return {"map": str(save_figure(fig, out / "map.png"))}


def pd_float(series) -> np.ndarray:
    """A table column as floats (missing values NaN)."""
    import pandas as pd  # optional (the studies extra)

    return pd.to_numeric(series, errors="coerce").to_numpy(dtype=float)


# --------------------------------------------------------------------------- gain study
def _gain_point(params: dict, context: dict) -> dict:
    cfg = apply_overrides(context["base"], {k: v for k, v in params.items() if k != "pair"})
    out = natural_stability(cfg, cfg.shaping)  # the whole W: the base's off-diagonal blocks too
    out.pop("region")
    out.pop("n_roots")
    return out


def gain_pair_chunk(params_list: Sequence[dict], context: dict) -> list[dict]:
    """Batch runner of the gain-pair maps: energy-Casimir and linear verdicts of the shaping loop."""
    return per_case(_gain_point, params_list, context)


def _gain_sim(params: dict, context: dict) -> dict:
    cfg = apply_overrides(context["base"], {k: v for k, v in params.items() if k.startswith("eta")})
    pert = context["perturbations"][params["perturbation"]]
    cfg = cfg.with_(initial=replace(cfg.initial, position_offset=tuple(pert["position_offset"]),
                                    rotation_deg=tuple(pert["rotation_deg"]), rate_scale=1.0, state=None))
    res = simulate(cfg, "shaping", t_end=context["horizon"], output_step=context["output_step"],
                   rtol=context["rtol"], progress=False, engine=context["engine"], method=context["method"])
    pos, att = res.position_error, res.attitude_error_deg
    growth = float(max(pos.max() / max(pos[0], 1e-3), att.max() / max(att[0], 1e-4)))
    return {"sim_status": res.status, "sim_message": res.message[:200], "engine": res.stats["engine"],
            "method": res.stats["method"], "t_reached": float(res.t[-1]),
            "max_position_error_m": float(pos.max()), "max_attitude_error_deg": float(att.max()),
            "growth": growth if res.status == "ok" else math.inf,
            "sim_bounded": bool(res.status == "ok" and growth < context["growth_limit"])}


def gain_sim_chunk(params_list: Sequence[dict], context: dict) -> list[dict]:
    """Batch runner of the gain-study simulation checks."""
    return per_case(_gain_sim, params_list, context)


#: Initial perturbations of the gain-study simulations (fractions of R_e; degrees about the body axes).
CHECK_PERTURBATIONS = {
    "small": {"position_offset": [0.0, 1e-5, 1e-5], "rotation_deg": [0.0, 0.0, 0.005]},
    "large": {"position_offset": [0.0, 1e-3, 1e-3], "rotation_deg": [0.0, 0.0, 0.5]},
}
#: Pairs with a curved boundary: the two gains of each factor of eq 49 (B: eta2, eta11; C: eta3, eta12).
DEFAULT_PAIRS = (("eta2", "eta11"), ("eta3", "eta12"), ("eta10", "eta11"))


def gain_pair_study(base: Mapping[str, Any], pairs: Sequence[tuple[str, str]], n: int = 41,
                    decades: tuple[float, float] = (-6.0, 3.0)) -> Study:
    """Energy-Casimir verdict over log grids of pairs of gains (others at the base values).

    Each gain runs over ``n`` values from 10^decades[0] to 10^decades[1] times its base
    value (the paper's value when the base has 0), plus 0.
    """
    if n < 2:
        raise StudySpecError(f"gain-study: --points must be >= 2, got {n}")
    if len(pairs) * (n + 1) ** 2 > MAX_CASES:
        raise StudySpecError(f"gain-study: {len(pairs)} pair(s) of {n + 1} x {n + 1} points are more than a study's "
                             f"limit of {MAX_CASES:,} cases")
    if not decades[0] < decades[1]:
        raise StudySpecError(f"gain-study: the decade range must increase, got {decades}")
    if not pairs:
        raise StudySpecError("gain-study: no gain pair given")
    cfg = config_from_dict(base)
    cases: list[dict] = []
    allowed = [f"eta{k}" for k in GAIN_INDICES]
    for a, b in pairs:
        a, b = resolve_name(a, allowed), resolve_name(b, allowed)
        if a == b:
            raise StudySpecError(f"gain-study: a pair needs two different gains, got {a}:{b}")
        axes = []
        for g in (a, b):
            ref = cfg.shaping.eta(int(g[3:])) or PAPER_GAINS[int(g[3:])]
            axes.append([0.0] + [float(abs(ref) * 10 ** e) for e in np.linspace(*decades, n)])
        for va, vb in itertools.product(*axes):
            cases.append({"pair": f"{a}:{b}", a: va, b: vb})
    return Study("gain-study", gain_pair_chunk, cases, context={"base": dict(base), "study": "gain-pairs"})


def _gain_checks(base: Mapping[str, Any], rows: Sequence[dict], out_dir: Path,
                 perturbations: Mapping[str, Mapping], check_gains: Sequence[str] | None,
                 settings: dict[str, Any], run_kwargs: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
    """The gain study's simulation checks (see :func:`gain_study`): the shaping loop at 10x and
    0.1x each finite threshold of ``rows`` from each perturbation, judged against the point's
    verdicts; ``settings``: horizon, output_step, rtol, engine, method, growth_limit.  Returns
    the checks' table and their summary."""
    perts = {k: dict(v) for k, v in perturbations.items()}
    cases = []
    for r in rows:
        b = r["boundary"]
        if not math.isfinite(b) or b == 0.0 or (check_gains is not None and r["gain"] not in check_gains):
            continue
        inside, outside = (10 * b, 0.1 * b) if b > 0 else (0.1 * b, 10 * b)
        for side, v in (("inside", inside), ("outside", outside)):
            for pert in perts:
                cases.append({"gain": r["gain"], "side": side, "perturbation": pert, r["gain"]: float(v)})
    sim_study = Study("gain-check", gain_sim_chunk, cases, chunk_size=1,
                      context={"base": base, **settings, "study": "gain-check", "perturbations": jsonable(perts)})
    sims = run_study(sim_study, out_dir, **run_kwargs).table
    verdicts = []
    for _, c in sims.iterrows():
        over = {c["gain"]: c[c["gain"]]}
        cfg_c = apply_overrides(base, over)
        v = natural_stability(cfg_c, cfg_c.shaping)
        verdicts.append(v)
    sims["value"] = [c[c["gain"]] for _, c in sims.iterrows()]
    sims["energy_casimir_stable"] = [v["energy_casimir_stable"] for v in verdicts]
    sims["linear_verdict"] = [v["linear_verdict"] for v in verdicts]
    sims["max_real_part"] = [v["max_real_part"] for v in verdicts]
    sims["predicted_growth"] = np.exp(np.clip(sims["max_real_part"] * settings["horizon"], 0.0, 700.0))
    # EC stable must stay bounded; a clearly unstable linearisation must grow.
    consistent = []
    for _, c in sims.iterrows():
        if c.get("status") != "ok":
            consistent.append(None)
        elif c["perturbation"] != "small":
            consistent.append(None)  # reported, not judged
        elif c["energy_casimir_stable"]:
            consistent.append(bool(c["sim_bounded"]))
        elif c["linear_verdict"] == LINEARLY_UNSTABLE and c["predicted_growth"] > 50 * settings["growth_limit"]:
            consistent.append(not bool(c["sim_bounded"]))
        else:
            consistent.append(None)  # not decisive: marginal spectrum or slow growth
    sims["consistent"] = consistent
    keep = ["gain", "side", "perturbation", "value", "energy_casimir_stable", "linear_verdict", "max_real_part",
            "predicted_growth", "sim_status", "sim_bounded", "growth",
            "max_position_error_m", "max_attitude_error_deg", "t_reached", "engine", "method", "consistent",
            "status", "error", "case_id"]
    sims = sims[[k for k in keep if k in sims.columns]]
    decided = [c for c in consistent if c is not None]
    checks_summary = {"points": len(sims), "decisive": len(decided), "consistent": int(sum(decided)),
                      "horizon_s": settings["horizon"], "growth_limit": settings["growth_limit"],
                      "perturbations": perts, "engine": settings["engine"], "method": settings["method"],
                      "large_bounded_inside": int(((sims["perturbation"] == "large") & (sims["side"] == "inside")
                                                   & (sims["sim_bounded"] == True)).sum()),  # noqa: E712
                      "large_inside": int(((sims["perturbation"] == "large") & (sims["side"] == "inside")).sum())}
    return sims, checks_summary


def gain_study(base_path: str | Path, out_dir: str | Path | None = None, *, pairs=DEFAULT_PAIRS, n: int = 41,
               decades: tuple[float, float] = (-6.0, 3.0), horizon: float = 4e4, output_step: float = 100.0,
               rtol: float = 1e-8, growth_limit: float = 20.0, perturbations: Mapping[str, Mapping] | None = None,
               check_gains: Sequence[str] | None = None, simulate: bool = True, figures: bool = True,
               engine: str | None = None, method: str | None = None, **run_kwargs: Any) -> dict[str, Any]:
    """Gain thresholds (sign conditions of eq 61), pair maps, and simulation checks.

    Writes ``thresholds.csv`` (one row per gain: alone / boundary thresholds, factors),
    ``table.csv`` (the pair maps: one row per grid point), ``checks.csv`` (simulations of
    the potential-shaping loop at 10x and 0.1x each finite threshold, the other gains at
    the base values, over ``horizon`` seconds from two perturbations of z_e
    (:data:`CHECK_PERTURBATIONS`: "small", R0 = R_e (1 + [0, 1e-5, 1e-5]) = 1.6 cm off and
    the attitude turned 0.005 deg, the regime of the local statement; "large", 1.6 m and
    0.5 deg); "bounded" when the largest position and attitude errors of the run stay
    below ``growth_limit`` times the initial ones (floors 1 mm and 1e-4 deg); a failed
    integration is unbounded),
    ``pairs.png``, ``summary.json``.  A check is *decisive* when the point is
    energy-Casimir stable (must stay bounded) or its linearisation grows by more than
    50 x ``growth_limit`` over the horizon (must not), and the perturbation is "small"
    (the certificate and the sign conditions are local statements); ``consistent`` says
    whether the simulation agrees.  The "large" runs are reported, not judged: they show
    how far the certified neighbourhood reaches.  ``engine`` and ``method`` run the simulations
    (:func:`~asteroid_hover.sim.simulate.simulate`; resolved before any work, recorded per check
    and in the summary).
    """
    import pandas as pd  # optional (the studies extra)

    if not (horizon > 0 and output_step > 0 and horizon >= 10 * output_step):
        raise StudySpecError("gain-study: need horizon > 0, output step > 0 and at least 10 samples")
    if check_gains is not None:
        for g in check_gains:
            resolve_name(g, [f"eta{k}" for k in GAIN_INDICES])
    engine = resolve_engine(engine)
    method = resolve_method(method, engine)
    base = load_base(base_path)
    setup = Setup.from_config(config_from_dict(base))
    cfg = setup.config
    out = Path(out_dir) if out_dir is not None else default_out("gain-study")
    clear_outputs(out)  # its studies run in out/pairs and out/checks; its own table is here
    pair_study = gain_pair_study(base, pairs, n, decades)
    t0 = _time.perf_counter()
    rows = [r.as_dict() for r in min_gains(setup)]
    scale = common_scale(setup)
    thresholds = pd.DataFrame(rows)
    thresholds["unit"] = ["N/m" if g in ("eta10", "eta11", "eta12") else "N m" for g in thresholds["gain"]]
    t_thr = _time.perf_counter() - t0
    paths = {"thresholds": str(write_table(out / "thresholds.csv", thresholds))}
    run = run_study(pair_study, out / "pairs", **run_kwargs)
    table = run.table
    paths["table"] = str(write_table(out / "table.csv", table))

    checks_summary: dict[str, Any] = {}
    if simulate:
        sims, checks_summary = _gain_checks(base, rows, out / "checks", perturbations or CHECK_PERTURBATIONS,
                                            check_gains, dict(horizon=horizon, output_step=output_step, rtol=rtol,
                                                              engine=engine, method=method,
                                                              growth_limit=growth_limit), run_kwargs)
        paths["checks"] = str(write_table(out / "checks.csv", sims))
    if figures:
        paths.update(_plot_gain_pairs(table, cfg, out))
    summary = {
        "study": "gain-study", "config": str(base_path),
        "thresholds": jsonable(rows), "common_scale": scale, "thresholds_wall_s": t_thr,
        "pairs": [f"{a}:{b}" for a, b in pairs], "points_per_axis": n + 1, "decades": list(decades),
        "pair_cases": len(table), "pair_errors": int((table["status"] != "ok").sum()),
        "pair_run": run.stats, "checks": checks_summary, "files": paths,
    }
    paths["summary"] = str(write_json(out / "summary.json", summary))
    return summary


def _plot_gain_pairs(table, cfg, out: Path) -> dict[str, str]:
    """``pairs.png``: the region over each gain pair, and the config's own point with its own verdict."""
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure

    from ..sim.plots import save_figure

    table = table[table["status"] == "ok"]
    if "energy_casimir_stable" not in table.columns or not len(table):
        return {}
    # The config's point is judged itself, not read off the (coarse) grid cell it falls in.
    own = natural_stability(cfg, shaping=cfg.shaping)["region"]
    pairs = list(dict.fromkeys(table["pair"]))
    fig = Figure(figsize=(5.6 * len(pairs), 5.0), layout="constrained")
    for ax, pair in zip(fig.subplots(1, len(pairs), squeeze=False)[0], pairs):
        a, b = pair.split(":")
        sub = table[(table["pair"] == pair) & (table[a] > 0) & (table[b] > 0)]
        xs, ys = sorted(sub[a].unique()), sorted(sub[b].unique())
        S = np.full((len(ys), len(xs)), np.nan)
        ix, iy = {v: i for i, v in enumerate(xs)}, {v: i for i, v in enumerate(ys)}
        for _, r in sub.iterrows():
            ok = r["energy_casimir_stable"]
            lin = r["linear_verdict"]
            S[iy[r[b]], ix[r[a]]] = 2 if ok is True else (1 if lin != LINEARLY_UNSTABLE else 0)
        ax.pcolormesh(xs, ys, S, cmap=ListedColormap([REGION_COLORS[2], REGION_COLORS[1], REGION_COLORS[0]]),
                      vmin=-0.5, vmax=2.5, shading="nearest")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.plot([cfg.shaping.eta(int(a[3:]))], [cfg.shaping.eta(int(b[3:]))], "*", ms=16,
                mfc=REGION_COLORS[REGIONS.index(own)], mec="k", mew=1.2, label=f"the config: {own}")
        ax.legend(fontsize=7, loc="lower right")
        ax.set_xlabel(f"{a} [{PARAMETERS[a][1]}]")
        ax.set_ylabel(f"{b} [{PARAMETERS[b][1]}]")
        ax.set_title(f"{pair} (others at the config's values)", fontsize=10)
    fig.suptitle("Potential shaping over gain pairs: green energy-Casimir certified, blue spectrally stable "
                 "(marginal) but not certified,\nred linearly unstable; the star is the config itself, "
                 "coloured by its own verdict", fontsize=11)
    return {"pairs_figure": str(save_figure(fig, out / "pairs.png"))}


# --------------------------------------------------------------------------- presets
def preset_report(paths: Sequence[str | Path] | None = None, axes: Sequence[str] = ("u", "-u", "v", "-v"),
                  gravity: str | None = None) -> list[dict[str, Any]]:
    """Equilibria of each preset's spacecraft on each axis, with their stability.

    One row per (preset, axis, root): R_e [m], R_e over the body's circumscribing
    radius, the natural verdicts (energy-Casimir, linear, region) and the energy-Casimir
    verdict with the preset's shaping gains (the paper's eq 66 values).  ``gravity``
    (a model of ``[gravity]``) continues each degree-2 root into that field: the rows
    then also hold the degree-2 R_e, the shift [m] and whether the field holds there.
    """
    files = [Path(p) for p in paths] if paths else sorted(PRESET_DIR.glob("*.toml"))
    if not files:
        raise StudySpecError(f"presets: no parameter files found in {PRESET_DIR}")
    rows = []
    for path in files:
        cfg = load_config(path)
        if gravity is not None:
            cfg = cfg.with_(gravity=cfg.gravity.with_model(gravity, f"--gravity ({path.stem})"))
        model = Model(cfg.asteroid, cfg.spacecraft)  # degree 2: its roots are where the continuations start
        body = cfg.asteroid.body_radius  # the circumscribing radius: inside it, degree 2 is not valid
        for axis in axes:
            roots = radial_roots(model, axis)
            if not roots:
                rows.append({"preset": path.stem, "axis": axis, "root": None, "R_e": math.nan,
                             "region": "no equilibrium"})
                continue
            for i, r in enumerate(roots):
                row = {"preset": path.stem, "axis": axis, "root": i}
                try:
                    c = Setup.from_config(replace(cfg, equilibrium=EquilibriumChoice(axis=axis, root=i)))
                except ParameterError as exc:  # a degree-2 root (deep inside the body) the field does not have
                    if gravity in (None, "degree2"):
                        raise
                    rows.append({**row, "R_e": math.nan, "region": "not continued", "gravity": gravity,
                                 "R_e_degree2": r, "field_validity": str(exc)})
                    continue
                row.update(natural_stability(c))
                eq = c.equilibrium
                row["R_e_over_body_radius"] = eq.R_e / body
                row["inside_body"] = bool(eq.R_e < body) if eq.reference is None else eq.field_validity is not None
                if eq.reference is not None:
                    row.update(gravity=cfg.gravity.model, R_e_degree2=r, shift=eq.shift,
                               field_validity=eq.field_validity)
                ctrl = natural_stability(c, cfg.shaping) if not cfg.shaping.is_zero else {}
                row["ec_stable_with_shaping"] = ctrl.get("energy_casimir_stable")
                row["energy_casimir_with_shaping"] = ctrl.get("energy_casimir")
                row["linear_verdict_with_shaping"] = ctrl.get("linear_verdict")
                rows.append(row)
    return rows
