"""One vocabulary for what each test proves, used by every command, table and the report.

Two tests answer different questions, and neither alone answers all of them:

* the **energy-Casimir test** (eqs 18-27, with shaping eqs 44-61) is *sufficient*: all
  twelve tangent eigenvalues of the projected Hessian positive mean z_e is a
  constrained minimum of H + C (or F_C), hence Lyapunov stable: **energy-Casimir
  certified**.  A failed test means **not certified**, not unstable;
* the **spectrum** of the linearisation: an eigenvalue with Re s > 0 proves instability
  (**linearly unstable**); all Re s < 0 proves local asymptotic stability
  (**asymptotically stable**); eigenvalues on the imaginary axis (**spectrally stable
  (marginal)**) decide nothing for the nonlinear system.

:func:`combined` joins the two into one verdict with its reason.

Examples
--------
>>> combined(True, SPECTRALLY_STABLE)[0]
'Lyapunov stable'
>>> combined(False, SPECTRALLY_STABLE)[0]
'undecided'
"""

from __future__ import annotations

__all__ = ["EC_CERTIFIED", "EC_NOT_CERTIFIED", "LINEARLY_UNSTABLE", "SPECTRALLY_STABLE", "ASYMPTOTICALLY_STABLE",
           "SPECTRAL_VERDICTS", "ec_word", "combined"]

EC_CERTIFIED = "energy-Casimir certified"
EC_NOT_CERTIFIED = "not certified"
LINEARLY_UNSTABLE = "linearly unstable"
SPECTRALLY_STABLE = "spectrally stable (marginal)"
ASYMPTOTICALLY_STABLE = "asymptotically stable"
#: The verdicts of the spectrum, worst first.
SPECTRAL_VERDICTS = (LINEARLY_UNSTABLE, SPECTRALLY_STABLE, ASYMPTOTICALLY_STABLE)


def ec_word(certified: bool | None) -> str:
    """``energy-Casimir certified`` / ``not certified``; ``not applicable`` (None) for a law that is not
    of potential-shaping form (LQR), where the test says nothing."""
    if certified is None:
        return "not applicable"
    return EC_CERTIFIED if certified else EC_NOT_CERTIFIED


def combined(certified: bool | None, spectrum: str) -> tuple[str, str]:
    """The combined verdict and its reason, from the certificate and the spectrum's verdict.

    Parameters
    ----------
    certified : bool or None
        The energy-Casimir test passed; None where it does not apply (a law that is
        not of potential-shaping form, such as LQR).
    spectrum : str
        One of :data:`SPECTRAL_VERDICTS`.

    Returns
    -------
    (verdict, reason) : tuple of str
        ``unstable``, ``asymptotically stable``, ``Lyapunov stable`` or ``undecided``.
    """
    if spectrum == LINEARLY_UNSTABLE:
        return "unstable", "the linearisation has an eigenvalue with Re s > 0"
    if spectrum == ASYMPTOTICALLY_STABLE:
        why = "every eigenvalue of the linearisation has Re s < 0 (locally, Lyapunov's indirect method)"
        return "asymptotically stable", why + ("; energy-Casimir certified as well" if certified else "")
    if certified:
        return "Lyapunov stable", ("energy-Casimir certified: z_e is a constrained minimum of the modified energy "
                                   "(the spectrum on the imaginary axis agrees)")
    return "undecided", ("spectrally stable (marginal) but not energy-Casimir certified: eigenvalues on the "
                         "imaginary axis decide nothing nonlinearly, and the sufficient conditions of eqs 25-27 fail")
