"""Scenario runs through the two FMUs: the fmpy-driven master of :mod:`.cosim`.

:func:`cosimulate` loads the plant and controller FMUs, sets their parameters
from a config, runs the closed loop with a coupling scheme and returns the same
:class:`~.results.SimulationResult` as the in-process simulator, so that
``asteroid-hover cosim`` and ``asteroid-hover simulate`` write the same files.
The monitored signals (F_C - F_C(z_e), errors) are evaluated from the recorded
states with the package's controller code, the same code the controller FMU runs.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Callable

from ..coupling import run_coupled
from ..core.fmu_parameters import controller_values, plant_values
from ..core.params import Config, ParameterError
from ..fmu import FMI_VERSIONS, FMU_KINDS, NATIVE_SUBDIR, native_dir
from ..fmu.build import build_fmus
from ..fmu.native import build_native_fmus
from ..io import output_problem
from ..core.setup import Setup
from .components import FMUController, FMUPlant
from ..sim.results import SimulationResult
from ..core.scenarios import PLANT_RTOL, Scenario, get_scenario

__all__ = ["PLANT_FMU", "CONTROLLER_FMU", "FMU_KINDS", "fmu_folder", "fmu_problem", "check_fmus", "ensure_fmus", "cosimulate"]

PLANT_FMU = "AsteroidSpacecraft.fmu"
CONTROLLER_FMU = "HoveringController.fmu"


def fmu_folder(fmu_dir: str | Path, kind: str = "native", fmi_version: int = 2) -> Path:
    """The folder holding the plant and controller FMUs of ``kind`` under the FMU folder ``fmu_dir``:
    the native ones of FMI ``fmi_version`` in ``<fmu_dir>/native/fmi2`` or ``fmi3``, the pythonfmu
    ones (FMI 2.0 only) in ``<fmu_dir>`` itself."""
    if kind not in FMU_KINDS:
        raise ParameterError(f"fmus: must be one of {FMU_KINDS}, got {kind!r}")
    if fmi_version not in FMI_VERSIONS:
        raise ParameterError(f"fmi: must be one of {FMI_VERSIONS}, got {fmi_version!r}")
    if kind == "pythonfmu":
        if fmi_version != 2:
            raise ParameterError(f"fmi: the pythonfmu FMUs are FMI 2.0 only, got {fmi_version}")
        return Path(fmu_dir)
    return native_dir(fmu_dir, fmi_version)


def fmu_problem(path: str | Path) -> str | None:
    """Why the file ``path`` is no FMU (None: a zip archive with a modelDescription.xml)."""
    path = Path(path)
    if not path.is_file():
        return "not a regular file"
    try:
        with zipfile.ZipFile(path) as z:
            if "modelDescription.xml" not in z.namelist():
                return "not an FMU (a zip archive without modelDescription.xml)"
    except (zipfile.BadZipFile, OSError):
        return "not an FMU (not a zip archive)"
    return None


def check_fmus(fmu_dir: str | Path, kind: str = "native", fmi_version: int = 2) -> list[Path]:
    """The paths of the plant and controller FMUs of ``kind`` (and FMI version) in ``fmu_dir``,
    checked: ParameterError when a file of an FMU's name is no FMU, or when one is missing and
    ``fmu_dir`` is no folder that can be written (to build it)."""
    folder = fmu_folder(fmu_dir, kind, fmi_version)
    fmu_dir = Path(fmu_dir)
    paths = [folder / PLANT_FMU, folder / CONTROLLER_FMU]
    for path in (*paths, fmu_dir / PLANT_FMU, fmu_dir / CONTROLLER_FMU):
        why = fmu_problem(path) if path.exists() else None
        if why is not None:
            raise ParameterError(f"FMU folder {fmu_dir}: {path.name} is {why}; remove it to have it rebuilt")
    if not all(p.is_file() for p in paths):
        problem = output_problem(fmu_dir)
        if problem is not None:
            raise ParameterError(f"FMU folder {fmu_dir}: {problem}")
    return paths


def ensure_fmus(fmu_dir: str | Path, kind: str = "native", log: Callable[[str], None] | None = None,
                fmi_version: int = 2) -> list[Path]:
    """The plant and controller FMUs of ``kind`` (and FMI version), built into ``fmu_dir`` first if
    either is missing.

    The native FMUs are derived from the pythonfmu FMUs' model descriptions, so those are
    built first when missing too.  Raises ParameterError (before any build) when ``fmu_dir``
    is no folder that can be written, or holds a file of an FMU's name that is no FMU.
    """
    paths = check_fmus(fmu_dir, kind, fmi_version)
    if all(p.is_file() for p in paths):
        return paths
    fmu_dir = Path(fmu_dir)
    python_fmus = [fmu_dir / PLANT_FMU, fmu_dir / CONTROLLER_FMU]
    if not all(p.is_file() for p in python_fmus):
        if log:
            log(f"building the pythonfmu FMUs into {fmu_dir} ...")
        python_fmus = build_fmus(fmu_dir)
    if kind == "native":
        if log:
            log(f"building the native FMUs into {fmu_dir / NATIVE_SUBDIR} ...")
        build_native_fmus(fmu_dir, pythonfmu_fmus=python_fmus)
    return paths


def cosimulate(setup: Setup | Config, scenario: Scenario | str, *, fmu_dir: str | Path = "build/fmus",
               plant_fmu: str | Path | None = None, controller_fmu: str | Path | None = None,
               step: float | None = None, coupling: str | None = None, t_end: float | None = None,
               output_step: float | None = None, rtol: float = PLANT_RTOL,
               progress: bool = False, fmus: str = "native", fmi_version: int = 2) -> SimulationResult:
    """Co-simulate a scenario with the plant and controller FMUs.

    Parameters
    ----------
    setup : Setup or Config
        The worked-out setup (a config is worked out here).
    scenario : Scenario or str
    fmu_dir : path
        The FMU folder (``asteroid-hover build-fmus --out``): the pythonfmu FMUs
        ``AsteroidSpacecraft.fmu`` and ``HoveringController.fmu``, the native ones in
        ``native/fmi2/`` (see :func:`fmu_folder`).
    plant_fmu, controller_fmu : path, optional
        Other FMUs with the same variable names (a user's own controller plugs in here).
    step : float, optional
        Communication step [s] (default: the scenario's ``communication_step``: 1 s,
        0.5 s for the undamped shaping scenario).
    coupling : str, optional
        ``zoh-gauss-seidel``, ``zoh-jacobi`` or ``predictor-corrector`` (the default).
    rtol : float
        The plant FMU's integrator tolerance.
    progress : bool
        Show a progress bar (off by default: library calls are quiet; the CLI asks for it).
    fmus : {"native", "pythonfmu"}
        Which kind of FMU from ``fmu_dir`` (native by default: no Python in the FMUs).
    fmi_version : {2, 3}
        Which FMI version of the native FMUs (the pythonfmu FMUs are FMI 2.0); the two give the
        same numbers (one C behind two APIs).

    Returns
    -------
    SimulationResult
        ``status`` "ok", or "incomplete" with a message naming the FMU, the time and
        its log; the samples up to the last good step are kept.
    """
    setup = Setup.of(setup)
    config = setup.config
    if isinstance(scenario, str):
        scenario = get_scenario(config, scenario, t_end=t_end, coupling=coupling, output_step=output_step)
    h = float(step or scenario.communication_step)
    controller = setup.scenario_controller(scenario)
    fmu_dir = fmu_folder(fmu_dir, fmus, fmi_version)
    plant_path = Path(plant_fmu or fmu_dir / PLANT_FMU)
    ctrl_path = Path(controller_fmu or fmu_dir / CONTROLLER_FMU)
    record_every = max(1, int(round(scenario.output_step / h)))
    with FMUPlant(plant_path, plant_values(setup, rtol=rtol)) as plant, \
            FMUController(ctrl_path, controller_values(config, scenario.law, scenario.shaping)) as ctrl:
        run = run_coupled(plant, ctrl, scenario.t_end, h, scenario.coupling,
                          record_every=record_every, progress=progress)
        stats = dict(run.stats, mode="fmu", engine="fmpy", rtol=rtol, fmus=fmus, fmi_version=plant.fmi_version,
                     fmi_calls=plant.calls + ctrl.calls, plant_fmu=str(plant_path), controller_fmu=str(ctrl_path))
    return SimulationResult(run.t, run.z, run.u, controller, scenario.name, scenario.t_end,
                            run.status, run.message, stats)
