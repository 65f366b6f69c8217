"""Spherical harmonics of any degree and order, with exact derivatives to the fourth order.

U(r) = mu / R  sum_n sum_m (R / r)^(n+1) P_nm(sin phi) (C_nm cos m lambda + S_nm sin m lambda)

with the unnormalised Legendre functions P_nm (no Condon-Shortley phase) and the
unnormalised C_nm, S_nm (a file's fully normalised ones are converted once, on reading).
The exterior solid harmonics Psi_nm = V_nm + i W_nm come from Cunningham's recursions
(Montenbruck & Gill, Satellite Orbits, 2000, sec. 3.2.4); their derivatives are again
solid harmonics one degree up:

    d/dz Psi_nm = -(n - m + 1) Psi_{n+1,m} / R,
    (d/dx + i d/dy) Psi_nm = -Psi_{n+1,m+1} / R,
    (d/dx - i d/dy) Psi_nm = (n - m + 1)(n - m + 2) Psi_{n+1,m-1} / R   (m >= 1),

so every derivative of U is a fixed linear combination of the Psi up to degree N + order:
its coefficients are worked out once per field (:func:`derivative_coefficients`), and one
evaluation is the recursion to degree N + 3 (or N + 4) and a product with them.  The
recursion and the contraction are plain arithmetic (floats, the columns of a batch, or
symbols for the generated code): the third derivatives the coupling force needs, and the
fourth ones of the Hessian, are exact to round-off.

The coefficient file is an ICGEM ``.gfc`` file (the format of the International Centre
for Global Earth Models): a header with ``earth_gravity_constant`` (G M, m^3/s^2),
``radius`` (the reference radius, m), ``max_degree`` and ``norm`` (``fully_normalized``
or ``unnormalized``: it must be said), then lines ``gfc n m C S [sigma_C sigma_S]``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..params import ParameterError
from .field import COMPONENTS, GravityField

__all__ = ["Harmonics", "degree2_field", "solid_harmonics", "solid_harmonics_start", "solid_harmonics_degree",
           "derivative_coefficients", "normalisation", "read_gfc", "gfc_text", "MAX_DEGREE"]

#: Largest degree a field may have: the unnormalised Psi_nm grow like (n + m)!, which stays
#: far inside the double range up to degree MAX_DEGREE + 4 at the reference sphere.
MAX_DEGREE = 40


def normalisation(n: int, m: int) -> float:
    """N_nm with C_nm = N_nm Cbar_nm: sqrt((2 - delta_m0)(2n + 1)(n - m)! / (n + m)!)."""
    return math.sqrt((2.0 - (m == 0)) * (2 * n + 1) * math.factorial(n - m) / math.factorial(n + m))


def solid_harmonics_start(x: Any, y: Any, z: Any, radius: float) -> tuple[Any, ...]:
    """The recursion's scaled coordinates (x, y, z, R) R / r^2 and V_00 = R / r, W_00 = 0 at (x, y, z)."""
    ir2 = 1.0 / (x * x + y * y + z * z)
    rho = radius * ir2
    v00 = radius * ir2 ** 0.5
    return x * rho, y * rho, z * rho, radius * rho, v00, 0.0 * v00


def solid_harmonics_degree(n: int, q: tuple[Any, Any, Any, Any], V1: list, W1: list, V2: list, W2: list) \
        -> tuple[list, list]:
    """Cunningham's recursions for degree n >= 1: V_nm, W_nm (m = 0..n) from degree n - 1 (V1, W1) and
    n - 2 (V2, W2; unused for n = 1); q = (x, y, z, R) R / r^2 of :func:`solid_harmonics_start`."""
    xr, yr, zr, rr = q
    V, W = [], []
    for m in range(n - 1):
        a, b = (2 * n - 1) / (n - m), (n + m - 1) / (n - m)
        V.append(a * zr * V1[m] - b * rr * V2[m])
        W.append(a * zr * W1[m] - b * rr * W2[m])
    V.append((2 * n - 1) * zr * V1[n - 1])               # m = n - 1
    W.append((2 * n - 1) * zr * W1[n - 1])
    V.append((2 * n - 1) * (xr * V1[n - 1] - yr * W1[n - 1]))   # the sectorial term m = n
    W.append((2 * n - 1) * (xr * W1[n - 1] + yr * V1[n - 1]))
    return V, W


def solid_harmonics(x: Any, y: Any, z: Any, radius: float, nmax: int) -> tuple[list, list]:
    """V_nm, W_nm (n <= nmax, m <= n) at (x, y, z): Cunningham's recursions, plain arithmetic.

    V_nm + i W_nm = (R / r)^(n+1) P_nm(sin phi) exp(i m lambda); lists of rows, V[n][m].  One
    degree at a time (:func:`solid_harmonics_degree`: the generated C has one function per degree).
    """
    *q, v00, w00 = solid_harmonics_start(x, y, z, radius)
    V, W = [[v00]], [[w00]]
    for n in range(1, nmax + 1):
        two_back = (V[n - 2], W[n - 2]) if n > 1 else ([], [])
        v, w = solid_harmonics_degree(n, tuple(q), V[n - 1], W[n - 1], *two_back)
        V.append(v)
        W.append(w)
    return V, W


def _derive(K: np.ndarray, axis: int, radius: float) -> np.ndarray:
    """The complex coefficients of d/dx_axis of Re sum K_nm Psi_nm (one degree up)."""
    L = K.shape[0]
    out = np.zeros((L + 1, L + 1), dtype=complex)
    for n in range(L):
        for m in range(n + 1):
            k = K[n, m]
            if k == 0:
                continue
            if axis == 2:
                out[n + 1, m] += -(n - m + 1) * k / radius
                continue
            if m == 0:  # Psi_n0 is real: only Re K matters, and d/dx, d/dy give -V, -W of (n+1, 1)
                out[n + 1, 1] += (-k.real if axis == 0 else 1j * k.real) / radius
                continue
            c = (n - m + 1) * (n - m + 2)
            if axis == 0:
                out[n + 1, m + 1] += -k / (2.0 * radius)
                out[n + 1, m - 1] += c * k / (2.0 * radius)
            else:
                out[n + 1, m + 1] += 1j * k / (2.0 * radius)
                out[n + 1, m - 1] += 1j * c * k / (2.0 * radius)
    return out


def derivative_coefficients(mu: float, radius: float, C: np.ndarray, S: np.ndarray, order: int = 4) -> np.ndarray:
    """Real coefficients of U and its derivatives on the basis [V_nm, W_nm] to degree N + order.

    Row j is the component j of :data:`~.field.COMPONENTS` (orders 0, 1, ..., ``order`` in
    turn); the columns are V_nm then W_nm for n <= N + order, m <= n, row by row.
    """
    N = C.shape[0] - 1
    L = N + order
    K0 = np.zeros((L + 1, L + 1), dtype=complex)
    K0[:N + 1, :N + 1] = (mu / radius) * (C - 1j * S)
    cache: dict[tuple[int, ...], np.ndarray] = {(): K0}
    rows = []
    for k in range(order + 1):
        for idx in COMPONENTS[k]:
            if idx not in cache:
                K = _derive(cache[idx[:-1]], idx[-1], radius)
                cache[idx] = K[:L + 1, :L + 1]
            K = cache[idx]
            tri = np.tril_indices(L + 1)
            rows.append(np.concatenate([K.real[tri], -K.imag[tri]]))  # Re(K Psi) = Re K V - Im K W
    return np.array(rows)


class Harmonics(GravityField):
    """A spherical-harmonic field to degree and order N (unnormalised C_nm, S_nm).

    Parameters
    ----------
    mu : float
        G M [m^3/s^2] of the coefficients.
    radius : float
        Reference radius R [m] (the Brillouin sphere: the series diverges inside it).
    C, S : array_like, shape (N + 1, N + 1)
        Unnormalised coefficients, C[n, m] (m <= n; the rest is ignored).
    brillouin_radius : float, optional
        Radius of the Brillouin sphere (the body's circumscribing sphere) [m]; default and
        at least ``radius``.

    Examples
    --------
    >>> import numpy as np
    >>> C = np.zeros((3, 3)); S = np.zeros((3, 3)); C[0, 0] = 1.0; C[2, 0] = -0.2; C[2, 2] = 0.2
    >>> field = Harmonics(94.0, 500.0, C, S)
    >>> round(float(field.derivatives(1156.5, 0.0, 0.0)[0]), 9)   # mu/r (1 + (R/r)^2 (C20/2 + 3 C22))
    0.091914515
    """

    kind = "harmonics"
    exact_fourth = True

    def __init__(self, mu: float, radius: float, C: Any, S: Any, brillouin_radius: float = 0.0) -> None:
        C, S = np.array(C, dtype=float), np.array(S, dtype=float)
        if C.ndim != 2 or C.shape[0] != C.shape[1] or S.shape != C.shape:
            raise ParameterError(f"gravity.coefficients: C and S must be square (N+1, N+1) arrays, got {C.shape}, "
                                 f"{S.shape}")
        if C.shape[0] - 1 > MAX_DEGREE:
            raise ParameterError(f"gravity.degree: must be <= {MAX_DEGREE}, got {C.shape[0] - 1}")
        self.mu, self.radius, self.degree = float(mu), float(radius), C.shape[0] - 1
        self.C, self.S = np.tril(C), np.tril(S)
        self.brillouin_radius = max(self.radius, float(brillouin_radius))
        self.body_radius = self.brillouin_radius
        rows = derivative_coefficients(self.mu, self.radius, self.C, self.S, order=4)
        # The rows of orders 0-3 need the basis to degree N + 3, those of order 4 to N + 4:
        # keep the columns of each basis (V then W, row by row) once.
        L = self.degree + 4
        size = (L + 1) * (L + 2) // 2

        def columns(nmax: int) -> np.ndarray:
            keep = np.arange((nmax + 1) * (nmax + 2) // 2)
            return np.concatenate([keep, keep + size])

        self._rows3 = rows[:20][:, columns(self.degree + 3)]
        self._rows4 = rows[20:][:, columns(self.degree + 4)]

    def _evaluate(self, rows: np.ndarray, x: Any, y: Any, z: Any, nmax: int) -> tuple[Any, ...]:
        V, W = solid_harmonics(x, y, z, self.radius, nmax)
        basis = [v for row in V for v in row] + [w for row in W for w in row]
        if isinstance(basis[0], (float, np.ndarray)):
            return tuple(np.tensordot(rows, np.array(basis), axes=(1, 0)))
        return tuple(sum(float(c) * b for c, b in zip(row, basis) if c != 0.0) for row in rows)  # symbols

    def derivatives(self, x: Any, y: Any, z: Any) -> tuple[Any, ...]:
        return self._evaluate(self._rows3, x, y, z, self.degree + 3)

    def fourth(self, x: float, y: float, z: float, step: float | None = None) -> tuple[float, ...]:
        """The 15 fourth derivatives, exact (the recursion one degree further; ``step`` unused)."""
        return tuple(float(v) for v in self._evaluate(self._rows4, x, y, z, self.degree + 4))

    def inside(self, x: Any, y: Any, z: Any) -> Any:
        return False  # no shape: the Brillouin sphere is the validity check

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "degree": self.degree, "reference_radius": self.radius}


def degree2_field(asteroid: Any) -> Harmonics:
    """Eq 7's field as harmonics: C00 = 1, C20, C22 of ``asteroid`` at its radius."""
    C = np.zeros((3, 3))
    C[0, 0], C[2, 0], C[2, 2] = 1.0, asteroid.c20, asteroid.c22
    return Harmonics(asteroid.mu, asteroid.radius, C, np.zeros((3, 3)))


# --------------------------------------------------------------------------- files
def read_gfc(path: str | Path, field: str = "gravity.coefficients") -> tuple[float, float, np.ndarray, np.ndarray]:
    """mu, R, C, S (unnormalised) from an ICGEM ``.gfc`` file.

    Raises
    ------
    ParameterError
        An unreadable file, a header without G M, radius or ``norm``, a bad line.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"{field}: cannot read {path} ({exc})") from None
    header: dict[str, str] = {}
    body_start = None
    for i, line in enumerate(lines):
        words = line.split()
        if not words:
            continue
        if words[0].lower() == "end_of_head":
            body_start = i + 1
            break
        if len(words) >= 2:
            header[words[0].lower()] = words[1]
    if body_start is None:
        raise ParameterError(f"{field}: {path}: no end_of_head line (not an ICGEM .gfc file)")
    try:
        mu = float(header["earth_gravity_constant"].replace("D", "e").replace("d", "e"))
        radius = float(header["radius"].replace("D", "e").replace("d", "e"))
    except KeyError as exc:
        raise ParameterError(f"{field}: {path}: the header must give {exc.args[0]}") from None
    except ValueError:
        raise ParameterError(f"{field}: {path}: earth_gravity_constant and radius must be numbers") from None
    norm = header.get("norm", "").lower()
    if norm not in ("fully_normalized", "unnormalized"):
        raise ParameterError(f"{field}: {path}: the header must say norm fully_normalized or unnormalized, "
                             f"got {norm or 'nothing'!r}")
    if not (mu > 0.0 and radius > 0.0 and math.isfinite(mu) and math.isfinite(radius)):
        raise ParameterError(f"{field}: {path}: earth_gravity_constant and radius must be > 0 and finite")
    entries = []
    for k, line in enumerate(lines[body_start:], start=body_start + 1):
        words = line.split()
        if not words:
            continue
        if words[0].lower() != "gfc" or len(words) < 5:
            raise ParameterError(f"{field}: {path}: line {k}: expected 'gfc n m C S', got {line.strip()!r}")
        try:
            n, m = int(words[1]), int(words[2])
            c, s = (float(w.replace("D", "e").replace("d", "e")) for w in words[3:5])
        except ValueError:
            raise ParameterError(f"{field}: {path}: line {k}: n, m must be integers and C, S numbers") from None
        if not (0 <= m <= n) or not (math.isfinite(c) and math.isfinite(s)):
            raise ParameterError(f"{field}: {path}: line {k}: needs 0 <= m <= n and finite C, S")
        entries.append((n, m, c, s))
    if not entries:
        raise ParameterError(f"{field}: {path}: no coefficients")
    N = max(n for n, *_ in entries)
    if N > MAX_DEGREE:
        raise ParameterError(f"{field}: {path}: degree {N} > {MAX_DEGREE}, the largest this model takes")
    C, S = np.zeros((N + 1, N + 1)), np.zeros((N + 1, N + 1))
    C[0, 0] = 1.0  # the central term, when the file leaves it out
    for n, m, c, s in entries:
        f = normalisation(n, m) if norm == "fully_normalized" else 1.0
        C[n, m], S[n, m] = c * f, s * f
    return mu, radius, C, S


def gfc_text(mu: float, radius: float, C: np.ndarray, S: np.ndarray, normalised: bool = True,
             name: str = "asteroid_hover") -> str:
    """Unnormalised C, S as the text of an ICGEM ``.gfc`` file (fully normalised when ``normalised``).

    The caller writes it (``asteroid_hover.io.atomic_write_text``: the core writes no files).
    """
    N = C.shape[0] - 1
    lines = ["begin_of_head", f"modelname {name}", "product_type gravity_field",
             f"earth_gravity_constant {mu:.17g}", f"radius {radius:.17g}", f"max_degree {N}",
             f"norm {'fully_normalized' if normalised else 'unnormalized'}", "errors no",
             "key L M C S", "end_of_head"]
    for n in range(N + 1):
        for m in range(n + 1):
            f = 1.0 / normalisation(n, m) if normalised else 1.0
            lines.append(f"gfc {n} {m} {C[n, m] * f:.17e} {S[n, m] * f:.17e}")
    return "\n".join(lines) + "\n"
