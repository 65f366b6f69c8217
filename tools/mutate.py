"""Mutation testing of one module with mutmut: ``make mutate MODULE=core/params.py``.

mutmut 3 imports the mutated copy from ``mutants/src`` (or ``mutants/`` or ``mutants/source``),
so the package is staged in the layout it expects: ``build/mutation/<module>/src/asteroid_hover``
(with ``models/`` and ``fmu_src/`` where an installed wheel has them), ``tests/`` (module-scoped
fixtures made function-scoped, see :func:`stage`) and ``models/`` beside it, and a
``pyproject.toml`` holding only the mutmut and pytest settings. Only the chosen
module is mutated; the tests run are the module's own (:data:`TESTS`, or ``--tests``), in-process
(subprocess tests would import the unmutated package). The checkout is never written to.

Prints the figures (mutants tried, killed, survived, timed out, not covered) and the surviving
mutants' names; ``--show`` prints their diffs. ``docs/mutation.md`` has the figures per module and
the reasons the survivors that are left are equivalent.
"""

from __future__ import annotations

import argparse
import fnmatch
import os
import re
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "toolbox" / "src" / "asteroid_hover"

#: The tests that exercise each module, in-process and fast (a module's own test file first).
#: ``-k`` deselects the tests that start subprocesses or take long.
TESTS: dict[str, list[str]] = {
    # the in-process input checks of test_faults too, without the cases that run past the validation (-k filters
    # every file given, so test_params is named in it)
    "core/params.py": ["tests/test_params.py", "tests/test_faults.py", "-k", "test_params or bom or utf8 or (hostile "
                       "and not fmu) or (malformed_config and not demo and not cosim and not inside)"],
    "core/dynamics.py": ["tests/test_dynamics.py", "tests/test_conservation.py", "tests/test_equilibrium.py"],
    # the truth fields' continuation and the inside-body checks too (their CLI runs are in-process)
    "core/equilibrium.py": ["tests/test_equilibrium.py", "tests/test_params.py", "tests/test_truth_fields.py",
                            "tests/test_faults.py", "-k", "test_equilibrium or test_params or (truth_fields and not "
                            "example) or inside_body or malformed_config"],
    "core/controllers.py": ["tests/test_controllers.py", "tests/test_robust.py"],
    "analysis/energy_casimir.py": ["tests/test_energy_casimir.py"],
    "analysis/definiteness.py": ["tests/test_energy_casimir.py"],
    "analysis/rounding.py": ["tests/test_energy_casimir.py"],
    # the energy-Casimir tests that analyse a case (the undecided boundary) are run too
    "analysis/linear.py": ["tests/test_linear.py", "tests/test_energy_casimir.py"],
    # split out of analysis/linear.py (its rounds one to ten measured them there)
    "analysis/spectra.py": ["tests/test_linear.py", "tests/test_energy_casimir.py"],
    "analysis/reduced.py": ["tests/test_linear.py", "tests/test_forced_analysis.py"],
    "analysis/sampled.py": ["tests/test_linear.py"],
    # the Python master against the C one (bit for bit) and the in-process sampled runs; the FMU tests
    # would build the FMUs once per mutant
    "coupling.py": ["tests/test_coupling.py", "tests/test_compiled.py", "tests/test_simulate.py", "tests/test_cosim.py",
                    "-k", "test_coupling or ((master or sampled or predictor_corrector_is or jacobi_rate) "
                    "and not fmpy and not openmodelica)"],
    "studies/montecarlo.py": ["tests/test_montecarlo_statistics.py", "tests/test_robust_montecarlo.py",
                              "tests/test_studies.py", "-k", "statistics or monte or wilson or dispersion or spec"],
    # its computations' tests (seconds); the study runner's (batch.py: dask, resume, killed workers), the
    # 21 x 21 map and the gain study's simulations (test_gain_study_small, test_gain_check_engines_agree)
    # are left out: with them a mutant takes 10-40 s
    "studies/design.py": ["tests/test_design_study.py", "tests/test_studies.py", "-k",
                          "design_study or sigma or bad_spec or gain_pair_point or presets or regions_over"],
}

_PYPROJECT = """\
[tool.mutmut]
source_paths = ["src"]
only_mutate = ["src/asteroid_hover/{module}"]
also_copy = ["models"]
pytest_add_cli_args = ["-p", "no:randomly", "-p", "no:cacheprovider", "-q", "-x", "--no-header"]
pytest_add_cli_args_test_selection = {tests}
timeout_multiplier = 5.0
timeout_constant = 30.0
use_git_change_detection = false

[tool.pytest.ini_options]
addopts = "-ra"
markers = ["slow: longer runs", "packaging: the wheel check"]
"""


def _module_path(name: str) -> str:
    """``core.params``, ``core/params.py`` or ``asteroid_hover/core/params.py`` -> ``core/params.py``."""
    name = name.removeprefix("toolbox/src/").removeprefix("asteroid_hover/").removeprefix("asteroid_hover.")
    if not name.endswith(".py"):
        name = name.replace(".", "/") + ".py"
    if not (PACKAGE / name).is_file():
        raise SystemExit(f"mutate: MODULE: no module {name} in {PACKAGE}")
    return name


def stage(module: str, tests: list[str], where: Path) -> None:
    """Lay out the package, the tests and the settings for mutmut under ``where`` (emptied first)."""
    if where.exists():
        shutil.rmtree(where)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.so", "*.o")
    pkg = where / "src" / "asteroid_hover"
    shutil.copytree(PACKAGE, pkg, ignore=ignore)
    shutil.copytree(ROOT / "models", pkg / "models", ignore=ignore)
    shutil.copytree(ROOT / "fmu_src", pkg / "fmu" / "slaves", ignore=ignore)
    shutil.copytree(ROOT / "tests", where / "tests", ignore=ignore)
    # mutmut runs, per mutant, the tests that called the mutated function while it collected its
    # stats; a module-scoped fixture is computed once, in the first test that uses it, so the
    # tests after it would never be run on its mutants. Function scope attributes every call.
    for test in (where / "tests").glob("*.py"):
        text = test.read_text()
        if '@pytest.fixture(scope="module")' in text:
            test.write_text(text.replace('@pytest.fixture(scope="module")', "@pytest.fixture"))
    shutil.copytree(ROOT / "models", where / "models", ignore=ignore)
    tests_toml = "[" + ", ".join(f'"{t}"' for t in tests) + "]"
    (where / "pyproject.toml").write_text(_PYPROJECT.format(module=module, tests=tests_toml))


def _results(where: Path, env: dict[str, str]) -> list[tuple[str, str]]:
    """(mutant name, status) of every mutant: mutmut's ``results --all true``."""
    out = subprocess.run([sys.executable, "-m", "mutmut", "results", "--all", "true"], cwd=where, env=env,
                         capture_output=True, text=True, check=True).stdout
    rows = []
    for line in out.splitlines():
        m = re.match(r"\s*(\S+__mutmut_\d+):\s*(.+?)\s*$", line)
        if m:
            rows.append((m.group(1), m.group(2)))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("module", help="a module of asteroid_hover, e.g. core/params.py or analysis.linear")
    parser.add_argument("--tests", nargs=argparse.REMAINDER,
                        help="pytest arguments selecting the tests (default: the module's own, see TESTS)")
    parser.add_argument("--max-children", type=int, default=os.cpu_count() or 2, help="parallel mutants")
    parser.add_argument("--show", action="store_true", help="print the surviving mutants' diffs")
    parser.add_argument("--only", metavar="GLOB", action="append",
                        help="mutate only the functions matching GLOB (e.g. 'x_draw_sample*', 'x*wilson*'; "
                             "methods are 'xǁClassǁname*'); repeatable")
    parser.add_argument("--out", type=Path, default=ROOT / "build" / "mutation",
                        help="staging folder (default build/mutation)")
    args = parser.parse_args(argv)
    module = _module_path(args.module)
    tests = args.tests or TESTS.get(module)
    if not tests:
        raise SystemExit(f"mutate: no tests listed for {module}: pass --tests tests/test_x.py ...")
    where = args.out / module.removesuffix(".py").replace("/", ".")
    stage(module, tests, where)
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1", MPLBACKEND="Agg")
    env.pop("PYTHONPATH", None)
    print(f"mutate: {module} against {' '.join(tests)} (staged in {where})", flush=True)
    prefix = "asteroid_hover." + module.removesuffix(".py").replace("/", ".") + "."
    names = [prefix + g + ("" if g.endswith("*") else "*") for g in args.only or []]
    run = subprocess.run([sys.executable, "-m", "mutmut", "run", "--max-children", str(args.max_children), *names],
                         cwd=where, env=env)
    if run.returncode != 0:
        print(f"mutate: mutmut run failed (exit {run.returncode})", file=sys.stderr)
        return 1
    rows = _results(where, env)
    if names:
        rows = [(n, st) for n, st in rows if any(fnmatch.fnmatchcase(n, g) for g in names)]
    counts = Counter(status for _, status in rows)
    survivors = [name for name, status in rows if status == "survived"]
    print(f"\n{module}: {len(rows)} mutants tried, {counts['killed']} killed, {len(survivors)} survived, "
          f"{counts['timeout']} timed out, {counts['no tests']} not covered by the tests"
          + "".join(f", {n} {s}" for s, n in sorted(counts.items())
                    if s not in ("killed", "survived", "timeout", "no tests")))
    for name in survivors:
        print(f"  survived: {name}")
        if args.show:
            diff = subprocess.run([sys.executable, "-m", "mutmut", "show", name], cwd=where, env=env,
                                  capture_output=True, text=True).stdout
            print("    " + diff.strip().replace("\n", "\n    "))
    return 0


if __name__ == "__main__":
    sys.exit(main())
