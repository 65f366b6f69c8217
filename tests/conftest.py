"""Shared fixtures.

``cfg``, ``model``, ``eq``, ``la``: the paper's configuration (models/paper.toml), its
model, the relative equilibrium z_e and the linear analysis, built once per test
module (module scope, so no test module sees another's objects).

``fmu_build``, ``fmu_dir``: the plant and controller FMUs (pythonfmu and native) built once per
test run into a temporary folder by docs/fmus.md's own command (:data:`BUILD_ARGS`, run
as written by the CLI's ``main`` in a workspace with ``docs/`` copied), so tests never depend on a stale
``build/fmus`` and tests/test_docs_commands.py checks that command's recorded output
instead of building a second time.  Under pytest-xdist (``make test`` runs ``-n auto``) the workers
share one build: the first worker that needs it builds it under a file lock in the run's shared
temporary folder (:func:`run_shared_dir`), the others wait for it and read its record.

BLAS runs on one thread in the suite and its children (:data:`BLAS_THREADS`).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import NamedTuple

import pytest
from filelock import FileLock
from threadpoolctl import threadpool_limits

#: OpenBLAS threads of the suite: one.  Each test process (one, or each pytest-xdist worker of ``make test``)
#: runs on one core, and the matrices are small (18 x 18), where OpenBLAS's threads cost more than they give: scipy's
#: expm of an 18 x 18 matrix took 50 times longer with two threads than with one here (tests/test_report.py and
#: tests/test_studies.py: 60 s of CPU against 72 s).  The variable is read when a library loads, so it holds
#: for the children (CLI runs, study workers) and for scipy's OpenBLAS, loaded after this line; numpy's,
#: already loaded by pytest-randomly, is limited through threadpoolctl.  A value set outside is kept.
BLAS_THREADS = os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
threadpool_limits(int(BLAS_THREADS), user_api="blas")

from asteroid_hover.core.dynamics import Model  # noqa: E402 (after the thread limit: scipy's BLAS reads it)
from asteroid_hover.core.equilibrium import Equilibrium, find_equilibrium  # noqa: E402
from asteroid_hover.core.params import Config, load_config  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "models" / "paper.toml"
#: docs/fmus.md's build command (after ``asteroid-hover``): the session's FMUs are its output.
BUILD_ARGS = ["build-fmus", "--out", "build/fmus", "--docs", "docs/fmus.md"]


@pytest.fixture(scope="module")
def cfg() -> Config:
    return load_config(PAPER)


@pytest.fixture(scope="module")
def model(cfg: Config) -> Model:
    return Model(cfg.asteroid, cfg.spacecraft)


@pytest.fixture(scope="module")
def eq(cfg: Config, model: Model) -> Equilibrium:
    return find_equilibrium(cfg, model)


@pytest.fixture(scope="module")
def la(cfg: Config):
    from asteroid_hover.analysis.linear import LinearAnalysis

    return LinearAnalysis(cfg)


class FmuBuild(NamedTuple):
    """The session's run of ``asteroid-hover`` :data:`BUILD_ARGS`: in ``workspace``, its process."""

    args: list[str]
    workspace: Path
    proc: subprocess.CompletedProcess


def run_shared_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The temporary folder of this test run that all its processes share.

    Under pytest-xdist each worker's ``basetemp`` is ``.../pytest-N/popen-gwK``: their parent
    ``pytest-N`` belongs to this run alone.  Without xdist it is the run's own ``basetemp``
    (its parent, ``pytest-of-<user>``, is shared with every other run of the user's, a
    concurrent suite among them).
    """
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@pytest.fixture(scope="session")
def fmu_build(tmp_path_factory) -> FmuBuild:
    """docs/fmus.md's build command run once per test run, as written (the CLI's ``main``, in the
    process of the first worker that needs it, so that its later native builds reuse the compiled
    shared objects), in a workspace holding a copy of docs/; the other workers wait on the lock
    and read the recorded exit code and output."""
    from asteroid_hover.cli.main import main
    from asteroid_hover.io import atomic_write_text

    ws = run_shared_dir(tmp_path_factory) / "fmus_shared"
    record = ws.with_name(ws.name + ".json")
    with FileLock(ws.with_name(ws.name + ".lock")):
        if not record.is_file():
            shutil.rmtree(ws, ignore_errors=True)  # left by a worker that died while building
            ws.mkdir()
            shutil.copytree(ROOT / "docs", ws / "docs")
            out, err, here = io.StringIO(), io.StringIO(), Path.cwd()
            os.chdir(ws)
            try:
                with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                    try:
                        code = main(BUILD_ARGS)
                    except SystemExit as exc:  # argparse's refusal
                        code = exc.code if isinstance(exc.code, int) else 2
            finally:
                os.chdir(here)
            atomic_write_text(record, json.dumps({"returncode": code, "stdout": out.getvalue(),
                                                  "stderr": err.getvalue()}))  # whole or not at all
        done = json.loads(record.read_text())
    proc = subprocess.CompletedProcess(["asteroid-hover", *BUILD_ARGS], done["returncode"], done["stdout"],
                                       done["stderr"])
    return FmuBuild(BUILD_ARGS, ws, proc)


@pytest.fixture(scope="session")
def fmu_dir(fmu_build: FmuBuild) -> Path:
    """The FMU folder of the session: the pythonfmu FMUs, and the native ones in native/."""
    if fmu_build.proc.returncode != 0:
        pytest.fail(f"`asteroid-hover {' '.join(fmu_build.args)}` exited {fmu_build.proc.returncode}\n"
                    f"{fmu_build.proc.stderr[-2000:]}")
    return fmu_build.workspace / "build" / "fmus"


@pytest.fixture(scope="session")
def native_fmus(fmu_dir: Path) -> dict[int, dict[str, Path]]:
    """The native FMUs built from the session's pythonfmu FMUs: {fmi version: {model id: path}}."""
    from asteroid_hover.fmu import FMI_VERSIONS, native_paths

    return {v: native_paths(fmu_dir, v) for v in FMI_VERSIONS}


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(config, items):
    """The tests run in random order (pytest-randomly), except that tests/test_native_fmus.py runs
    last: after it, fmpy's fmi2GetReal on a pythonfmu FMU in the same process can segfault
    (reproduced in a fixed order: ``pytest -p no:randomly tests/test_native_fmus.py
    tests/test_fmus.py -x``, found by issue 29's random order), a defect not yet located.  Under pytest-xdist
    (``make test``: ``-n auto``, ``--dist load``) every worker collects this order and the controller hands
    out the tests in it, each worker's in increasing position, so test_native_fmus.py's are each worker's last."""
    items.sort(key=lambda item: item.path.name == "test_native_fmus.py")
