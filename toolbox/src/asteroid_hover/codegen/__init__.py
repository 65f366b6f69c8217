"""C code generated from the model's own Python equations, for the native FMUs.

:mod:`.symbolic` runs the component-wise functions of :mod:`asteroid_hover.core`
(eq 9, the potential, H, the Casimirs, the radial balance of eq 16 and z_e, the
initial state of eq 67, the control laws of eqs 41-42, 68-69 and the damping law, the
derived outputs) on sympy symbols; :mod:`.generate` prints the expressions as C with
common subexpressions eliminated, together with the data the C needs (the DOP853
tableau, the step-size controller's constants, the state scales, the parameter rules).
The generated files ``c/ah_equations.[ch]`` are committed, so building the FMUs needs
no sympy; their header names the sha256 of the Python sources they were traced from,
and a test fails when they are stale.  Regenerate with ``python -m asteroid_hover.codegen``.

The hand-written C beside them in ``c/`` holds only what is not an equation: the FMI
glue, the integrator loop, state save and restore, root bracketing, logging.
"""

from pathlib import Path

__all__ = ["C_DIR"]

#: The C sources of the native FMUs (package data).
C_DIR = Path(__file__).resolve().parent / "c"
