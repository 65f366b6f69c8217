"""Build the native FMUs: the plant and the controller compiled from the generated C.

The native FMUs need no Python at run time.  They present exactly the interface of the
pythonfmu FMUs (:mod:`.build`): the model description of each is derived from the
pythonfmu FMU's post-processed ``modelDescription.xml`` (the one variable list; the
value references, names, causalities, variabilities, units, descriptions, start values,
DefaultExperiment and ModelStructure are carried over), and the C variable table
``ah_variables.h`` is written from the same description.  What is added:

* the ModelExchange interface (the plant: ``der(...)`` variables after the interface's
  own, the ``Derivatives`` of ModelStructure with the dependencies of eq 9's expressions;
  the controller has no continuous states);
* the FMI 3.0 form of both descriptions (the same variables as ``Float64``, ``Int32``,
  ``Boolean``) and ``sources/buildDescription.xml``.

Layout of the output folder (``build/fmus/native`` by default)::

    fmi2/AsteroidSpacecraft.fmu   FMI 2.0 CoSimulation + ModelExchange (18 states)
    fmi2/HoveringController.fmu   FMI 2.0 CoSimulation + ModelExchange (no states)
    fmi3/AsteroidSpacecraft.fmu   FMI 3.0 CoSimulation + ModelExchange
    fmi3/HoveringController.fmu   FMI 3.0 CoSimulation + ModelExchange

Each holds ``binaries/linux64`` (compiled here with ``cc``), ``binaries/win64`` when the
mingw-w64 cross compiler ``x86_64-w64-mingw32-gcc`` is on the PATH, ``sources/`` (all
the C and the FMI headers: ``cc -shared -fPIC -O2 -I. *.c -lm`` builds it anywhere) and
``documentation/index.html``.
"""

from __future__ import annotations

import hashlib
import html
import json
import os
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Sequence
from xml.dom import minidom
from xml.etree import ElementTree as ET

import fmpy

from ..codegen import C_DIR
from ..compiled.build import cache_dir, compiler_identity, prune
from ..core import dynamics
from ..core.gravity.serial import FIELD_FILE, field_from_data
from ..core.params import Config
from ..io import atomic_path
from . import FMI_VERSIONS, PLANT, PLATFORMS, check_selection, native_dir, structure
from .build import BuildError, variable_rows
from .field_file import NATIVE_FIELD_FILE, field_bytes
from .host import runtime_requirements

__all__ = ["FMI_VERSIONS", "PLATFORMS", "build_native_fmus", "capabilities", "cross_compiler",
           "native_description"]

#: The model-independent C (equations, numerics, FMU logic); the glue is fmi2.c or fmi3.c.
C_SOURCES = ("ah_equations.c", "ah_field_equations.c", "ah_forces.c", "ah_field.c", "ah_carlson.c", "ah_polyhedron.c",
             "ah_dop853.c", "ah_model.c", "ah_field_file.c", "ah_fmu.c", "ah_fmu_state.c", "ah_directional.c")
#: The part of :data:`C_SOURCES` that is the same in every model and FMI version (no FMI types, no
#: ah_variables.h): compiled once per compiler and sources into the user's cache (:func:`_shared_objects`),
#: its objects linked into each FMU.
SHARED_SOURCES = C_SOURCES[:9]
C_HEADERS = ("ah_equations.h", "ah_field_equations.h", "ah_forces.h", "ah_field.h", "ah_ode.h", "ah_dop853.h",
             "ah_model.h",
             "ah_field_file.h", "ah_fmu.h", "ah_directional.h")
FMI_HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
               3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
FMI_HEADER_DIR = Path(fmpy.__file__).resolve().parent / "c-code"
MINGW = "x86_64-w64-mingw32-gcc"

GENERATION_TOOL = "asteroid-hover native (C generated from the model's Python equations)"
#: The capability flags both interfaces declare (FMI 2.0, FMI 3.0).
FMI2_CAPABILITIES = {"canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
                     "canNotUseMemoryManagementFunctions": "true", "canBeInstantiatedOnlyOncePerProcess": "false",
                     "providesDirectionalDerivative": "true"}
FMI3_CAPABILITIES = {"canGetAndSetFMUState": "true", "canSerializeFMUState": "true",
                     "providesDirectionalDerivatives": "true", "providesAdjointDerivatives": "true"}
#: The binaries/ folder names of Linux and Windows (x86_64) in FMI 2.0 and FMI 3.0.
#: Each FMI version's names of :data:`PLATFORMS`.
_PLATFORMS = {2: dict(zip(PLATFORMS, PLATFORMS)), 3: dict(zip(PLATFORMS, ("x86_64-linux", "x86_64-windows")))}
_TYPES = {"Real": "AH_TYPE_REAL", "Integer": "AH_TYPE_INTEGER", "Boolean": "AH_TYPE_BOOLEAN"}
_FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
_CAUSALITIES = ("parameter", "input", "output", "local")
#: The time derivative of each state block: (declaredType, what it is).
_DERIVATIVE_DOC = {
    "Pi": ("Torque", "rate of the angular momentum (eq 9)"),
    "alpha": (None, "rate of the asteroid axis u in the body frame (eq 9) [1/s]"),
    "beta": (None, "rate of the asteroid axis v in the body frame (eq 9) [1/s]"),
    "gamma": (None, "rate of the asteroid axis w in the body frame (eq 9) [1/s]"),
    "R": ("Velocity", "rate of the position (eq 9)"),
    "P": ("Force", "rate of the linear momentum (eq 9)"),
}


def cross_compiler() -> str | None:
    """The mingw-w64 cross compiler for win64 binaries, if installed."""
    return shutil.which(MINGW)


# ----------------------------------------------------------------------------- variables
def _variables(root: ET.Element) -> list[dict]:
    """The pythonfmu description's variables in value-reference order, plus the plant's derivatives."""
    out = []
    for sv in root.find("ModelVariables"):
        value = sv[0]
        out.append({"name": sv.get("name"), "vr": int(sv.get("valueReference")), "type": value.tag,
                    "causality": sv.get("causality", "local"), "variability": sv.get("variability", "continuous"),
                    "initial": sv.get("initial"), "description": sv.get("description", ""),
                    "attrib": {k: v for k, v in value.attrib.items()}})
    if [v["vr"] for v in out] != list(range(len(out))):
        raise BuildError("the pythonfmu value references are not 0, 1, 2, ...: cannot index the C table by them")
    if root.get("modelName") == PLANT:
        index = {v["name"]: i + 1 for i, v in enumerate(out)}
        for name in dynamics.STATE_NAMES:
            block, idx = name.split("[")
            dtype, text = _DERIVATIVE_DOC[block]
            attrib = {"derivative": str(index[name])}
            if dtype:
                attrib["declaredType"] = dtype
            out.append({"name": f"der({name})", "vr": len(out), "type": "Real", "causality": "local",
                        "variability": "continuous", "initial": "calculated", "attrib": attrib,
                        "description": f"{text}, component {idx[0]}", "state": name})
    return out


def _carries_field(variables: list[dict]) -> bool:
    """Whether the plant carries a truth field (its gravity_model defaults to one)."""
    return any(v["name"] == "gravity_model" and v["attrib"].get("start", "0") != "0" for v in variables)


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _variables_header(model_id: str, guid: str, variables: list[dict]) -> str:
    lines = [
        f"/* GENERATED by asteroid_hover.fmu.native from the model description of {model_id}: do not edit. */",
        "#ifndef AH_VARIABLES_H", "#define AH_VARIABLES_H", "",
        "#define AH_PLANT 1" if model_id == PLANT else "#define AH_CONTROLLER 1",
        f"#define AH_MODEL_IDENTIFIER {model_id}", f"#define AH_GUID {_c_string(guid)}",
        f"#define AH_NV {len(variables)}", "",
        "enum { AH_TYPE_REAL, AH_TYPE_INTEGER, AH_TYPE_BOOLEAN };",
        "enum { " + ", ".join(f"AH_CAUSALITY_{c.upper()}" for c in _CAUSALITIES) + " };",
        "typedef struct { const char *name; int type; int causality; double start; } AhVariable;", "",
        "static const AhVariable ah_variables[AH_NV] = {",
    ]
    for v in variables:
        start = v["attrib"].get("start")
        if start is None:
            start = "0.0"
        elif v["type"] == "Boolean":
            start = "1.0" if start == "true" else "0.0"
        else:
            start = repr(float(start))
        lines.append(f"    {{{_c_string(v['name'])}, {_TYPES[v['type']]}, "
                     f"AH_CAUSALITY_{v['causality'].upper()}, {start}}},  /* vr {v['vr']} */")
    lines += ["};", "", "#endif", ""]
    return "\n".join(lines)


def _guid(model_id: str, xml_variables: bytes) -> str:
    """Deterministic: the same variables and C sources give the same GUID."""
    h = hashlib.sha256(model_id.encode() + xml_variables)
    for name in sorted(p.name for p in C_DIR.iterdir() if p.suffix in (".c", ".h")):
        h.update((C_DIR / name).read_bytes())
    return "{" + str(uuid.UUID(h.hexdigest()[:32])) + "}"


def native_description(root: ET.Element, platforms: tuple[str, ...]) -> str:
    """The pythonfmu FMU's model text with what the native FMU needs instead of what pythonfmu needs."""
    text, suffix = root.get("description", ""), " " + runtime_requirements("pythonfmu")
    if not text.endswith(suffix):
        raise BuildError("the pythonfmu model description does not end with its run-time requirements "
                         "(built by another version?): rebuild the pythonfmu FMUs")
    return f"{text[:-len(suffix)]} {runtime_requirements('native', platforms)}"


# ----------------------------------------------------------------------------- FMI 2.0
def _fmi2_structure(md: ET.Element, variables: list[dict]) -> ET.Element:
    """ModelStructure by index: Outputs, the plant's Derivatives, InitialUnknowns (fmu.structure)."""
    model_id = md.get("modelName")
    index = {v["name"]: i + 1 for i, v in enumerate(variables)}
    unknowns = structure.unknowns(model_id, truth=_carries_field(variables))
    states = {v["state"] for v in variables if "state" in v}
    continuous = {n: i for n, i in index.items() if n in states or variables[i - 1]["causality"] == "input"}
    initial = {n: i for n, i in index.items() if variables[i - 1]["causality"] in ("input", "parameter")}
    el = ET.Element("ModelStructure")
    groups = [("Outputs", [v for v in variables if v["causality"] == "output"]),
              ("Derivatives", [v for v in variables if "state" in v]),
              ("InitialUnknowns", [v for v in variables if v["causality"] == "output" or "state" in v])]
    for tag, members in groups:
        if not members:
            continue
        group = ET.SubElement(el, tag)
        for v in members:
            u = unknowns[v["name"]]
            deps = u.initial if tag == "InitialUnknowns" else u.continuous
            ET.SubElement(group, "Unknown", index=str(index[v["name"]]),
                          **structure.dependency_attributes(deps, initial if tag == "InitialUnknowns" else continuous))
    return el


def _fmi2_description(root: ET.Element, variables: list[dict], guid: str, platforms: tuple[str, ...]) -> ET.Element:
    """The pythonfmu description with the native FMU's capabilities (and the plant's ME part)."""
    model_id = root.get("modelName")
    md = ET.fromstring(ET.tostring(root))
    md.set("guid", guid)
    md.set("generationTool", GENERATION_TOOL)
    md.set("description", native_description(root, platforms))
    md.attrib.pop("generationDateAndTime", None)
    for tag in ("CoSimulation", "ModelExchange"):
        for node in md.findall(tag):
            md.remove(node)
    cs = ET.Element("CoSimulation", {**FMI2_CAPABILITIES, "modelIdentifier": model_id, "needsExecutionTool": "false",
                                      "canHandleVariableCommunicationStepSize": "true",
                                      "canInterpolateInputs": "false"})
    md.insert(0, cs)
    md.insert(0, ET.Element("ModelExchange", {**FMI2_CAPABILITIES, "modelIdentifier": model_id,
                                              "needsExecutionTool": "false",
                                              "completedIntegratorStepNotNeeded": "true"}))
    md.set("numberOfEventIndicators", "0")
    mv = md.find("ModelVariables")
    for v in variables[len(mv):]:
        sv = ET.SubElement(mv, "ScalarVariable", name=v["name"], valueReference=str(v["vr"]),
                           description=v["description"], causality="local", variability="continuous",
                           initial="calculated")
        ET.SubElement(sv, "Real", v["attrib"])
    md.remove(md.find("ModelStructure"))
    md.append(_fmi2_structure(md, variables))
    return md


# ----------------------------------------------------------------------------- FMI 3.0
def _fmi3_structure(model_id: str, variables: list[dict]) -> ET.Element:
    """ModelStructure by value reference: Output, ContinuousStateDerivative, InitialUnknown;
    the independent variable ``time`` (value reference len(variables)) is a known too."""
    unknowns = structure.unknowns(model_id, truth=_carries_field(variables))
    vr = {v["name"]: v["vr"] for v in variables}
    states = {v["state"] for v in variables if "state" in v}
    knowns = {structure.TIME: len(variables)}
    continuous = {**knowns, **{v["name"]: v["vr"] for v in variables
                               if v["name"] in states or v["causality"] == "input"}}
    initial = {**knowns, **{v["name"]: v["vr"] for v in variables if v["causality"] in ("input", "parameter")}}
    el = ET.Element("ModelStructure")
    groups = [("Output", [v for v in variables if v["causality"] == "output"], continuous, "continuous"),
              ("ContinuousStateDerivative", [v for v in variables if "state" in v], continuous, "continuous"),
              ("InitialUnknown", [v for v in variables if v["causality"] == "output" or "state" in v], initial,
               "initial")]
    for tag, members, ref, which in groups:
        for v in members:
            deps = getattr(unknowns[v["name"]], which)
            ET.SubElement(el, tag, valueReference=str(vr[v["name"]]), **structure.dependency_attributes(deps, ref))
    return el


def _fmi3_description(root: ET.Element, variables: list[dict], guid: str, platforms: tuple[str, ...]) -> ET.Element:
    """The same model as FMI 3.0: the variables as Float64/Int32/Boolean, structure by value reference."""
    model_id = root.get("modelName")
    md = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": model_id, "instantiationToken": guid,
        "description": native_description(root, platforms), "author": root.get("author", ""),
        "version": root.get("version", ""), "license": root.get("license", ""),
        "generationTool": GENERATION_TOOL, "variableNamingConvention": "structured"})
    common = {**FMI3_CAPABILITIES, "modelIdentifier": model_id}
    ET.SubElement(md, "ModelExchange", {**common, "needsCompletedIntegratorStep": "false"})
    ET.SubElement(md, "CoSimulation", {**common, "canHandleVariableCommunicationStepSize": "true",
                                        "providesIntermediateUpdate": "false", "canReturnEarlyAfterIntermediateUpdate":
                                        "false", "hasEventMode": "false"})
    units = root.find("UnitDefinitions")
    if units is not None:
        md.append(ET.fromstring(ET.tostring(units)))
    types = root.find("TypeDefinitions")
    if types is not None:
        t3 = ET.SubElement(md, "TypeDefinitions")
        for st in types:
            ET.SubElement(t3, "Float64Type", {"name": st.get("name"), **st[0].attrib})
    de = root.find("DefaultExperiment")
    if de is not None:
        md.append(ET.fromstring(ET.tostring(de)))
    mv = ET.SubElement(md, "ModelVariables")
    time_vr = len(variables)
    ET.SubElement(mv, "Float64", name=structure.TIME, valueReference=str(time_vr), causality="independent",
                  variability="continuous", description="simulation time")
    vr_of = {v["name"]: v["vr"] for v in variables}
    for v in variables:
        attrib = {"name": v["name"], "valueReference": str(v["vr"]), "description": v["description"],
                  "causality": v["causality"], "variability": v["variability"]}
        if v["initial"]:
            attrib["initial"] = v["initial"]
        for key, value in v["attrib"].items():
            if key == "derivative":
                attrib["derivative"] = str(vr_of[v["state"]])
            elif key == "start" and v["type"] == "Boolean":
                attrib["start"] = value
            else:
                attrib[key] = value
        ET.SubElement(mv, _FMI3_TYPES[v["type"]], attrib)
    md.append(_fmi3_structure(model_id, variables))
    return md


def _build_description(model_id: str, sources: list[str]) -> bytes:
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    bc = ET.SubElement(root, "BuildConfiguration", modelIdentifier=model_id,
                       description="cc -shared -fPIC -O2 -I. *.c -lm (any C99 compiler)")
    sfs = ET.SubElement(bc, "SourceFileSet", language="C99")
    for name in sources:
        ET.SubElement(sfs, "SourceFile", name=name)
    ET.SubElement(bc, "Library", name="m", description="the C math library (Unix)")
    return _pretty(root)


# ----------------------------------------------------------------------------- compiling
def _code_flags(windows: bool) -> list[str]:
    return ["-O2", "-std=c99"] + ([] if windows else ["-fPIC", "-fvisibility=hidden"])


def _compile_objects(compiler: str, src: Path, sources: Sequence[str], out: Path, windows: bool) -> list[Path]:
    """``sources`` (in ``src``) compiled with ``-c`` into the folder ``out``; the object files."""
    out.mkdir()
    objects = []
    for name in sources:
        obj = out / f"{Path(name).stem}.o"
        proc = subprocess.run([compiler, *_code_flags(windows), f"-I{src}", "-c", str(src / name), "-o", str(obj)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise BuildError(f"{compiler} failed to compile {name}:\n{proc.stderr.strip()}")
        objects.append(obj)
    return objects


def _compile(compiler: str, src: Path, sources: list[str], out: Path, windows: bool = False,
             objects: Sequence[Path] = ()) -> None:
    """The shared library ``out`` from ``sources`` (in ``src``) and the compiled ``objects``."""
    flags = ["-shared", *_code_flags(windows), f"-I{src}", "-o", str(out)]
    flags += ["-static-libgcc"] if windows else ["-Wl,-Bsymbolic"]
    proc = subprocess.run([compiler, *flags, *(str(src / s) for s in sources), *map(str, objects), "-lm"],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"{compiler} failed to compile {out.name}:\n{proc.stderr.strip()}")


def _pretty(root: ET.Element) -> bytes:
    return minidom.parseString(ET.tostring(root, encoding="utf-8")).toprettyxml(indent="  ", encoding="UTF-8")


def capabilities(md: ET.Element) -> dict[str, dict[str, str]]:
    """Interface element -> its capability flags that are "true" (``modelIdentifier`` aside)."""
    return {el.tag: {k: v for k, v in el.attrib.items() if v == "true"}
            for el in md if el.tag in ("ModelExchange", "CoSimulation")}


def _documentation(md: ET.Element, rows_root: ET.Element, platforms: tuple[str, ...]) -> str:
    """documentation/index.html: what the model description says, in words (its texts, interfaces, flags)."""
    e = html.escape
    name, version = md.get("modelName"), md.get("fmiVersion")
    flags = capabilities(md)
    parts = [
        "<!DOCTYPE html>", '<html lang="en">', '<head><meta charset="utf-8">', f"<title>{e(name)}</title>",
        "<style>body{font-family:sans-serif;max-width:70em;margin:2em auto}table{border-collapse:collapse}"
        "td,th{border:1px solid #bbb;padding:2px 6px;text-align:left;vertical-align:top}</style></head><body>",
        f"<h1>{e(name)} (native, FMI {e(version)})</h1>", f"<p>{e(md.get('description', ''))}</p>",
        f"<p>FMI {e(version)} interfaces: {e(' and '.join(flags))}. Flags set to true: "
        + "; ".join(f"{e(tag)}: {e(', '.join(sorted(f)))}" for tag, f in flags.items())
        + ". The ModelStructure gives every output, state derivative and initial unknown its dependencies "
        "and their kinds; the directional derivatives are the generated Jacobians of the equations, with "
        "respect to the inputs and the continuous states. Binaries: " + e(", ".join(platforms))
        + " (<code>sources/</code>: <code>cc -shared -fPIC -O2 -I. *.c -lm</code>). The variables are those "
        "of the pythonfmu FMU of the same name.</p>",
        "<p>An invalid parameter makes exitInitializationMode return Error, with a logged message naming the "
        "parameter and the rule; a non-finite input discards the step with a message; the FMU state "
        "(get/set/serialise) restores everything.</p>",
        "<table><tr><th>Name</th><th>Causality</th><th>Variability</th><th>Start</th><th>Unit</th>"
        "<th>Description</th></tr>",
    ]
    for r in variable_rows(rows_root):
        parts.append("<tr>" + "".join(f"<td>{e(str(r[k]))}</td>" for k in
                                      ("name", "causality", "variability", "start", "unit", "description")) + "</tr>")
    parts += ["</table>", "</body></html>", ""]
    return "\n".join(parts)


def _pythonfmu_description(fmu: Path) -> tuple[ET.Element, bytes | None]:
    """The pythonfmu FMU's model description and, for a plant with a truth field, the native field file
    worked out from its ``resources/`` (:mod:`.field_file`)."""
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
        name = f"resources/{FIELD_FILE}"
        data = json.loads(z.read(name)) if name in z.namelist() else None
    if data is None:
        return root, None
    field, term = field_from_data(data["field"], f"{fmu.name}: {name}")
    return root, field_bytes(field, term)


def build_native_fmus(out_dir: str | Path = "build/fmus", pythonfmu_fmus: list[Path] | None = None,
                      fmi_versions: tuple[int, ...] = FMI_VERSIONS, config: Config | None = None,
                      platforms: Sequence[str] | None = None) -> list[Path]:
    """Build the native plant and controller FMUs into ``out_dir/native/fmi2`` and ``fmi3``.

    Parameters
    ----------
    out_dir
        The FMU folder (the pythonfmu FMUs' folder; the native ones go in its
        :data:`~asteroid_hover.fmu.NATIVE_SUBDIR`).
    pythonfmu_fmus
        The pythonfmu FMUs whose model descriptions define the interface (default:
        built now into a temporary folder with :func:`asteroid_hover.fmu.build.build_fmus`).
    fmi_versions
        Which FMI versions to build (2, 3).
    config
        Passed to :func:`~asteroid_hover.fmu.build.build_fmus` when the pythonfmu FMUs are built
        here: a truth ``[gravity]`` puts the field in the plant's ``resources/``.  The native plant
        carries the field of its pythonfmu plant (its ``resources/``, as the kernel arrays).
    platforms
        The binaries each FMU carries, from :data:`PLATFORMS` (FMI 2.0 names; FMI 3.0 calls them
        ``x86_64-linux``, ``x86_64-windows``): ``linux64`` compiled with ``cc``, ``win64`` with
        ``x86_64-w64-mingw32-gcc``.  Default: ``linux64``, and ``win64`` when that cross compiler
        is on the PATH.

    Returns
    -------
    list of Path
        The FMUs, plant then controller for each version.

    Raises
    ------
    ValueError
        When ``platforms`` is empty or names a platform not in :data:`PLATFORMS`.
    BuildError
        When a compiler a platform needs is missing, or a compiler fails.
    """
    compilers = _compilers(platforms)
    with tempfile.TemporaryDirectory(prefix="asteroid_hover_native_") as tmp:
        tmp = Path(tmp)
        if pythonfmu_fmus is None:
            from .build import build_fmus

            pythonfmu_fmus = build_fmus(tmp / "pythonfmu", config=config)
        built: list[Path] = []
        for version in fmi_versions:
            for fmu in pythonfmu_fmus:
                root, field = _pythonfmu_description(Path(fmu))
                built.append(_build_one(root, version, Path(out_dir), tmp, compilers, field))
    return built


def _compilers(platforms: Sequence[str] | None) -> dict[str, str]:
    """Platform (:data:`PLATFORMS`) -> its compiler, for ``platforms`` (default: linux64, and win64 when
    :func:`cross_compiler` finds mingw-w64); checked and found on the PATH."""
    if platforms is None:
        platforms = PLATFORMS if cross_compiler() else PLATFORMS[:1]
    check_selection("platforms", platforms, PLATFORMS)
    compilers = {}
    for platform in PLATFORMS:
        if platform in platforms:
            compiler = "cc" if platform == "linux64" else MINGW
            if shutil.which(compiler) is None:
                raise BuildError(f"the native FMUs' {platform} binaries need `{compiler}`: it is not on the PATH")
            compilers[platform] = compiler
    return compilers


#: The compiled SHARED_SOURCES of this process: (compiler, the sources' digest) -> the object files in the
#: cache (:func:`_shared_objects`; a process that builds several FMU sets looks them up once).
_SHARED: dict[tuple[str, str], list[Path]] = {}
#: The lock file, in the cache folder, of the builds of the shared objects.
SHARED_LOCK = "native-objects.lock"


@contextmanager
def _cache_lock(folder: Path) -> Iterator[None]:
    """Hold the exclusive lock of the shared objects' builds in ``folder`` (``flock``, waiting for a
    holder; the system releases it when its holder exits, however).  Not POSIX: no lock."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: the rename into place still keeps a set whole
        yield
        return
    with open(folder / SHARED_LOCK, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _shared_objects(compiler: str, src: Path, windows: bool) -> list[Path]:
    """The objects of :data:`SHARED_SOURCES` (in ``src``) for ``compiler``: from the cache, or compiled into it.

    The cache is the compiled engine's (:func:`~asteroid_hover.compiled.build.cache_dir`): one folder
    ``native-objects-<key>`` per content of the shared sources and :data:`C_HEADERS`, compiler (its path and
    ``--version``) and flags, so that a changed source or another compiler compiles anew and never links a
    stale object.  A set is compiled into a temporary folder beside it and renamed into place, under the
    cache's lock (:data:`SHARED_LOCK`): processes building at once (the test suite's workers, two
    ``build-fmus``) compile it once and never link a half-written set.  Each use touches the folder; a build
    removes the sets unused for :data:`~asteroid_hover.compiled.build.PRUNE_DAYS` days.
    """
    h = hashlib.sha256()
    for name in (*SHARED_SOURCES, *C_HEADERS):
        h.update(name.encode() + b"\0" + (src / name).read_bytes())
    key = (compiler, h.hexdigest())
    if key not in _SHARED:
        h.update(compiler_identity([shutil.which(compiler) or compiler]))
        h.update("\0".join(_code_flags(windows)).encode())
        folder = cache_dir() / f"native-objects-{h.hexdigest()[:24]}"
        folder.parent.mkdir(parents=True, exist_ok=True)
        with _cache_lock(folder.parent):
            if not folder.is_dir():
                tmp = Path(tempfile.mkdtemp(prefix=f"{folder.name}.", suffix=".tmp", dir=folder.parent))
                try:
                    _compile_objects(compiler, src, SHARED_SOURCES, tmp / "objects", windows)
                    os.replace(tmp, folder)
                finally:
                    shutil.rmtree(tmp, ignore_errors=True)
                prune(folder, "native-objects-*")
            os.utime(folder)  # its last use, for the pruning of other sets
        _SHARED[key] = [folder / "objects" / f"{Path(name).stem}.o" for name in SHARED_SOURCES]
    return _SHARED[key]


def _build_one(root: ET.Element, version: int, out_dir: Path, tmp: Path, compilers: dict[str, str],
               field: bytes | None = None) -> Path:
    model_id = root.get("modelName")
    variables = _variables(root)
    guid = _guid(model_id, ET.tostring(root.find("ModelVariables")))
    src = tmp / f"src{version}_{model_id}"
    src.mkdir()
    glue = f"fmi{version}.c"
    names = [*C_SOURCES, glue]
    for name in (*names, *C_HEADERS):
        shutil.copy(C_DIR / name, src / name)
    for name in FMI_HEADERS[version]:
        shutil.copy(FMI_HEADER_DIR / name, src / name)
    (src / "ah_variables.h").write_text(_variables_header(model_id, guid, variables), encoding="utf-8")
    bins = {_PLATFORMS[version][p]: (compiler, ".so" if p == "linux64" else ".dll", p == "win64")
            for p, compiler in compilers.items()}
    platforms = tuple(bins)
    describe = _fmi2_description if version == 2 else _fmi3_description
    md = describe(root, variables, guid, platforms)
    for platform, (compiler, ext, windows) in bins.items():
        (tmp / platform).mkdir(exist_ok=True)
        own = [n for n in names if n not in SHARED_SOURCES]
        _compile(compiler, src, own, tmp / platform / f"{model_id}{version}{ext}", windows,
                 _shared_objects(compiler, src, windows))
    final = native_dir(out_dir, version) / f"{model_id}.fmu"
    final.parent.mkdir(parents=True, exist_ok=True)
    rows_root = _fmi2_description(root, variables, guid, platforms)
    with atomic_path(final) as path, zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", _pretty(md))
        for platform, (_, ext, _) in bins.items():
            z.write(tmp / platform / f"{model_id}{version}{ext}", f"binaries/{platform}/{model_id}{ext}")
        for f in sorted(src.iterdir()):
            z.write(f, f"sources/{f.name}")
        if version == 3:
            z.writestr("sources/buildDescription.xml", _build_description(model_id, names))
        if field is not None:
            z.writestr(f"resources/{NATIVE_FIELD_FILE}", field)
        z.writestr("documentation/index.html", _documentation(md, rows_root, platforms))
    return final
