"""Building the FMUs: pythonfmu (:mod:`.build`), native C (:mod:`.native`), host checks (:mod:`.host`)."""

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


def check_selection(field: str, values: Any, allowed: Collection[str]) -> None:
    """Refuse a selection of builds (``models``, ``platforms``) that is not a non-empty list of ``allowed``.

    Raises
    ------
    ValueError
        One line naming ``field`` and the rule.
    """
    if isinstance(values, str) or not values or any(v not in allowed for v in values):
        raise ValueError(f"{field}: must be a non-empty list of {', '.join(allowed)}, got {values!r}")
