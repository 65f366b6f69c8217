"""The mutual potential of a rigid spacecraft in any gravity field, and the model of eq 9 with it.

To second order in the spacecraft's size (the paper's eqs 6-7 generalised),

    V(alpha, beta, gamma, R) = -m U(r) + 1/2 tr(I~ grad grad U(r)),

with r = (alpha.R, beta.R, gamma.R) the position in the asteroid frame and
I~ = sum_k I_k s_k s_k^T, s_k = (alpha_k, beta_k, gamma_k), the spacecraft's inertia there
(the term -1/4 tr(I) Laplacian U vanishes outside the body).  The force -dV/dR and the
torque sum_b b x dV/db (eqs 10-11) both come from V, so the closed loop keeps the
Poisson structure of eq 8: the Casimirs stay constant and H is conserved.

``inertia_term="point_mass"`` is the paper's truncation: the inertia term sees only
U_0 = mu / r (eqs 6-7 drop its 1/r^5 and higher parts), so that the harmonics holding only
C20 and C22 give eq 7 to round-off; ``"full"`` (the default of the truth fields) keeps it
whole.  The gradient of V needs the third derivatives of U (every field gives them
analytically); its Hessian needs the fourth, which enter only through the inertia term.
"""

from __future__ import annotations

from dataclasses import dataclass, field as dc_field

import numpy as np

from ..dynamics import Model
from .field import COMPONENTS, FOURTH_STEP, GravityField, PointMass, tensor

__all__ = ["FieldModel", "INERTIA_TERMS"]

#: The inertia term's options: the whole second-order term, or the paper's truncation.
INERTIA_TERMS = ("full", "point_mass")

_I2 = {c: i for i, c in enumerate(COMPONENTS[2])}
_I3 = {c: i for i, c in enumerate(COMPONENTS[3])}


def _sym(table: dict, *idx: int) -> int:
    return table[tuple(sorted(idx))]


@dataclass(frozen=True)
class FieldModel(Model):
    """Eq 9 with the mutual potential of a gravity field (the Hamiltonian, its gradient and Hessian).

    Parameters
    ----------
    asteroid, spacecraft
        As for :class:`~asteroid_hover.core.dynamics.Model` (omega, the spacecraft; mu and the
        harmonics of ``asteroid`` are not used by the potential: the field has its own).
    field : GravityField
        The truth field, asteroid frame.
    inertia_term : {"full", "point_mass"}
        The whole second-order term, or the paper's truncation (module docstring).
    """

    field: GravityField = dc_field(default=None)  # type: ignore[assignment]
    inertia_term: str = "full"

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.field, GravityField):
            raise TypeError("FieldModel: field must be a GravityField")
        if self.inertia_term not in INERTIA_TERMS:
            raise ValueError(f"inertia_term: must be one of {INERTIA_TERMS}, got {self.inertia_term!r}")
        inertia_field = self.field if self.inertia_term == "full" else PointMass(self.field.mu)
        object.__setattr__(self, "_inertia_field", inertia_field)
        object.__setattr__(self, "_shared", inertia_field is self.field)

    # ------------------------------------------------------------ component-wise
    def _terms(self, a1, a2, a3, b1, b2, b3, g1, g2, g3, x, y, zz):
        """r, the field's derivatives and I~ (six components, order of COMPONENTS[2])."""
        r = (a1 * x + a2 * y + a3 * zz, b1 * x + b2 * y + b3 * zz, g1 * x + g2 * y + g3 * zz)
        d = self.field.derivatives(*r)
        dI = d if self._shared else self._inertia_field.derivatives(*r)
        if isinstance(x, float):  # one state: plain floats (numpy scalars are slow in the arithmetic below)
            d, dI = tuple(map(float, d)), tuple(map(float, dI))
        s = ((a1, b1, g1), (a2, b2, g2), (a3, b3, g3))
        Ik = (self.Ixx, self.Iyy, self.Izz)
        It = [Ik[0] * s[0][i] * s[0][j] + Ik[1] * s[1][i] * s[1][j] + Ik[2] * s[2][i] * s[2][j]
              for i, j in COMPONENTS[2]]
        return r, d, dI, s, It

    def _potential(self, a1, a2, a3, b1, b2, b3, g1, g2, g3, x, y, zz):
        """V on the components of alpha, beta, gamma, R (module docstring)."""
        _, d, dI, _, It = self._terms(a1, a2, a3, b1, b2, b3, g1, g2, g3, x, y, zz)
        trace = 0.0
        for n, (i, j) in enumerate(COMPONENTS[2]):
            trace = trace + (1.0 if i == j else 2.0) * It[n] * dI[4 + n]
        return -self.m * d[0] + 0.5 * trace

    def _potential_gradient(self, a1, a2, a3, b1, b2, b3, g1, g2, g3, x, y, zz):
        """dV/d(alpha, beta, gamma, R): 12 components."""
        r, d, dI, s, It = self._terms(a1, a2, a3, b1, b2, b3, g1, g2, g3, x, y, zz)
        m = self.m
        # G_l = dV/dr_l = -m g_l + 1/2 sum_ij I~_ij T_ijl
        G = []
        for ll in range(3):
            acc = 0.0
            for n, (i, j) in enumerate(COMPONENTS[2]):
                acc = acc + (1.0 if i == j else 2.0) * It[n] * dI[10 + _sym(_I3, i, j, ll)]
            G.append(-m * d[1 + ll] + 0.5 * acc)
        A = ((a1, b1, g1), (a2, b2, g2), (a3, b3, g3))  # A[k][j]: component k of column j (alpha, beta, gamma)
        R = (x, y, zz)
        Ik = (self.Ixx, self.Iyy, self.Izz)
        out = []
        for j in range(3):  # dV/dA_kj = G_j R_k + I_k sum_i A_ki H_ij
            for k in range(3):
                hs = A[k][0] * dI[4 + _sym(_I2, 0, j)] + A[k][1] * dI[4 + _sym(_I2, 1, j)] \
                    + A[k][2] * dI[4 + _sym(_I2, 2, j)]
                out.append(G[j] * R[k] + Ik[k] * hs)
        for k in range(3):  # dV/dR_k = sum_i G_i A_ki
            out.append(G[0] * A[k][0] + G[1] * A[k][1] + G[2] * A[k][2])
        return tuple(out)

    # ------------------------------------------------------------------ Hessian
    def potential_hessian(self, z: np.ndarray, fourth_step: float | None = None) -> np.ndarray:
        """Hessian of V with respect to (alpha, beta, gamma, R), 12x12.

        Analytic in the field's derivatives to the fourth order (exact for the harmonics and the
        point-mass term, a fourth-order difference of the exact third derivatives, relative step
        ``fourth_step``, for the ellipsoid and the polyhedron: :meth:`~.field.GravityField.fourth`).
        """
        z = np.asarray(z, dtype=float)
        A = np.column_stack([z[3:6], z[6:9], z[9:12]])       # A[k, j]
        R = z[12:15]
        r = A.T @ R
        f, fI = self.field, self._inertia_field
        d = f.derivatives(*r)
        dI = d if self._shared else fI.derivatives(*r)
        g, H = np.array(d[1:4]), tensor(d[4:10], 2)
        HI, TI, QI = tensor(dI[4:10], 2), tensor(dI[10:20], 3), tensor(fI.fourth(*r, step=fourth_step), 4)
        Ik = np.array([self.Ixx, self.Iyy, self.Izz])
        It = (A.T * Ik) @ A                                   # I~ = A^T diag(I) A
        m = self.m
        G = -m * g + 0.5 * np.einsum("ij,ijl->l", It, TI)
        M = -m * H + 0.5 * np.einsum("ij,ijln->ln", It, QI)
        X = Ik[:, None, None] * np.einsum("ki,ijl->kjl", A, TI)   # X[k, j, l]
        Hm = np.zeros((12, 12))
        # A-A block: index 3 j + k
        AA = (np.einsum("k,jn,q->kjqn", R, M, R) + np.einsum("k,qnj->kjqn", R, X)
              + np.einsum("kjn,q->kjqn", X, R) + np.einsum("kq,k,jn->kjqn", np.eye(3), Ik, HI))
        Hm[:9, :9] = AA.transpose(1, 0, 3, 2).reshape(9, 9)
        # R-A block: d2V/dR_k dA_qn = G_n delta_kq + sum_i A_ki (M_in R_q + X_qni)
        RA = (np.einsum("n,kq->kqn", G, np.eye(3)) + np.einsum("ki,in,q->kqn", A, M, R)
              + np.einsum("ki,qni->kqn", A, X))
        Hm[9:12, :9] = RA.transpose(0, 2, 1).reshape(3, 9)
        Hm[:9, 9:12] = Hm[9:12, :9].T
        Hm[9:12, 9:12] = A @ M @ A.T
        return Hm

    def hessian_error(self, z: np.ndarray) -> np.ndarray:
        """An estimate of the error the fourth derivatives by differences leave in :meth:`potential_hessian`:
        the change when their step doubles (zeros where they are exact)."""
        if self._inertia_field.exact_fourth:
            return np.zeros((12, 12))
        return self.potential_hessian(z, 2.0 * FOURTH_STEP) - self.potential_hessian(z)
