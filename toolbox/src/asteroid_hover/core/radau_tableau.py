"""The Radau IIA tableau of order 5 and its transformed form (Hairer & Wanner, *Solving ODEs II*,
IV.5 and IV.8; ``radau5.f``), computed from the three collocation nodes.

Radau IIA with s = 3 stages is the collocation method at the nodes c = ((4 - sqrt 6) / 10,
(4 + sqrt 6) / 10, 1): order 5, stiffly accurate, L-stable.  With Z_i = Y_i - y the stage
increments, the stage equations are Z = h (A (x) I) F(Z).  Newton's iteration on them is
decoupled by the eigenbasis of A^-1 = T diag(mu, [[alpha, beta], [-beta, alpha]]) T^-1:
with W = (T^-1 (x) I) Z, one real system (mu / h I - J) and one complex one
((alpha - i beta) / h I - J) per iteration (``radau5.f``; scipy's ``Radau``).  The embedded
error estimate of order 3 is (I - h J / mu)^-1 (h f(y) / mu + sum_i E_i Z_i / mu), i.e.
(mu / h I - J)^-1 (f(y) + sum_i E_i Z_i / h) with the real LU.  The dense output is the
collocation polynomial: y(t_old + x h) = y_old + sum_k (sum_i P_ik Z_i) x^(k + 1).

Data, not equations of the paper: the compiled integrator (``codegen/c/ah_radau.c``) reads it from
the generated C, its Python twin (:mod:`.radau`) from here.  The controller's constants are
``radau5.f``'s and scipy's (safety 0.9 (2 k_max + 1) / (2 k_max + k) after k Newton iterations,
the factor on h within [0.2, 10], err^(-1/4) with Gustafsson's predictive correction, h kept when
the factor is within [1, 1.2] and the Jacobian is not renewed).
"""

from decimal import Decimal, localcontext

import numpy as np

__all__ = ["N_STAGES", "ORDER", "ERROR_ORDER", "NODES", "A", "B", "MU_REAL", "ALPHA", "BETA", "T", "TI", "E", "P",
           "NEWTON_MAXITER", "SAFETY", "MIN_FACTOR", "MAX_FACTOR", "ERROR_EXPONENT", "KEEP_FACTOR",
           "JACOBIAN_RATE"]

N_STAGES = 3
#: Order of the solution, and of the embedded error estimate (its error is O(h^4): the controller's
#: exponent is -1/4; Hairer's starting step is for this order).
ORDER, ERROR_ORDER = 5, 3

Matrix = list[list[Decimal]]


def _inverse(m: Matrix) -> Matrix:
    """The inverse of a 3 x 3 matrix by its adjugate."""
    cof = [[m[(i + 1) % 3][(j + 1) % 3] * m[(i + 2) % 3][(j + 2) % 3]
            - m[(i + 1) % 3][(j + 2) % 3] * m[(i + 2) % 3][(j + 1) % 3] for j in range(3)] for i in range(3)]
    det = sum(m[0][j] * cof[0][j] for j in range(3))
    return [[cof[j][i] / det for j in range(3)] for i in range(3)]


def _eigenvector(m: Matrix, re: Decimal, im: Decimal) -> tuple[list[Decimal], list[Decimal]]:
    """The eigenvector of m for re + i im with last component 1 (from its first two rows, by Cramer's
    rule in complex arithmetic): its real and imaginary parts."""
    def mul(a, b):
        return a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0]

    def sub(a, b):
        return a[0] - b[0], a[1] - b[1]

    def div(a, b):
        d = b[0] * b[0] + b[1] * b[1]
        return (a[0] * b[0] + a[1] * b[1]) / d, (a[1] * b[0] - a[0] * b[1]) / d

    zero = Decimal(0)
    a11, a12, a21, a22 = (m[0][0] - re, -im), (m[0][1], zero), (m[1][0], zero), (m[1][1] - re, -im)
    b1, b2 = (-m[0][2], zero), (-m[1][2], zero)
    det = sub(mul(a11, a22), mul(a12, a21))
    v1, v2 = div(sub(mul(b1, a22), mul(a12, b2)), det), div(sub(mul(a11, b2), mul(b1, a21)), det)
    return [v1[0], v2[0], Decimal(1)], [v1[1], v2[1], zero]


def _tableau() -> dict[str, np.ndarray | float]:
    """Everything in 40-digit decimal arithmetic (the same doubles on every machine), rounded once.

    A_ij = int_0^{c_i} l_j(s) ds (the collocation conditions, l_j the Lagrange polynomials of the
    nodes); the eigenvalues of A^-1, mu = 3 + 3^(2/3) - 3^(1/3) and alpha +- i beta with alpha =
    3 + (3^(1/3) - 3^(2/3)) / 2, beta = (3^(5/6) + 3^(7/6)) / 2 (radau5.f); T = (v_mu, Re v, Im v) with
    v the eigenvector of alpha + i beta, both scaled to a last component of 1 (radau5.f's T), so that
    A^-1 T = T [[mu, 0, 0], [0, alpha, beta], [0, -beta, alpha]]; E = mu (bhat - b)^T A^-1, the
    embedded order-3 solution y + h (f(y) / mu + sum_i bhat_i k_i) less y_new, times mu, in the stage
    increments (h k = A^-1 Z), bhat from sum_i bhat_i c_i^(q-1) + delta_q1 / mu = 1 / q, q = 1, 2, 3;
    P: the polynomial through (0, 0) and (c_i, Z_i), Q_k = sum_i P_ik Z_i."""
    with localcontext() as ctx:
        ctx.prec = 40
        three, s6 = Decimal(3), Decimal(6).sqrt()
        c = [(4 - s6) / 10, (4 + s6) / 10, Decimal(1)]
        A = [[Decimal(0)] * 3 for _ in range(3)]
        for j in range(3):
            a, b = (c[k] for k in range(3) if k != j)
            for i in range(3):
                x = c[i]
                A[i][j] = (x ** 3 / 3 - (a + b) * x ** 2 / 2 + a * b * x) / ((c[j] - a) * (c[j] - b))
        Ai = _inverse(A)
        r1, r2 = three ** (Decimal(1) / 3), three ** (Decimal(2) / 3)
        mu, alpha = 3 + r2 - r1, 3 + (r1 - r2) / 2
        beta = (three ** (Decimal(5) / 6) + three ** (Decimal(7) / 6)) / 2
        vr, _ = _eigenvector(Ai, mu, Decimal(0))
        vc_re, vc_im = _eigenvector(Ai, alpha, beta)
        T = [[vr[i], vc_re[i], vc_im[i]] for i in range(3)]
        V = _inverse([[c[i] ** q for i in range(3)] for q in range(3)])
        rhs = [1 - 1 / mu, Decimal(1) / 2, Decimal(1) / 3]
        bhat = [sum(V[i][q] * rhs[q] for q in range(3)) for i in range(3)]
        E = [mu * sum((bhat[i] - A[2][i]) * Ai[i][j] for i in range(3)) for j in range(3)]
        Vi = _inverse([[c[i] ** (k + 1) for k in range(3)] for i in range(3)])
        P = [[Vi[k][i] for k in range(3)] for i in range(3)]

        def arr(m):
            return np.array([[float(v) for v in row] for row in m])

        return {"NODES": np.array([float(x) for x in c]), "A": arr(A), "MU_REAL": float(mu), "ALPHA": float(alpha),
                "BETA": float(beta), "T": arr(T), "TI": arr(_inverse(T)), "E": np.array([float(x) for x in E]),
                "P": arr(P)}


_TABLEAU = _tableau()
#: The collocation nodes c_i.
NODES = _TABLEAU["NODES"]
#: The collocation coefficients; B = the last row (stiffly accurate).
A = _TABLEAU["A"]
B = A[-1].copy()
#: The eigenvalues of A^-1: mu (real), alpha +- i beta.
MU_REAL, ALPHA, BETA = _TABLEAU["MU_REAL"], _TABLEAU["ALPHA"], _TABLEAU["BETA"]
#: The eigenbasis (T^-1 A^-1 T block diagonal) and its inverse.
T, TI = _TABLEAU["T"], _TABLEAU["TI"]
#: The error weights (y_new less the embedded solution, times mu, in the stage increments).
E = _TABLEAU["E"]
#: The dense output: y(t_old + x h) = y_old + sum_k (sum_i P_ik Z_i) x^(k + 1).
P = _TABLEAU["P"]

#: Newton iterations per attempt (radau5.f's NIT, scipy's NEWTON_MAXITER).
NEWTON_MAXITER = 6
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
ERROR_EXPONENT = -0.25
#: Accepted steps whose factor on h is within [1, KEEP_FACTOR] keep h (and the LUs) when the Jacobian is kept.
KEEP_FACTOR = 1.2
#: The Jacobian is renewed after a step whose Newton iteration took more than two iterations at a
#: contraction rate above this (radau5.f's THET).
JACOBIAN_RATE = 1e-3

for _a in (NODES, A, B, T, TI, E, P):
    _a.setflags(write=False)
