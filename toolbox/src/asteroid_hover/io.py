"""Files the package reads and writes: shipped parameter files, atomic writes, JSON, tables.

Atomic output: a file is written whole or not at all.

Every result, figure, report, FMU and SSP archive the package writes goes through
:func:`atomic_path`: the content is written to a temporary file in the target's
folder, flushed to disk, given the usual permissions and renamed over the target
(``os.replace`` is atomic on POSIX).  An interrupted or failing write leaves the
previous file, or none, never a truncated one that looks complete.

One JSON converter (:func:`jsonable`) serves every JSON file and ``--json`` output:
numpy scalars and arrays become plain numbers and lists, non-finite floats become
``null`` (JSON has no NaN or infinity).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from contextlib import contextmanager
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator, Mapping

import numpy as np

if TYPE_CHECKING:
    import pandas

__all__ = ["MODELS_DIR", "PAPER_CONFIG", "PRESET_DIR", "SHIPPED_CONFIGS", "config_path", "atomic_path", "atomic_write_bytes",
           "atomic_write_text", "jsonable", "json_text", "write_json", "write_table"]

#: The project's ``models/`` folder, installed with the package (a wheel carries it).
MODELS_DIR = Path(str(resources.files("asteroid_hover.models")))
#: The paper's case (Wang & Xu, section 6).
PAPER_CONFIG = MODELS_DIR / "paper.toml"
#: The asteroid presets (Eros, Itokawa, Bennu, Kleopatra).
PRESET_DIR = MODELS_DIR / "asteroids"
#: The names :func:`config_path` resolves to shipped files (the CLI's ``--config paper``).
SHIPPED_CONFIGS = tuple(p.stem for folder in (MODELS_DIR, PRESET_DIR) for p in sorted(folder.glob("*.toml")))


def config_path(name: str | Path) -> Path:
    """A parameter file given by path, or a shipped one by name.

    ``paper`` is the paper's case (:data:`PAPER_CONFIG`), ``eros``, ``itokawa``,
    ``bennu``, ``kleopatra`` the asteroid presets (:data:`PRESET_DIR`): the files
    installed with the package, so a command runs from any folder.  An existing
    file of that name wins; anything else is returned as a path (reading it then
    reports a missing file).

    Examples
    --------
    >>> config_path("paper") == PAPER_CONFIG
    True
    >>> config_path("eros").name
    'eros.toml'
    """
    path = Path(name)
    if path.exists() or path.parent != Path(".") or path.suffix not in ("", ".toml"):
        return path
    for folder in (MODELS_DIR, PRESET_DIR):
        shipped = folder / f"{path.stem}.toml"
        if shipped.is_file():
            return shipped
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Context manager yielding a temporary path to write; it replaces ``path`` on success.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "out.txt"
    >>> with atomic_path(target) as tmp:
    ...     _ = tmp.write_text("whole")
    >>> target.read_text()
    'whole'
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; give the file the usual mode
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def jsonable(obj: Any) -> Any:
    """Plain JSON types; non-finite floats become None (JSON has no NaN).

    >>> jsonable({"a": np.float64(1.5), "b": np.array([1.0, np.inf]), "c": np.bool_(True)})
    {'a': 1.5, 'b': [1.0, None], 'c': True}
    """
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):  # plain finite floats as they are (the long series of a study's records)
        return [v if type(v) is float and math.isfinite(v) else jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [jsonable(v) for v in obj.tolist()]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return x if math.isfinite(x) else None
    return obj


def json_text(obj: Any, indent: int | None = 2) -> str:
    """``obj`` as JSON text (through :func:`jsonable`), ending in a newline."""
    return json.dumps(jsonable(obj), indent=indent, allow_nan=False) + "\n"


def write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as JSON (through :func:`jsonable`) at ``path``, atomically."""
    return atomic_write_text(path, json_text(obj))


def write_table(path: str | Path, table: "pandas.DataFrame") -> Path:
    """Write ``table`` as CSV at ``path`` and as Parquet next to it, each atomically.

    Parquet (``path`` with suffix ``.parquet``) keeps the column types (booleans,
    NaN, integers) for pandas, Dask, Arrow or Spark readers; the CSV is for people
    and spreadsheets.  Returns the CSV path.
    """
    with atomic_path(Path(path).with_suffix(".parquet")) as tmp:
        table.to_parquet(tmp, index=False)
    return atomic_write_text(path, table.to_csv(index=False, lineterminator="\n"))
