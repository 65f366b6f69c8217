"""Build the plant and controller FMUs (FMI 2.0 co-simulation, pythonfmu 0.7.0).

:func:`build_fmus` is a thin wrapper over pythonfmu's builder
(:meth:`pythonfmu.builder.FmuBuilder.build_FMU`) followed by a post-processing
pass over ``modelDescription.xml`` that pythonfmu cannot do itself:

* ``UnitDefinitions`` and ``TypeDefinitions`` (pythonfmu's ``Real`` has no unit);
  each variable names its type with ``declaredType`` in the slave source
  (``fmu_src/*.py``), the types and units are defined once, in the core (the slaves use them
  inside the bundle): :data:`~asteroid_hover.core.fmu_types.TYPES`,
  :data:`~asteroid_hover.core.fmu_types.UNITS`;
* a complete ``ModelStructure`` (:mod:`.structure`, from the dependency data generated with
  the native FMUs' C: the slaves run the same functions): ``Outputs`` with their direct
  dependencies on inputs and their kinds (the plant has none, the controller is direct
  feedthrough) and the ``InitialUnknowns`` (every output: ``initial="calculated"``) with
  their true dependencies (the plant's on its parameters, not on T and F; the
  controller's on its inputs and parameters), which pythonfmu 0.7.0 omits and ``fmpy
  validate`` requires.  Without them FMI 2.0 means "depends on every known", and an
  importer that builds an initialisation graph (OMSimulator) sees an algebraic loop
  between the two FMUs;
* a ``DefaultExperiment`` (the paper's full-control case: 0 to 2e5 s, step 1 s);
* ``documentation/index.html`` generated from the final variable list.

Run-time self-containment
-------------------------
Each FMU carries a copy of this package in ``resources/`` under a *unique*
name, ``asteroid_hover_<hash>`` (hash of the bundled sources), and its slave
module is named ``<slave>_<hash>``.  pythonfmu caches modules by name across
all FMUs of a process (pythonfmu issue 228), so a bundle named plainly
``asteroid_hover`` would silently resolve to whatever ``asteroid_hover`` the
host (or the first FMU) imported first.  With content-hashed names

* the bundled code always runs, never the host's copy (the host's own
  ``asteroid_hover`` and ``sys.modules`` are left untouched, which matters for
  the co-simulation master that imports the package and loads the FMUs in one
  process);
* the plant and the controller of one build share one copy (same hash: same
  code, so they are consistent by construction);
* FMUs from different builds never see each other's code.

Intra-package imports are relative; absolute ``asteroid_hover`` imports in the
bundled sources are rewritten to the unique name at build time.

The FMU's native library (pythonfmu's ``libpythonfmu-export.so``) does not link
libpython: Python hosts (fmpy, libcosimpy) need numpy and scipy, native hosts also
the settings :func:`~asteroid_hover.fmu.host.fmu_env` prints; the model description's
``description`` and ``documentation/index.html`` say so (:mod:`asteroid_hover.fmu.host`).
"""

from __future__ import annotations

import hashlib
from importlib import resources
import html
import json
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import Any, Iterable, Sequence
from xml.dom import minidom
from xml.etree import ElementTree as ET

from .. import core as _core
from ..core.fmu_parameters import body_values, environment_values
from ..core.fmu_types import TYPES, UNITS
from ..core.gravity.build import field_of
from ..core.gravity.serial import FIELD_FILE, field_data
from ..core.params import Config, Design
from ..core.setup import Setup
from ..io import atomic_path, atomic_write_bytes
from . import check_selection, structure
from .host import fmu_env, runtime_requirements

__all__ = [
    "UNITS", "TYPES", "SLAVES", "BuildError",
    "build_fmus", "field_resource", "postprocess_model_description", "variable_rows", "variable_table_markdown", "capability_table_markdown",
    "write_variable_docs", "write_capability_docs", "fmu_env", "find_fmu_src",
]

#: The package every FMU bundles (numpy and scipy are all it needs), and the name
#: prefix of its bundled copy.
CORE_DIR = Path(_core.__file__).resolve().parent
BUNDLE_PREFIX = "asteroid_hover_core"

#: FMU model identifier -> slave source file in ``fmu_src/``.
SLAVES = {
    "AsteroidSpacecraft": "asteroid_spacecraft.py",
    "HoveringController": "hovering_controller.py",
}

#: The slaves' shared base in ``fmu_src/``, bundled beside the core modules.
SLAVE_BASE = "slave_base.py"

#: Where ``fmu_src/`` is installed (pyproject.toml maps it into the package).
SLAVE_PACKAGE = "asteroid_hover.fmu.slaves"

#: Marker line in each slave source, replaced by the bundled package name.
_BUNDLE_MARKER = "_BUNDLED_PACKAGE = None"
#: Marker line in the plant's source, replaced by the model of the truth field it carries.
_FIELD_MARKER = "_FIELD_MODEL = None"
#: Marker line in the plant's source, replaced by the build config's forces' parameter values.
_ENVIRONMENT_MARKER = "_ENVIRONMENT = None"
#: The plant's model identifier.
PLANT = "AsteroidSpacecraft"

#: The paper's full-control case (eqs 62-72): 2e5 s at a 1 s communication step.
DEFAULT_EXPERIMENT = {"startTime": "0", "stopTime": "200000", "stepSize": "1"}

_FMI2_ORDER = ("ModelExchange", "CoSimulation", "UnitDefinitions", "TypeDefinitions",
               "LogCategories", "DefaultExperiment", "VendorAnnotations", "ModelVariables",
               "ModelStructure")


class BuildError(RuntimeError):
    """The FMUs could not be built (missing sources, builder failure, incomplete metadata)."""


# ----------------------------------------------------------------------------- sources
def find_fmu_src() -> Path:
    """The slave sources: the project's ``fmu_src/``, installed as
    :mod:`asteroid_hover.fmu.slaves` (a source checkout and a wheel alike)."""
    src = Path(resources.files(SLAVE_PACKAGE))  # type: ignore[arg-type]
    missing = [f for f in (*SLAVES.values(), SLAVE_BASE) if not (src / f).is_file()]
    if missing:
        raise BuildError(f"{src}: the slave sources {', '.join(missing)} are missing from the installation")
    return src


def _digest(*parts: str) -> str:
    h = hashlib.sha256()
    for part in parts:
        h.update(part.encode("utf-8"))
        h.update(b"\0")
    return h.hexdigest()[:12]


def _bundle_sources(src_dir: Path) -> dict[str, str]:
    """Relative path -> source text of the bundle: the whole :mod:`asteroid_hover.core`
    package (with its subpackage ``gravity``) plus the slaves' shared base ``fmu_src/slave_base.py``."""
    files = {p.relative_to(CORE_DIR).as_posix(): p.read_text(encoding="utf-8")
             for p in sorted(CORE_DIR.rglob("*.py"))}
    base = src_dir / SLAVE_BASE
    if not base.is_file():
        raise BuildError(f"{src_dir}: {SLAVE_BASE} (the slaves' shared base) is missing")
    files[SLAVE_BASE] = base.read_text(encoding="utf-8")
    return files


def _stage(src_dir: Path, stage: Path, field_model: str | None = None,
           environment: dict[str, Any] | None = None) -> dict[str, Path]:
    """Write the renamed bundle and slave copies into ``stage``; model id -> staged slave.  The plant's
    ``_FIELD_MODEL`` is set to ``field_model`` (the truth field it carries, None for degree2), its
    ``_ENVIRONMENT`` to ``environment`` (the forces' parameter values, :func:`.environment_values`)."""
    import pythonfmu

    sources = _bundle_sources(src_dir)
    bundle_hash = _digest(pythonfmu.__version__, *(f"{k}\n{v}" for k, v in sources.items()))
    bundle = f"{BUNDLE_PREFIX}_{bundle_hash}"
    pkg = stage / bundle
    pkg.mkdir()
    for name, text in sources.items():
        (pkg / name).parent.mkdir(parents=True, exist_ok=True)
        (pkg / name).write_text(text, encoding="utf-8")
    staged = {}
    for model_id, filename in SLAVES.items():
        text = (src_dir / filename).read_text(encoding="utf-8")
        if text.count(_BUNDLE_MARKER) != 1:
            raise BuildError(f"{filename}: needs exactly one line '{_BUNDLE_MARKER}'")
        text = text.replace(_BUNDLE_MARKER, f"_BUNDLED_PACKAGE = {bundle!r}")
        if model_id == PLANT and field_model is not None:
            if text.count(_FIELD_MARKER) != 1:
                raise BuildError(f"{filename}: needs exactly one line '{_FIELD_MARKER}'")
            text = text.replace(_FIELD_MARKER, f"_FIELD_MODEL = {field_model!r}")
        if model_id == PLANT and environment is not None:
            if text.count(_ENVIRONMENT_MARKER) != 1:
                raise BuildError(f"{filename}: needs exactly one line '{_ENVIRONMENT_MARKER}'")
            text = text.replace(_ENVIRONMENT_MARKER, f"_ENVIRONMENT = {environment!r}")
        stem = f"{Path(filename).stem}_{_digest(bundle, text)}"
        staged[model_id] = stage / f"{stem}.py"
        staged[model_id].write_text(text, encoding="utf-8")
    return staged


_BUILDER_SCRIPT = r"""
import sys
from pythonfmu.builder import FmuBuilder
script, dest, *files = sys.argv[1:]
FmuBuilder.build_FMU(script, dest=dest, project_files=files,
                     canGetAndSetFMUstate=True, canSerializeFMUstate=True)
"""


def _run_builder(script: Path, dest: Path, files: list[Path]) -> None:
    """pythonfmu's builder in a child process: it imports the slave (and the bundle)
    and edits sys.path, which must not leak into the caller's process.  ``files`` go to
    the FMU's ``resources/`` (the bundle, the plant's field file)."""
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    proc = subprocess.run([sys.executable, "-c", _BUILDER_SCRIPT, str(script), str(dest), *map(str, files)],
                          cwd=script.parent, env=env, capture_output=True, text=True)
    if proc.returncode != 0 or not dest.is_file():
        raise BuildError(f"pythonfmu failed to build {script.name}:\n{proc.stderr.strip()}")


# ----------------------------------------------------------------------------- XML
def _fmt(x: float) -> str:
    return repr(float(x))  # shortest string that round-trips exactly


def postprocess_model_description(xml_bytes: bytes) -> ET.Element:
    """Add units, types, a complete ModelStructure and a DefaultExperiment.

    Raises :class:`BuildError` when a variable lacks a description, a Real lacks a
    ``declaredType`` known to :data:`TYPES`, or the model is not one of :data:`SLAVES`
    (the ModelStructure is theirs).
    """
    root = ET.fromstring(xml_bytes)
    variables = root.find("ModelVariables")
    if variables is None:
        raise BuildError("modelDescription.xml has no ModelVariables")
    svs = list(variables)
    used_types = _checked_types(svs)
    for tag in ("UnitDefinitions", "TypeDefinitions", "ModelStructure"):
        for node in root.findall(tag):
            root.remove(node)
    units_el, types_el = _unit_and_type_definitions(used_types)
    if root.get("modelName") not in SLAVES:
        raise BuildError(f"{root.get('modelName')}: not one of the slaves {tuple(SLAVES)}: no ModelStructure for it")
    model_structure = _model_structure(svs, root.get("modelName"))
    if root.find("DefaultExperiment") is None:
        root.append(ET.Element("DefaultExperiment", DEFAULT_EXPERIMENT))
    # Nothing in the FMU can print before its binary loads: the requirements go where a user looks.
    root.set("description", f"{root.get('description', '').rstrip()} {runtime_requirements('pythonfmu')}".strip())

    # Reassemble the children in the order of the FMI 2.0 schema.
    children = {c.tag: c for c in list(root)}
    children.update(UnitDefinitions=units_el, TypeDefinitions=types_el, ModelStructure=model_structure)
    for c in list(root):
        root.remove(c)
    for tag in _FMI2_ORDER:
        if tag in children:
            root.append(children[tag])
    return root


def _checked_types(svs: list[ET.Element]) -> list[str]:
    """The declared types in use, in the order of :data:`TYPES`; outputs get ``initial="calculated"``.

    Raises BuildError for a variable without a description or a Real without a known type.
    """
    used: set[str] = set()
    problems = []
    for sv in svs:
        name = sv.get("name")
        if not sv.get("description"):
            problems.append(f"{name}: no description")
        real = sv.find("Real")
        if real is not None:
            declared = real.get("declaredType")
            if declared not in TYPES:
                problems.append(f"{name}: declaredType {declared!r} is not one of TYPES")
            else:
                used.add(declared)
        if sv.get("causality") == "output" and sv.get("initial") is None:
            sv.set("initial", "calculated")
    if problems:
        raise BuildError("incomplete variable metadata:\n  " + "\n  ".join(problems))
    return [t for t in TYPES if t in used]  # deterministic order: as in TYPES


def _unit_and_type_definitions(used_types: list[str]) -> tuple[ET.Element, ET.Element]:
    """``UnitDefinitions`` and ``TypeDefinitions``: only those in use, in the order of UNITS and TYPES."""
    units_el = ET.Element("UnitDefinitions")
    used_units = {TYPES[t]["unit"] for t in used_types}
    for unit in (u for u in UNITS if u in used_units):
        exps, factor, displays = UNITS[unit]
        u = ET.SubElement(units_el, "Unit", name=unit)
        base = ET.SubElement(u, "BaseUnit", {k: str(v) for k, v in exps.items()})
        if factor != 1.0:
            base.set("factor", _fmt(factor))
        for dname, dfactor in displays.items():
            ET.SubElement(u, "DisplayUnit", name=dname, factor=_fmt(dfactor))
    types_el = ET.Element("TypeDefinitions")
    for t in used_types:
        st = ET.SubElement(types_el, "SimpleType", name=t)
        ET.SubElement(st, "Real", TYPES[t])
    return units_el, types_el


def _model_structure(svs: list[ET.Element], model_id: str) -> ET.Element:
    """``ModelStructure``: the outputs with their dependencies on the inputs (the FMU has no
    continuous states to declare), and the initial unknowns (every output is
    initial="calculated") with theirs on the inputs and parameters (:mod:`.structure`)."""
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}
    inputs = {sv.get("name"): index[sv.get("name")] for sv in svs if sv.get("causality") == "input"}
    # FMI 2.0 knowns of the initial unknowns: inputs and initial="exact" variables
    # (every parameter: fixed and tunable parameters are initial="exact").
    knowns = {sv.get("name"): index[sv.get("name")] for sv in svs if sv.get("causality") in ("input", "parameter")}
    truth = any(sv.get("name") == "gravity_model" and sv[0].get("start", "0") != "0" for sv in svs)
    unknowns = structure.unknowns(model_id, truth=truth)
    outputs = [sv.get("name") for sv in svs if sv.get("causality") == "output"]
    el = ET.Element("ModelStructure")
    outputs_el = ET.SubElement(el, "Outputs")
    initial_el = ET.SubElement(el, "InitialUnknowns")
    for name in outputs:
        ET.SubElement(outputs_el, "Unknown", index=str(index[name]),
                      **structure.dependency_attributes(unknowns[name].continuous, inputs))
        ET.SubElement(initial_el, "Unknown", index=str(index[name]),
                      **structure.dependency_attributes(unknowns[name].initial, knowns))
    return el


def _xml_bytes(root: ET.Element) -> bytes:
    for el in root.iter():  # drop pythonfmu's pretty-printing whitespace before re-indenting
        if el.text is not None and not el.text.strip():
            el.text = None
        if el.tail is not None and not el.tail.strip():
            el.tail = None
    raw = ET.tostring(root, encoding="utf-8")
    return minidom.parseString(raw).toprettyxml(indent="  ", encoding="UTF-8")


# ----------------------------------------------------------------------------- documentation
_CAUSALITY_ORDER = ("parameter", "calculatedParameter", "input", "output", "local", "independent")


def variable_rows(root: ET.Element) -> list[dict[str, str]]:
    """A model description's variables as the documentation tables show them, parameters first.

    One row per ``ScalarVariable`` of ``root`` (a ``fmiModelDescription``): name, type, causality,
    variability, start, unit (the variable's or its declared type's), min, max, description and value
    reference; sorted by causality (parameters, inputs, outputs, locals), stable within each.
    """
    types = {st.get("name"): st[0] for st in root.iter("SimpleType")}
    rows = []
    for sv in root.find("ModelVariables"):
        value = sv[0]
        declared = value.get("declaredType")
        t = types.get(declared)
        unit = value.get("unit") or (t.get("unit") if t is not None else None) or ""
        rows.append({
            "name": sv.get("name"), "type": value.tag, "causality": sv.get("causality", "local"),
            "variability": sv.get("variability", "continuous"), "start": value.get("start", ""),
            "unit": unit, "min": value.get("min", ""), "max": value.get("max", ""),
            "description": sv.get("description", ""), "vr": sv.get("valueReference"),
        })
    rows.sort(key=lambda r: _CAUSALITY_ORDER.index(r["causality"]))
    return rows


def _documentation_html(root: ET.Element) -> str:
    rows = variable_rows(root)
    name = root.get("modelName")
    e = html.escape
    parts = [
        "<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
        f"<title>{e(name)}</title>",
        "<style>body{font-family:sans-serif;max-width:70em;margin:2em auto}"
        "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:2px 6px;"
        "text-align:left;vertical-align:top}th{background:#eee}code{white-space:nowrap}</style>",
        "</head>", "<body>", f"<h1>{e(name)}</h1>",
        f"<p>{e(root.get('description', ''))}</p>",
        "<p>FMI 2.0 co-simulation FMU built with "
        f"{e(root.get('generationTool', 'pythonfmu'))} on {e(root.get('generationDateAndTime', ''))}, "
        f"version {e(root.get('version', ''))}.</p>",
        "<h2>Running it: what the host needs</h2>",
        "<p>The FMU runs Python code through pythonfmu 0.7.0: it needs a Python 3 interpreter with "
        "<code>numpy</code> and <code>scipy</code> (nothing else: the model code is bundled in "
        "<code>resources/</code>).</p>",
        "<ul>",
        "<li><b>Python importers</b> (fmpy, libcosimpy, any importer running in a Python process): "
        "the importing Python needs numpy and scipy. Without scipy, libcosimpy reports only "
        "<code>Unable to create execution from path</code>; the FMU prints the missing module's name "
        "on stderr.</li>",
        "<li><b>Native importers</b> (fmusim, FMI Library, OMSimulator, commercial tools): the native "
        "library does not link libpython. Start the importer with "
        "<code>LD_PRELOAD=/path/to/libpython3.x.so</code> (a shared libpython), "
        "<code>PYTHONPATH</code> naming a site-packages folder with numpy and scipy for that Python "
        "version and <code>PYTHONHOME</code> naming that Python's prefix (its standard library: "
        "OMSimulator's command line needs it). Without them loading fails with messages that never name them: "
        "<code>undefined symbol: _Py_NoneStruct</code>, a bind error, or a segmentation fault "
        "without a message. <code>asteroid-hover fmu-env</code> prints the settings for a machine, "
        "<code>asteroid-hover doctor</code> checks a setup and says what is missing.</li>",
        "</ul>",
        "<p>Known hazards of pythonfmu 0.7.0's wrapper, in native hosts above all: after "
        "<code>fmi2Fatal</code> (any Python exception; these slaves never raise once loaded) it keeps "
        "freed pointers, so <code>fmi2FreeInstance</code> frees twice; <code>fmi2FreeFMUstate</code> "
        "does not clear the state pointer, so freeing a state twice or restoring a freed state "
        "crashes; the interpreter's finalisation at process exit can touch freed memory. Call "
        "<code>fmi2FreeInstance</code> once per instance and free each FMU state once. For native "
        "hosts prefer the project's native C FMUs where available.</p>",
        "<p>pythonfmu forwards log messages only when the FMU is instantiated with "
        "<code>loggingOn = true</code>; invalid parameters and non-finite inputs are reported with "
        "status Error in the log and the next <code>fmi2DoStep</code> returns "
        "<code>fmi2Discard</code>.</p>",
    ]
    de = root.find("DefaultExperiment")
    if de is not None:
        parts.append("<p>Default experiment: " + ", ".join(f"{k} = {e(v)}" for k, v in de.attrib.items())
                     + ".</p>")
    current = None
    for r in rows:
        if r["causality"] != current:
            if current is not None:
                parts.append("</table>")
            current = r["causality"]
            parts.append(f"<h2>{e(current.capitalize())}s</h2>")
            parts.append("<table><tr><th>Name</th><th>Type</th><th>Variability</th><th>Start</th>"
                         "<th>Unit</th><th>Min</th><th>Max</th><th>Description</th></tr>")
        parts.append("<tr>" + "".join(
            f"<td>{'<code>' + e(r[k]) + '</code>' if k == 'name' else e(r[k])}</td>"
            for k in ("name", "type", "variability", "start", "unit", "min", "max", "description")
        ) + "</tr>")
    if current is not None:
        parts.append("</table>")
    parts += ["</body>", "</html>", ""]
    return "\n".join(parts)


def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def variable_table_markdown(fmu_path: str | Path) -> str:
    """A markdown table of the FMU's variables, read from its model description (fmpy)."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu_path))
    variables = sorted(md.modelVariables, key=lambda v: _CAUSALITY_ORDER.index(v.causality))
    lines = [
        "| Name | Causality | Variability | Type | Start | Unit | Min | Max | Description |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for v in variables:
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None) or ""
        lo = v.min if v.min is not None else (v.declaredType.min if v.declaredType is not None else None)
        hi = v.max if v.max is not None else (v.declaredType.max if v.declaredType is not None else None)
        cells = [f"`{v.name}`", v.causality, v.variability, v.type,
                 "" if v.start is None else v.start, unit,
                 "" if lo is None else lo, "" if hi is None else hi, v.description or ""]
        lines.append("| " + " | ".join(_md_cell(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"


def capability_table_markdown(fmus: Iterable[str | Path]) -> str:
    """A markdown table of what each FMU declares: kind, FMI version, interfaces and the
    capability flags set to true, read from its model description."""
    lines = ["| FMU | Kind | FMI | Interface | Flags set to true |", "|---|---|---|---|---|"]
    for fmu in map(Path, fmus):
        with zipfile.ZipFile(fmu) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
        kind = "native" if (root.get("generationTool") or "").startswith("asteroid-hover native") else "pythonfmu"
        where = f"native/{fmu.parent.name}/{fmu.name}" if kind == "native" else fmu.name  # under build/fmus
        for el in root:
            if el.tag in ("ModelExchange", "CoSimulation"):
                flags = ", ".join(f"`{k}`" for k, v in el.attrib.items() if v == "true")
                lines.append(f"| `{where}` | {kind} | {root.get('fmiVersion')} | {el.tag} | {flags} |")
    return "\n".join(lines) + "\n"


_TABLE_BEGIN = "<!-- BEGIN GENERATED VARIABLE TABLE {name} (asteroid_hover.fmu.build.write_variable_docs) -->"
_TABLE_END = "<!-- END GENERATED VARIABLE TABLE {name} -->"
_CAPABILITIES_BEGIN = "<!-- BEGIN GENERATED CAPABILITY TABLE (asteroid_hover.fmu.build.write_capability_docs) -->"
_CAPABILITIES_END = "<!-- END GENERATED CAPABILITY TABLE -->"


def write_variable_docs(doc_path: str | Path, fmus: Iterable[str | Path]) -> Path:
    """Regenerate the variable tables between the markers in ``doc_path`` (docs/fmus.md).

    A missing marker pair is appended at the end.  The file is written atomically.
    """
    doc_path = Path(doc_path)
    text = doc_path.read_text(encoding="utf-8") if doc_path.exists() else ""
    for fmu in map(Path, fmus):
        name = fmu.stem
        begin, end = _TABLE_BEGIN.format(name=name), _TABLE_END.format(name=name)
        block = f"{begin}\n\n{variable_table_markdown(fmu)}\n{end}"
        if begin in text and end in text:
            head, rest = text.split(begin, 1)
            _, tail = rest.split(end, 1)
            text = head + block + tail
        else:
            text = text.rstrip("\n") + f"\n\n### {name}\n\n{block}\n"
    atomic_write_bytes(doc_path, text.encode("utf-8"))
    return doc_path


def write_capability_docs(doc_path: str | Path, fmus: Iterable[str | Path]) -> Path:
    """Regenerate the capability table between its markers in ``doc_path`` (docs/fmus.md), written
    atomically; raises BuildError when the markers are missing."""
    doc_path = Path(doc_path)
    text = doc_path.read_text(encoding="utf-8")
    if _CAPABILITIES_BEGIN not in text or _CAPABILITIES_END not in text:
        raise BuildError(f"{doc_path}: no capability table markers ({_CAPABILITIES_BEGIN})")
    head, rest = text.split(_CAPABILITIES_BEGIN, 1)
    _, tail = rest.split(_CAPABILITIES_END, 1)
    block = f"{_CAPABILITIES_BEGIN}\n\n{capability_table_markdown(fmus)}\n{_CAPABILITIES_END}"
    atomic_write_bytes(doc_path, (head + block + tail).encode("utf-8"))
    return doc_path


# ----------------------------------------------------------------------------- zip
def _rewrite_fmu(raw_fmu: Path, final: Path) -> None:
    """Copy the built FMU with the post-processed model description and the
    generated documentation into ``final`` (tmp file + os.replace)."""
    with zipfile.ZipFile(raw_fmu) as zin:
        root = postprocess_model_description(zin.read("modelDescription.xml"))
        with atomic_path(final) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
            zout.writestr("modelDescription.xml", _xml_bytes(root))
            for info in zin.infolist():
                if info.filename == "modelDescription.xml" or info.filename.startswith("documentation/"):
                    continue
                if "__pycache__" in info.filename:
                    continue
                zout.writestr(info, zin.read(info.filename), compress_type=zipfile.ZIP_DEFLATED)
            zout.writestr("documentation/index.html", _documentation_html(root))


def field_resource(config: Config) -> dict[str, Any] | None:
    """The plant's field file (:data:`~asteroid_hover.core.gravity.serial.FIELD_FILE`) for ``config``:
    its truth field's data, the reference z_e (the Python continuation's) and the body parameters,
    the FMU's defaults; None for degree2.

    Raises
    ------
    ParameterError
        A field that does not continue.
    """
    if not config.gravity.truth:
        return None
    body = body_values(config)
    setup = Setup.from_config(config.with_(design=Design()))  # the plant's own field and its z_e
    field = field_of(config.gravity, config.asteroid)
    return {"field": field_data(field, config.gravity.inertia), "body": body, "z_e": [float(x) for x in setup.z_e]}


def build_fmus(out_dir: str | Path = "build/fmus", *, src_dir: str | Path | None = None,
               config: Config | None = None, models: Sequence[str] | None = None) -> list[Path]:
    """Build ``AsteroidSpacecraft.fmu`` and ``HoveringController.fmu`` into ``out_dir``.

    Parameters
    ----------
    out_dir
        Destination directory (created).  Existing FMUs are replaced atomically.
    src_dir
        Directory with the slave sources (default: the project's ``fmu_src/``).
    config
        With a truth ``[gravity]``: the plant carries that field in ``resources/`` (and its
        continued z_e and body as the parameters' defaults, :func:`field_resource`); the plant's
        forces beyond gravity (``[sun]``, ``[srp]``, ``[tide]``, ``[shadow]``) default to the config's; the
        controller is the same either way (eq 7's model).
    models
        Which of :data:`SLAVES` to build (default: both).

    Returns
    -------
    list of Path
        The FMU files, plant first.

    Raises
    ------
    ValueError
        When ``models`` is empty or names a model not in :data:`SLAVES`.
    """
    if models is not None:
        check_selection("models", models, SLAVES)
    out_dir = Path(out_dir)
    src_dir = Path(src_dir) if src_dir is not None else find_fmu_src()
    resource = field_resource(config) if config is not None else None
    built = []
    with tempfile.TemporaryDirectory(prefix="asteroid_hover_fmu_") as tmp:
        stage = Path(tmp) / "stage"
        stage.mkdir()
        staged = _stage(src_dir, stage, resource["field"]["model"] if resource else None,
                        environment_values(config) if config is not None else None)
        bundle = next(p for p in stage.iterdir() if p.is_dir())
        field_file = stage / FIELD_FILE
        if resource is not None:
            atomic_write_bytes(field_file, json.dumps(resource).encode("utf-8"))
        for model_id, script in staged.items():
            if models is not None and model_id not in models:
                continue
            raw = Path(tmp) / "raw" / f"{model_id}.fmu"
            raw.parent.mkdir(exist_ok=True)
            files = [bundle] + ([field_file] if resource is not None and model_id == PLANT else [])
            _run_builder(script, raw, files)
            final = out_dir / f"{model_id}.fmu"
            _rewrite_fmu(raw, final)
            built.append(final)
    return built
