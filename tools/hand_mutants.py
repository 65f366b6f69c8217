"""The one-line bugs of issue 29, put back by hand: each must fail its module's tests.

``python tools/hand_mutants.py`` stages a copy of the package per mutant (the checkout is never
written to), applies the one-line change, runs the module's tests (:data:`tools.mutate.TESTS`)
against the copy (``PYTHONPATH`` first, before the editable install) and prints killed or
SURVIVED per mutant; exit 1 when one survives.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mutate import PACKAGE, ROOT, TESTS  # noqa: E402

#: (what, module, the original text, the mutated text).
MUTANTS = [
    ("energy-Casimir decoupling tolerance 1e-12 -> 1e-2", "analysis/energy_casimir.py",
     "DECOUPLING_RTOL = 1e-12\n", "DECOUPLING_RTOL = 1e-2\n"),
    ("[dissipation] unknown-key check removed", "core/params.py",
     '        _check_keys("dissipation", data["dissipation"])\n', ""),
    ("C20 dispersed with the C22 draw (Monte Carlo)", "studies/montecarlo.py",
     'c20=a.c20 * (1 + p["c20_err"])', 'c20=a.c20 * (1 + p["c22_err"])'),
    ("sigma_x / sigma_y swapped (design study)", "studies/design.py",
     "sigma_x=(izz - iyy) / ixx, sigma_y=(izz - ixx) / iyy", "sigma_x=(izz - ixx) / iyy, sigma_y=(izz - iyy) / ixx"),
    ("triangle-inequality tolerance 1e-12 -> 1e-2", "core/params.py",
     "tol = 1e-12 * sum(inertia)", "tol = 1e-2 * sum(inertia)"),
    ("root = true accepted as an equilibrium root", "core/params.py",
     " and not isinstance(self.root, bool)", ""),
]


def _failures(module: str, old: str = "", new: str = "") -> set[str]:
    """The tests of ``module`` that fail against a staged copy of the package with ``old`` -> ``new``."""
    with tempfile.TemporaryDirectory(prefix="hand-mutant-") as tmp:
        src = Path(tmp) / "asteroid_hover"
        shutil.copytree(PACKAGE, src, ignore=shutil.ignore_patterns("__pycache__"))
        shutil.copytree(ROOT / "models", src / "models")
        shutil.copytree(ROOT / "fmu_src", src / "fmu" / "slaves")
        if old:
            path = src / module
            text = path.read_text()
            if text.count(old) != 1:
                raise SystemExit(f"hand_mutants: {module}: {old!r} is not there once")
            path.write_text(text.replace(old, new))
        env = dict(os.environ, PYTHONPATH=tmp, PYTHONDONTWRITEBYTECODE="1", MPLBACKEND="Agg")
        res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:randomly", "-p", "no:cacheprovider",
                              *TESTS[module]], cwd=ROOT, env=env, capture_output=True, text=True)
        if res.returncode not in (0, 1):
            raise SystemExit(f"hand_mutants: pytest exit {res.returncode}:\n{res.stdout[-2000:]}{res.stderr[-2000:]}")
        return {line.split()[1] for line in res.stdout.splitlines() if line.startswith(("FAILED", "ERROR"))}


def main() -> int:
    """Killed: some test of the module fails with the mutant that passes without it."""
    before: dict[str, set[str]] = {}
    killed = 0
    for what, module, old, new in MUTANTS:
        if module not in before:
            before[module] = _failures(module)
            if before[module]:
                print(f"  (failing without a mutant, not counted: {sorted(before[module])})")
        new_failures = sorted(_failures(module, old, new) - before[module])
        killed += bool(new_failures)
        print(f"{'killed' if new_failures else 'SURVIVED'}: {what} ({module})"
              + (f" by {', '.join(new_failures)}" if new_failures else ""), flush=True)
    print(f"{killed} of {len(MUTANTS)} killed")
    return 0 if killed == len(MUTANTS) else 1


if __name__ == "__main__":
    sys.exit(main())
