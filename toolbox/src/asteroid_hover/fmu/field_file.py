"""The native plant FMU's truth field: the C kernels' data arrays in one binary file.

The arrays are those :func:`asteroid_hover.compiled.library.field_struct` hands the compiled
engine (the harmonics' derivative rows, the polyhedron's edge and face arrays), worked out in
Python at build time from the field the pythonfmu plant carries: reading the .gfc or .obj in C
would retype the readers, the mesh checks and the derivative rows (a second copy of that
logic); the C (``ah_field_file.c``) only reads and checks numbers.

Layout (little-endian, as x86_64 Linux and Windows are)::

    8 bytes   magic "AHFIELD1"
    8 int32   kind (AH_GRAVITY_*), point_mass_inertia, degree, nv, nf, ne, n_rows3, n_rows4
    6 float64 mu, semi_axes[3], radius, volume
    float64   rows3 (n_rows3), rows4 (n_rows4), vertices (3 nv), edge_length (ne), edge_rows (13 ne),
              face_rows (13 nf), edge_dyads (9 ne), face_dyad_difference (9 ne)
    int32     faces (3 nf), edge_ends (2 ne)

The file is exactly that long; the C refuses any other length, count or index.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np

from ..compiled.library import FIELD_KINDS

__all__ = ["NATIVE_FIELD_FILE", "MAGIC", "field_bytes"]

#: The native plant's field file in ``resources/``.
NATIVE_FIELD_FILE = "field.bin"
MAGIC = b"AHFIELD1"


def field_bytes(field: Any, inertia_term: str) -> bytes:
    """The file of ``field`` (a Harmonics, Ellipsoid or Polyhedron) with its inertia term."""
    empty = np.zeros(0)
    rows3 = rows4 = vertices = edge_length = edge_rows = face_rows = edge_dyads = face_dyad = empty
    faces = edge_ends = np.zeros(0, dtype="<i4")
    axes, degree, radius, volume, nv, nf, ne = (0.0, 0.0, 0.0), 0, 0.0, 0.0, 0, 0, 0
    if field.kind == "ellipsoid":
        axes = tuple(float(a) for a in field.semi_axes)
    elif field.kind == "harmonics":
        degree, radius, rows3, rows4 = int(field.degree), float(field.radius), field._rows3, field._rows4
    else:
        a = field.arrays
        vertices, edge_length, edge_rows, face_rows = a.vertices, a.edge_length, a.edge_rows, a.face_rows
        edge_dyads, face_dyad, faces, edge_ends = a.edge_dyads, a.face_dyad_difference, a.faces, a.edge_ends
        nv, nf, ne, volume = len(a.vertices), len(a.faces), len(a.edge_ends), float(a.volume)
    doubles = [np.ascontiguousarray(x, dtype="<f8").ravel() for x in
               (rows3, rows4, vertices, edge_length, edge_rows, face_rows, edge_dyads, face_dyad)]
    ints = [np.ascontiguousarray(x, dtype="<i4").ravel() for x in (faces, edge_ends)]
    head = struct.pack("<8i6d", FIELD_KINDS[field.kind], int(inertia_term == "point_mass"), degree, nv, nf, ne,
                       doubles[0].size, doubles[1].size, float(field.mu), *axes, radius, volume)
    return MAGIC + head + b"".join(x.tobytes() for x in doubles + ints)
