"""Building the FMUs: pythonfmu (:mod:`.build`), native C (:mod:`.native`), host checks (:mod:`.host`)."""

from pathlib import Path
from typing import Any, Collection

#: The two kinds of FMU: "native" (compiled C, no Python at run time; FMI 2.0 and 3.0 in
#: ``<fmu_dir>/native/fmi2`` and ``fmi3``) and "pythonfmu" (the Python slaves, FMI 2.0,
#: ``<fmu_dir>`` itself).
FMU_KINDS = ("native", "pythonfmu")
#: The FMI versions of the native FMUs.
FMI_VERSIONS = (2, 3)
#: The platforms the native FMUs are compiled for, by their FMI 2.0 names (FMI 3.0: ``x86_64-linux``,
#: ``x86_64-windows``): ``linux64`` with ``cc``, ``win64`` with the mingw-w64 cross compiler.
PLATFORMS = ("linux64", "win64")
#: Sub-folder of the FMU output folder that holds the native FMUs (one folder per FMI version).
NATIVE_SUBDIR = "native"
#: The plant's and the controller's model identifiers (their FMUs' file names without ``.fmu``).
PLANT, CONTROLLER = "AsteroidSpacecraft", "HoveringController"


def native_dir(out_dir: str | Path = "build/fmus", fmi_version: int = 2) -> Path:
    """The folder of one FMI version's native FMUs: ``<out_dir>/native/fmi<version>``."""
    return Path(out_dir) / NATIVE_SUBDIR / f"fmi{fmi_version}"


def native_paths(out_dir: str | Path = "build/fmus", fmi_version: int = 2) -> dict[str, Path]:
    """Where :func:`~asteroid_hover.fmu.native.build_native_fmus` puts the plant and the controller
    (model id -> path): ``<out_dir>/native/fmi<version>/<model id>.fmu``."""
    return {name: native_dir(out_dir, fmi_version) / f"{name}.fmu" for name in (PLANT, CONTROLLER)}


def check_selection(field: str, values: Any, allowed: Collection[str]) -> None:
    """Refuse a selection of builds (``models``, ``platforms``) that is not a non-empty list of ``allowed``.

    Raises
    ------
    ValueError
        One line naming ``field`` and the rule.
    """
    if isinstance(values, str) or not values or any(v not in allowed for v in values):
        raise ValueError(f"{field}: must be a non-empty list of {', '.join(allowed)}, got {values!r}")
