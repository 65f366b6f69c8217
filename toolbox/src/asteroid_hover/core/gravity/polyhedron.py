"""The exterior field of a constant-density polyhedron (Werner & Scheeres 1997), with its third derivatives.

For a closed, outward-oriented triangle mesh of density rho (G rho = mu / volume), with
r_e, r_f vectors from the field point to a point of edge e and of face f,

    U = G rho / 2 sum_e r_e.E_e.r_e L_e - G rho / 2 sum_f r_f.F_f.r_f omega_f,
    grad U = -G rho sum_e E_e r_e L_e + G rho sum_f F_f r_f omega_f,
    grad grad U = G rho sum_e E_e L_e - G rho sum_f F_f omega_f,

(W&S eqs 12-15; E_e = n_A n_A^e^T + n_B n_B^e^T of the two faces' normals and the edge's
outward in-plane normals, F_f = n_f n_f^T, L_e = ln((a + b + e) / (a + b - e)), omega_f the
signed solid angle).  The Laplacian is -G rho sum_f omega_f: 0 outside, -4 pi G rho inside.
The third derivatives differentiate L_e and omega_f (the dyads are constant):

    d L_e / dr = 2 e (u_1 + u_2) / ((a + b)^2 - e^2)          (u_i unit vectors to the ends),
    d omega_f / dr = sum_{edges p -> q of f} (r_p x r_q) (|r_p| + |r_q|) / (|r_p| |r_q| (|r_p| |r_q| + r_p.r_q))

(the solid angle's gradient is the Biot-Savart field of the face's boundary), so the
coupling force of the mutual potential is exact too.  The loop over faces and edges is a
numeric kernel over the mesh's arrays (:class:`PolyhedronArrays`; numpy here, its hand-written C twin
``ah_polyhedron.c`` in the compiled engine and the native plant FMU).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from .field import COMPONENTS, GravityField
from .mesh import Mesh

__all__ = ["Polyhedron", "PolyhedronArrays", "polyhedron_arrays"]


@dataclass(frozen=True, eq=False)
class PolyhedronArrays:
    """What the kernel reads of a mesh (for any G M: the fields of one mesh share them).

    Attributes
    ----------
    vertices : ndarray (nv, 3)
        The vertices [m] (the mesh's centre of mass at the origin).
    faces : ndarray of int (nf, 3)
    edge_ends : ndarray of int (ne, 2)
        Each edge's vertices, directed as in its face A.
    edge_length : ndarray (ne,)
    edge_rows, face_rows : ndarray (ne, 13), (nf, 13)
        [D (9, row-major), D p (3), p.D.p] of each edge's dyad E_e and face's dyad F_f, p a vertex of it:
        the sums of U, g, H are products of L_e and omega_f with these.
    edge_dyads : ndarray (ne, 9)
        E_e, row-major.
    face_dyad_difference : ndarray (ne, 9)
        F_A - F_B of each edge's two faces (its Biot-Savart vector enters d omega_f / dr with these signs).
    volume : float
        [m^3].
    """

    vertices: np.ndarray
    faces: np.ndarray
    edge_ends: np.ndarray
    edge_length: np.ndarray
    edge_rows: np.ndarray
    face_rows: np.ndarray
    edge_dyads: np.ndarray
    face_dyad_difference: np.ndarray
    volume: float


@lru_cache(maxsize=16)
def polyhedron_arrays(mesh: Mesh) -> PolyhedronArrays:
    """The kernel's arrays of a checked mesh (cached per mesh: a study's dispersed G M shares them)."""
    V, F = mesh.vertices, mesh.faces
    p0, p1, p2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(p1 - p0, p2 - p0)
    n /= np.linalg.norm(n, axis=1)[:, None]
    edges, face_a, face_b = mesh.edges()
    ea, eb = V[edges[:, 0]], V[edges[:, 1]]                               # directed as in face A
    d = eb - ea
    nA, nB = n[face_a], n[face_b]
    neA = np.cross(d, nA)
    neA /= np.linalg.norm(neA, axis=1)[:, None]
    neB = np.cross(-d, nB)                                                # face B runs the edge backwards
    neB /= np.linalg.norm(neB, axis=1)[:, None]
    E = nA[:, :, None] * neA[:, None, :] + nB[:, :, None] * neB[:, None, :]   # E_e (symmetric)
    Fd = n[:, :, None] * n[:, None, :]                                      # F_f
    # The sums over edges and faces as matrix products with L_e and omega_f: r_e = p_e - r splits
    # r_e.E_e.r_e and E_e r_e into parts fixed by the mesh (precomputed) and parts in r.
    Ep, Fp = np.einsum("eij,ej->ei", E, ea), np.einsum("fij,fj->fi", Fd, p0)
    return PolyhedronArrays(
        vertices=np.ascontiguousarray(V, dtype=float), faces=np.ascontiguousarray(F, dtype=np.intc),
        edge_ends=np.ascontiguousarray(edges, dtype=np.intc), edge_length=np.linalg.norm(d, axis=1),
        edge_rows=np.column_stack([E.reshape(-1, 9), Ep, np.einsum("ei,ei->e", ea, Ep)]),
        face_rows=np.column_stack([Fd.reshape(-1, 9), Fp, np.einsum("fi,fi->f", p0, Fp)]),
        # d omega_f / dr: each edge's Biot-Savart vector enters face A with +, face B with - (it runs backwards).
        edge_dyads=np.ascontiguousarray(E.reshape(-1, 9)),
        face_dyad_difference=(Fd[face_a] - Fd[face_b]).reshape(-1, 9),
        volume=float(mesh.volume))


class Polyhedron(GravityField):
    """A constant-density polyhedron of total G M = mu.

    Parameters
    ----------
    mu : float
        G M [m^3/s^2]; the density is mu / (G volume).
    mesh : Mesh
        A closed, manifold, outward-oriented triangle mesh (checked by :class:`~.mesh.Mesh`) [m],
        its centre of mass at the origin.
    """

    kind = "polyhedron"

    def __init__(self, mu: float, mesh: Mesh) -> None:
        self.mu, self.mesh = float(mu), mesh
        self.arrays = a = polyhedron_arrays(mesh)
        self.G_rho = self.mu / a.volume
        self.body_radius = float(np.max(np.linalg.norm(a.vertices, axis=1)))
        self._V, self._F = a.vertices, a.faces
        self._edge_ends = (a.edge_ends[:, 0], a.edge_ends[:, 1])

    def derivatives(self, x: Any, y: Any, z: Any) -> tuple[Any, ...]:
        point = np.stack(np.broadcast_arrays(*(np.asarray(c, dtype=float) for c in (x, y, z))), axis=-1)
        single = point.ndim == 1
        P = point.reshape(-1, 3)
        out = np.array([self._at(p) for p in P])          # (N, 20)
        if single:
            return tuple(float(v) for v in out[0])
        return tuple(out[:, k].reshape(point.shape[:-1]) for k in range(20))

    def _solid_angles(self, r: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """omega_f of every face seen from the point (Van Oosterom & Strackee's arctangent form)."""
        F = self._F
        r1, r2, r3 = r[F[:, 0]], r[F[:, 1]], r[F[:, 2]]
        d1, d2, d3 = dist[F[:, 0]], dist[F[:, 1]], dist[F[:, 2]]
        num = np.einsum("ij,ij->i", r1, np.cross(r2, r3))
        den = (d1 * d2 * d3 + d1 * np.einsum("ij,ij->i", r2, r3) + d2 * np.einsum("ij,ij->i", r3, r1)
               + d3 * np.einsum("ij,ij->i", r1, r2))
        return 2.0 * np.arctan2(num, den)

    def _at(self, p: np.ndarray) -> np.ndarray:
        """The 20 components at one point (the kernel)."""
        Gr = self.G_rho
        r = self._V - p                                     # vertex vectors from the field point
        dist = np.sqrt(np.einsum("ij,ij->i", r, r))
        omega = self._solid_angles(r, dist)
        i, j = self._edge_ends
        ra, rb, da, db = r[i], r[j], dist[i], dist[j]
        a = self.arrays
        e = a.edge_length
        s = da + db
        L = np.log((s + e) / (s - e))
        eL, fw = L @ a.edge_rows, omega @ a.face_rows    # sums of [dyad (9), dyad p (3), p.dyad.p]
        # With r_e = p_e - r: sum r_e.D.r_e w = sum p.D.p w - 2 r.(sum D p w) + r.(sum D w) r, and likewise.
        HE, HF = eL[:9].reshape(3, 3), fw[:9].reshape(3, 3)
        U = 0.5 * Gr * ((eL[12] - 2.0 * p @ eL[9:12] + p @ HE @ p) - (fw[12] - 2.0 * p @ fw[9:12] + p @ HF @ p))
        g = -Gr * ((eL[9:12] - HE @ p) - (fw[9:12] - HF @ p))
        H = Gr * (HE - HF)
        # Third derivatives: d L_e / dr and d omega_f / dr (the Biot-Savart vector of each edge).
        dL = (2.0 * e / (s * s - e * e))[:, None] * (ra / da[:, None] + rb / db[:, None])
        w = np.cross(ra, rb) * ((da + db) / (da * db * (da * db + np.einsum("ij,ij->i", ra, rb))))[:, None]
        T = Gr * (a.edge_dyads.T @ dL - a.face_dyad_difference.T @ w).reshape(3, 3, 3)
        return np.concatenate([[U], g, [H[c] for c in COMPONENTS[2]], [T[c] for c in COMPONENTS[3]]])

    def laplacian(self, point: Any) -> float:
        """-G rho sum_f omega_f at a point: 0 outside, -4 pi G rho inside (W&S eq 16)."""
        r = self._V - np.asarray(point, dtype=float)
        return float(-self.G_rho * np.sum(self._solid_angles(r, np.sqrt(np.einsum("ij,ij->i", r, r)))))

    def inside(self, x: Any, y: Any, z: Any) -> Any:
        return self.laplacian((x, y, z)) < -2.0 * np.pi * self.G_rho   # the winding number test

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "faces": int(self._F.shape[0]), "vertices": int(self._V.shape[0]),
                "volume": float(self.mesh.volume), "density_G": self.G_rho}
