"""Building the FMUs: pythonfmu (:mod:`.build`), native C (:mod:`.native`), host checks (:mod:`.host`)."""

#: The two kinds of FMU: "native" (compiled C, no Python at run time; FMI 2.0 and 3.0 in
#: ``<fmu_dir>/native/fmi2`` and ``fmi3``) and "pythonfmu" (the Python slaves, FMI 2.0,
#: ``<fmu_dir>`` itself).
FMU_KINDS = ("native", "pythonfmu")
#: The FMI versions of the native FMUs.
FMI_VERSIONS = (2, 3)
#: The platforms the native FMUs are compiled for, by their FMI 2.0 names (FMI 3.0: ``x86_64-linux``,
#: ``x86_64-windows``): ``linux64`` with ``cc``, ``win64`` with the mingw-w64 cross compiler.
PLATFORMS = ("linux64", "win64")
