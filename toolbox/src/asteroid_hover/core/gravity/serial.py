"""A truth field as plain data: what the plant FMUs carry in their ``resources/``.

The pythonfmu plant reads :data:`FIELD_FILE` (JSON: the field's defining numbers, written
with the shortest repr that round-trips, so the field it rebuilds is the builder's to the last
bit); the native plant reads the kernel arrays worked out from the same field
(:mod:`asteroid_hover.fmu.field_file`).  The JSON also holds the build's reference z_e (the
Python continuation's, :func:`~asteroid_hover.core.equilibrium.find_equilibrium`) and body
parameters, the FMU parameters' defaults.

Examples
--------
>>> from asteroid_hover.core.gravity.ellipsoid import Ellipsoid
>>> data = field_data(Ellipsoid(4.0, (300.0, 200.0, 100.0)), "full")
>>> field, term = field_from_data(data)
>>> field.semi_axes, term
((300.0, 200.0, 100.0), 'full')
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..params import GRAVITY_MODELS, ParameterError
from .ellipsoid import Ellipsoid
from .field import GravityField
from .harmonics import Harmonics
from .mesh import Mesh
from .mutual import INERTIA_TERMS
from .polyhedron import Polyhedron

__all__ = ["FIELD_FILE", "field_data", "field_from_data"]

#: The pythonfmu plant's field file in ``resources/``.
FIELD_FILE = "field.json"


def field_data(field: GravityField, inertia_term: str) -> dict[str, Any]:
    """The numbers that define ``field`` (and the mutual potential's inertia term) as JSON-ready data.

    Raises
    ------
    ValueError
        A field that is none of harmonics, ellipsoid, polyhedron.
    """
    data: dict[str, Any] = {"model": field.kind, "inertia_term": inertia_term, "mu": float(field.mu)}
    if isinstance(field, Ellipsoid):
        data["semi_axes"] = [float(a) for a in field.semi_axes]
    elif isinstance(field, Harmonics):
        data.update(radius=field.radius, brillouin_radius=field.brillouin_radius, C=field.C.tolist(),
                    S=field.S.tolist())
    elif isinstance(field, Polyhedron):
        data.update(vertices=field.mesh.vertices.tolist(), faces=field.mesh.faces.tolist())
    else:
        raise ValueError(f"the FMUs carry a harmonics, ellipsoid or polyhedron field, not {field.kind!r}")
    return data


def field_from_data(data: Mapping[str, Any], source: str = FIELD_FILE) -> tuple[GravityField, str]:
    """The field and inertia term of :func:`field_data`'s output.

    Raises
    ------
    ParameterError
        Naming ``source``, the key and the rule (a missing key, a wrong model, a defective mesh ...).
    """
    def get(key: str) -> Any:
        if key not in data:
            raise ParameterError(f"{source}: the field data lack {key!r}")
        return data[key]

    model, term = get("model"), get("inertia_term")
    if model not in GRAVITY_MODELS[1:]:
        raise ParameterError(f"{source}: model must be one of {GRAVITY_MODELS[1:]}, got {model!r}")
    if term not in INERTIA_TERMS:
        raise ParameterError(f"{source}: inertia_term must be one of {INERTIA_TERMS}, got {term!r}")
    mu = float(get("mu"))
    if not (np.isfinite(mu) and mu > 0.0):
        raise ParameterError(f"{source}: mu must be finite and > 0, got {mu!r}")
    try:
        if model == "ellipsoid":
            return Ellipsoid(mu, tuple(float(a) for a in get("semi_axes"))), term
        if model == "harmonics":
            return Harmonics(mu, float(get("radius")), get("C"), get("S"),
                             brillouin_radius=float(get("brillouin_radius"))), term
        mesh = Mesh(np.array(get("vertices"), dtype=float), np.array(get("faces"), dtype=np.int64),
                    source=f"{source}: the polyhedron's mesh")
        return Polyhedron(mu, mesh), term
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{source}: the {model} field's data are malformed ({exc})") from None
