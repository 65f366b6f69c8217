"""The plant a config's truth environment describes: its gravity model plus ``[srp]``, ``[tide]``, ``[shadow]``."""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Sequence

from ..dynamics import Model
from ..gravity.build import ellipsoid_axes, model_for
from ..params import GRAVITY_MODELS, Config, Design, ParameterError
from .ephemeris import Ephemeris
from .plant import ForcedModel

__all__ = ["truth_plant", "shadow_axes", "forced", "truth_config", "parse_truth", "TRUTH_FORCES"]

#: The forces a truth environment may name beside one gravity field (``--truth``).
TRUTH_FORCES = ("srp", "tide", "shadow")


def shadow_axes(config: Config) -> tuple[float, float, float] | None:
    """The ellipsoid casting ``[shadow]``: the body's (``[gravity]`` semi_axes or density), else the
    sphere of ``asteroid.body_radius``; None with the shadow off."""
    if not config.shadow.enabled:
        return None
    axes = ellipsoid_axes(config.gravity, config.asteroid)
    if axes is None:
        r = config.asteroid.body_radius
        return (r, r, r)
    return tuple(float(a) for a in axes)


def forced(config: Config, base: Model, axes: tuple[float, float, float] | None = None,
           sun: Any = None) -> Model | ForcedModel:
    """``base`` with the config's forces beyond gravity (``base`` itself when they are off).

    ``axes``: the ellipsoid casting ``[shadow]`` (default :func:`shadow_axes`); ``sun``: where the Sun is
    (default the ephemeris of ``[sun]``; the plant FMU's held inputs: :class:`.plant.HeldSun`).
    """
    if not config.forces:
        if config.shadow.enabled:
            raise ParameterError("shadow.enabled: the shadow acts on SRP only; turn [srp] on (or the shadow off)")
        return base
    axes = shadow_axes(config) if axes is None or not config.shadow.enabled else axes
    return ForcedModel(base, Ephemeris(config.sun, config.asteroid.omega) if sun is None else sun, config.srp,
                       config.tide, axes)


def truth_plant(config: Config) -> Model | ForcedModel:
    """The plant of the config's truth environment: eq 9 in ``[gravity]``'s field, with ``[srp]`` and
    ``[tide]`` (a plain :class:`~asteroid_hover.core.dynamics.Model` when all is the paper's)."""
    return forced(config, model_for(config))


def parse_truth(truth: str | Sequence[str], source: str = "--truth") -> tuple[str, ...]:
    """The items of a truth environment (``"ellipsoid,srp,tide"`` or a sequence), checked: at most one
    gravity field of ``GRAVITY_MODELS``, any of :data:`TRUTH_FORCES`, the shadow with SRP only.

    Raises
    ------
    ParameterError
        Naming ``source`` and the rule.
    """
    items = tuple(s.strip() for s in truth.split(",") if s.strip()) if isinstance(truth, str) else tuple(truth)
    for item in items:
        if item not in (*GRAVITY_MODELS, *TRUTH_FORCES):
            raise ParameterError(f"{source}: {item!r} is neither a gravity field ({', '.join(GRAVITY_MODELS)}) "
                                 f"nor a force ({', '.join(TRUTH_FORCES)})")
    if len(set(items)) != len(items) or sum(item in GRAVITY_MODELS for item in items) > 1:
        raise ParameterError(f"{source}: names an item twice, or two gravity fields")
    if "shadow" in items and "srp" not in items:
        raise ParameterError(f"{source}: shadow acts on srp: name srp too")
    return items


def truth_config(cfg: Config, truth: Sequence[str], design: str) -> Config:
    """The config of a truth study: ``[gravity]`` the named field (the config's own when none is named;
    the body's ellipsoid fixed by its semi-axes, so that a dispersed GM keeps the shape), the named
    forces on, and ``[design] gravity`` = ``design``."""
    truth = parse_truth(truth)
    field = next((item for item in truth if item in GRAVITY_MODELS), cfg.gravity.model)
    gravity = cfg.gravity.with_model(field, "--truth")
    axes = ellipsoid_axes(gravity, cfg.asteroid)
    if axes is not None and gravity.density is not None:
        gravity = replace(gravity, density=None, semi_axes=tuple(float(a) for a in axes))
    return replace(cfg, gravity=gravity, design=Design(gravity=design),
                   srp=replace(cfg.srp, enabled="srp" in truth), tide=replace(cfg.tide, enabled="tide" in truth),
                   shadow=replace(cfg.shadow, enabled="shadow" in truth))
