"""Batch execution of independent cases: local processes or Dask, resumable, one table.

A *study* is a list of cases (flat dicts of parameter overrides, JSON-able) and a
*chunk runner*: a top-level function ``runner(params_list, context) -> list of
result dicts`` (one per case, same order).  The same study runs on every backend:

``local`` (default)
    ``concurrent.futures.ProcessPoolExecutor`` with one process per core.
``dask``
    Dask distributed: ``scheduler="tcp://host:port"`` connects to a running
    cluster; ``scheduler=None`` starts a ``LocalCluster`` (one single-threaded
    worker process per core, or ``workers``).
``serial``
    In this process (debugging, tiny studies).

Robustness
----------
* **Case ids** are a stable hash of the overrides (:func:`case_id`), so a case is
  the same case in every run, on every backend, whatever the grid around it.
* **Per-case storage**: every result is appended as one JSON line to
  ``<out>/results.jsonl`` and ``fsync``'ed as soon as it arrives (a chunk's records arrive
  together and share one fsync; a single writer: the process that runs the study).  An
  interrupted study (Ctrl-C, a crash, a lost cluster) is resumed by running it again:
  finished cases are read back and skipped.
  A torn last line (killed while writing) is dropped.  Every record read back is checked
  (its structure, its case id, the types of its result fields against the other records'):
  a bad one, or a corrupt line, is moved once to ``<out>/results.quarantine.jsonl``,
  reported once (``on_notice``) and its case computed again.  When a study starts,
  the previous table, summary and figures in ``<out>`` are removed (:data:`STUDY_OUTPUTS`), so
  they never sit beside other results.  Pool workers ignore Ctrl-C (the parent stops them)
  and exit when the parent dies.  ``<out>/study.json`` holds the
  study's fingerprint (name + context); resuming into a folder of a different study
  is refused.
* **Storage**: the output folder is checked up front (:func:`~asteroid_hover.io.output_problem`)
  and locked while the study runs (:func:`~asteroid_hover.io.folder_lock`: a second run into it
  is refused, naming the holder).  A record that cannot be written (disk full) stops the
  study with :class:`~asteroid_hover.io.StorageError` naming the file, the reason and the
  records kept: the batch's lines are cut back, so every record on disk is whole, and it is
  never mistaken for a failed case.
* **Failures**: the runner catches an exception of one case and returns it as a
  record with ``status = "error"`` and the message; the study goes on.  A chunk that
  fails as a whole (the runner itself raised, a worker died more often than Dask
  allows, a broken process pool) is resubmitted up to ``max_resubmits`` times, then
  its cases are recorded as errors.
* **Exactly once**: a case is recorded at most once (by case id); a case whose worker
  died is re-run elsewhere (Dask reschedules the tasks of a lost worker) and its
  result, when it arrives, is the only record.

The table (:class:`StudyRun.table`) has one row per case, in the study's case order
(not the arrival order, so every backend gives the same table), the override
parameters as the first columns, then the result fields, then ``status``, ``error``,
``case_id``.

Examples
--------
>>> study = Study("squares", echo_chunk, [{"x": 1.0}, {"x": 2.0}])
>>> run = run_study(study, None, backend="serial", progress=False)
>>> run.table[["x", "y", "status"]].values.tolist()
[[1.0, 1.0, 'ok'], [2.0, 4.0, 'ok']]
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import socket
import time as _time
import traceback
import warnings
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..core.params import ParameterError
from ..coupling import progress_bar
from ..io import FolderBusy, StorageError, atomic_write_bytes, atomic_write_text, folder_lock, jsonable, output_problem

__all__ = ["STUDIES_EXTRA", "require_studies_extra", "StudySpecError", "StudyWarning", "Study", "StudyRun", "case_id",
           "run_study", "per_case", "echo_chunk", "BACKENDS", "MAX_CASES", "load_records", "clear_outputs",
           "STUDY_OUTPUTS", "RESULTS_FILE", "QUARANTINE_FILE"]

BACKENDS = ("local", "dask", "serial")
#: The most cases a study may have (its store then holds about 1 GB): checked by the studies
#: before they list their cases.
MAX_CASES = 1_000_000
RESULTS_FILE = "results.jsonl"
#: Where the bad records of results.jsonl are moved (one JSON line each: line, reason, text).
QUARANTINE_FILE = "results.quarantine.jsonl"
MANIFEST_FILE = "study.json"


class StudySpecError(ParameterError):
    """An invalid study specification (raised before any case runs)."""


# --------------------------------------------------------------------------- helpers
def _canonical(obj: Any) -> str:
    return json.dumps(jsonable(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)


def case_id(params: Mapping[str, Any]) -> str:
    """Stable id of a case: the first 16 hex digits of SHA-1 of its canonical JSON overrides.

    >>> case_id({"sigma_x": 0.3, "sigma_y": -0.4}) == case_id({"sigma_y": -0.4, "sigma_x": 0.3})
    True
    """
    return hashlib.sha1(_canonical(params).encode()).hexdigest()[:16]


def per_case(fn: Callable[[dict, dict], dict], params_list: Sequence[dict], context: dict) -> list[dict]:
    """Run ``fn(params, context)`` for each case, catching each case's exception as an error record."""
    out = []
    for params in params_list:
        t0 = _time.perf_counter()
        try:
            result = fn(params, context)
            rec = {"status": "ok", "error": "", "result": result}
        except Exception as exc:  # noqa: BLE001 - one case fails, the study goes on
            rec = {"status": "error", "error": f"{type(exc).__name__}: {exc}", "result": {},
                   "traceback": traceback.format_exc(limit=6)}
        rec["elapsed_s"] = _time.perf_counter() - t0
        out.append(rec)
    return out


def _echo(params: dict, context: dict) -> dict:
    if params.get("fail"):
        raise ValueError(f"case asked to fail (x = {params.get('x')})")
    delay = float(params.get("sleep_s", context.get("sleep_s", 0.0)))
    if delay > 0:
        _time.sleep(delay)
    x = float(params["x"])
    return {"y": x * x, "pid": os.getpid()}


def echo_chunk(params_list: Sequence[dict], context: dict) -> list[dict]:
    """Self-test runner of the batch machinery: y = x^2 (optionally sleeping ``sleep_s``, or ``fail``)."""
    return per_case(_echo, params_list, context)


# --------------------------------------------------------------------------- study
@dataclass
class Study:
    """A list of independent cases and the runner that computes them.

    Attributes
    ----------
    name : str
        Study name (the default output folder is ``build/studies/<name>``).
    runner : callable
        Top-level (picklable) function ``runner(params_list, context) -> list[dict]``,
        one record per case: ``{"status": "ok"|"error", "error": str, "result": dict}``
        (see :func:`per_case`).
    cases : list of dict
        Overrides per case (flat, JSON-able); their keys become the table's first columns.
    context : dict
        Inputs shared by all cases (base config, options); JSON-able.  Part of the
        study's fingerprint.
    chunk_size : int, optional
        Cases per task; default: about 8 tasks per worker, at most 64 cases a task.
    table_exclude : tuple of str
        Result fields kept in results.jsonl but not put in the table (e.g. time series).
    """

    name: str
    runner: Callable[[Sequence[dict], dict], list[dict]]
    cases: list[dict]
    context: dict = field(default_factory=dict)
    chunk_size: int | None = None
    table_exclude: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.cases:
            raise StudySpecError(f"study {self.name}: no cases (an empty grid or N = 0)")
        if len(self.cases) > MAX_CASES:
            raise StudySpecError(f"study {self.name}: {len(self.cases):,} cases, more than the limit of {MAX_CASES:,}")
        ids = [case_id(c) for c in self.cases]
        if len(set(ids)) != len(ids):
            seen: dict[str, dict] = {}
            for i, c in zip(ids, self.cases):
                if i in seen:
                    raise StudySpecError(f"study {self.name}: duplicate case {c} (every case must differ)")
                seen[i] = c
        self.case_ids = ids

    @property
    def fingerprint(self) -> str:
        return hashlib.sha1(_canonical({"name": self.name, "context": self.context}).encode()).hexdigest()[:16]


@dataclass
class StudyRun:
    """Outcome of :func:`run_study`.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per case (study order): parameters, results, status, error, case_id.
    records : dict
        case_id -> the stored record (with fields excluded from the table).
    stats : dict
        cases, done_before (resumed), executed (this run), errors, wall_s, backend, workers, ...
    """

    table: Any
    records: dict[str, dict]
    stats: dict[str, Any]


def _record_problem(rec: Any) -> str | None:
    """Why a parsed line is not a record of this store (None: it is one)."""
    if not isinstance(rec, dict):
        return "not a JSON object"
    cid, params = rec.get("case_id"), rec.get("params")
    if not (isinstance(cid, str) and len(cid) == 16 and all(c in "0123456789abcdef" for c in cid)):
        return "no case id"
    if rec.get("status") not in ("ok", "error"):
        return f"status {rec.get('status')!r} is neither 'ok' nor 'error'"
    if not isinstance(rec.get("result"), dict) or not isinstance(rec.get("error", ""), str):
        return "its result is not a table of fields"
    if not isinstance(params, dict):
        return "no case parameters"
    try:
        if case_id(params) != cid:
            return "its case id is not that of its parameters"
    except (TypeError, ValueError):
        return "its case parameters are not JSON numbers and strings"
    return None


def _kind(value: Any) -> str | None:
    """The JSON kind of a result field (None for null): number, bool, str, list, dict."""
    if value is None:
        return None
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, (int, float)):
        return "number"
    return type(value).__name__


def _odd_fields(records: dict[str, dict]) -> dict[str, str]:
    """The ok records whose result has a non-number in a field every other ok record holds a
    number (or a bool) in: case id -> the reason."""
    kinds: dict[str, dict[str, int]] = {}
    for rec in records.values():
        if rec.get("status") == "ok":
            for key, value in rec["result"].items():
                k = _kind(value)
                if k is not None:
                    kinds.setdefault(key, {}).setdefault(k, 0)
                    kinds[key][k] += 1
    odd = {}
    for cid, rec in records.items():
        if rec.get("status") != "ok":
            continue
        for key, value in rec["result"].items():
            counts = kinds.get(key, {})
            usual = max(counts, key=counts.get) if counts else None
            k = _kind(value)
            if usual in ("number", "bool") and k not in (None, usual) and counts[usual] > counts.get(k, 0):
                odd[cid] = f"its result field {key!r} holds a {k} where the other records hold a {usual}"
                break
    return odd


def load_records(path: Path, corrupt: list[int] | None = None,
                 bad: list[tuple[int, bytes, str]] | None = None) -> dict[str, dict]:
    """Records of a results.jsonl by case id (the first "ok" record, else the last one).

    A torn last line (the writer was killed mid-line) is dropped and cut off the file.  A
    complete line that is no valid record (corrupt JSON, a wrong structure, a case id that
    is not its parameters', a result field of the wrong type) is skipped, the records after
    it kept; its line number (1-based) is appended to ``corrupt`` and (line, text, reason)
    to ``bad``.
    """
    records: dict[str, dict] = {}
    if not path.exists():
        return records
    data = path.read_bytes()
    good_end = 0
    pos = 0
    lines: dict[str, tuple[int, bytes]] = {}
    skipped: list[tuple[int, bytes, str]] = []
    for number, line in enumerate(data.splitlines(keepends=True), start=1):
        pos += len(line)
        if not line.endswith(b"\n"):
            break  # torn last line
        good_end = pos
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
            skipped.append((number, line, "not valid JSON"))
            continue
        problem = _record_problem(rec)
        if problem is not None:
            skipped.append((number, line, problem))
            continue
        old = records.get(rec["case_id"])
        if old is None or old.get("status") != "ok":  # an ok record is final; an error may be retried
            records[rec["case_id"]] = rec
            lines[rec["case_id"]] = (number, line)
    for cid, reason in _odd_fields(records).items():
        skipped.append((*lines[cid], reason))
        del records[cid]
    if good_end < len(data):
        with open(path, "r+b") as fh:
            fh.truncate(good_end)
    skipped.sort()
    if corrupt is not None:
        corrupt += [n for n, _, _ in skipped]
    if bad is not None:
        bad += skipped
    return records


def _quarantine(path: Path, bad: list[tuple[int, bytes, str]]) -> Path:
    """Move the bad lines of the store ``path`` to :data:`QUARANTINE_FILE` beside it (appended),
    and rewrite the store without them (atomically); returns the quarantine file."""
    side = path.with_name(QUARANTINE_FILE)
    moved = "".join(json.dumps({"line": n, "reason": why, "text": text.decode("utf-8", "replace").rstrip("\n")})
                    + "\n" for n, text, why in bad)
    with open(side, "a", encoding="utf-8") as fh:
        fh.write(moved)
        fh.flush()
        os.fsync(fh.fileno())
    drop = {n for n, _, _ in bad}
    kept = [line for n, line in enumerate(path.read_bytes().splitlines(keepends=True), start=1) if n not in drop]
    atomic_write_bytes(path, b"".join(kept))
    return side


class _Recorder:
    """Appends one JSON line per case, one write and one fsync per batch; ignores a case id
    already recorded.  A batch that cannot be written whole is cut back off the file (every
    record on disk stays whole) and raises StorageError."""

    def __init__(self, path: Path | None, records: dict[str, dict]) -> None:
        self.path = path
        self.records = records
        self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666) if path is not None else None
        self.duplicates = 0

    def add(self, recs: Sequence[dict]) -> list[dict]:
        """Record the new ones of ``recs`` (a chunk's records, as they arrive): one line each, written
        and fsync'ed together (one fsync per batch, not per case: at the disk's 5 ms a sync, one per
        case bounded a study at 200 cases a second); returns the records taken."""
        taken, lines = [], []
        for rec in recs:
            old = self.records.get(rec["case_id"])
            if old is not None and old.get("status") == "ok" or any(t["case_id"] == rec["case_id"] for t in taken):
                self.duplicates += 1
                continue
            lines.append(json.dumps(jsonable(rec), allow_nan=False) + "\n")
            taken.append(rec)
        if self.fd is not None and lines:
            data = "".join(lines).encode("utf-8")
            start = os.lseek(self.fd, 0, os.SEEK_END)
            try:
                view = memoryview(data)
                while view:
                    view = view[os.write(self.fd, view):]
                os.fsync(self.fd)
            except OSError as exc:
                try:  # the part of the batch that reached the file is cut off: no torn record
                    os.ftruncate(self.fd, start)
                except OSError:
                    pass
                raise StorageError(self.path, exc) from exc
        for rec in taken:
            self.records[rec["case_id"]] = rec
        return taken

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


#: What a finished study writes beside its results: removed when a study (re)starts in the
#: folder, so that a table or summary never describes other results than those beside it.
STUDY_OUTPUTS = ("table.csv", "table.parquet", "summary.json", "thresholds.csv", "thresholds.parquet",
                 "checks.csv", "checks.parquet", "map.png", "pairs.png", "distributions.png", "envelopes.png")


class StudyWarning(UserWarning):
    """Something about the stored results a user should know (e.g. corrupt lines skipped)."""


def clear_outputs(out: Path) -> list[Path]:
    """Remove the previous study's :data:`STUDY_OUTPUTS` from ``out``; returns what was removed."""
    removed = []
    for name in STUDY_OUTPUTS:
        path = Path(out) / name
        if path.is_file():
            path.unlink()
            removed.append(path)
    return removed


def _worker_init() -> None:
    """Pool worker: leave Ctrl-C to the parent, and exit when the parent dies (SIGKILL, SIGTERM).

    The parent is the study's process (fork) or the fork server, which exits with it.
    """
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            _time.sleep(0.5)
        os._exit(1)  # orphaned: the study's main process is gone

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def _run_chunk(runner: Callable, chunk: list[tuple[str, dict]], context: dict) -> list[dict]:
    """Worker side: run a chunk and label each record with its case id and the worker."""
    where = f"{socket.gethostname()}:{os.getpid()}"
    params = [p for _, p in chunk]
    t0 = _time.perf_counter()
    out = runner(params, context)
    if len(out) != len(chunk):
        raise RuntimeError(f"runner returned {len(out)} records for {len(chunk)} cases")
    wall = _time.perf_counter() - t0
    recs = []
    for (cid, p), rec in zip(chunk, out):
        rec = dict(rec)
        rec.setdefault("elapsed_s", wall / len(chunk))
        recs.append({"case_id": cid, "params": p, **rec, "worker": where})
    return recs


def _chunks(items: list, size: int) -> list[list]:
    return [items[i:i + size] for i in range(0, len(items), size)]


def _error_records(chunk: list[tuple[str, dict]], message: str) -> list[dict]:
    return [{"case_id": cid, "params": p, "status": "error", "error": message, "result": {}, "elapsed_s": 0.0,
             "worker": ""} for cid, p in chunk]


#: The modules the studies need beyond the package's dependencies: the ``studies`` extra.
STUDIES_EXTRA = ("pandas", "pyarrow")


def require_studies_extra(what: str, backend: str = "local") -> None:
    """Raise :class:`StudySpecError` (one line, the pip command) unless the ``studies`` extra is installed.

    pandas and pyarrow write every study's table; Dask's ``distributed`` runs the ``dask`` backend.
    Called before any case runs, so a plain ``pip install asteroid-hover`` says what to add instead of
    failing after the work.
    """
    from importlib.util import find_spec

    need = STUDIES_EXTRA + (("distributed",) if backend == "dask" else ())
    missing = [name for name in need if find_spec(name) is None]
    if missing:
        raise StudySpecError(f"{what} needs {' and '.join(missing)}, which a plain install lacks: "
                             "pip install 'asteroid-hover[studies]'")


def run_study(study: Study, out_dir: str | Path | None, *, backend: str = "local", workers: int | None = None,
              scheduler: str | None = None, resume: bool = True, retry_failed: bool = False,
              progress: bool = True, max_resubmits: int = 2,
              on_record: Callable[[dict], None] | None = None, client: Any = None,
              on_notice: Callable[[str], None] | None = None) -> StudyRun:
    """Run (or resume) a study and collect its table.

    Parameters
    ----------
    study : Study
    out_dir : path or None
        Folder of ``results.jsonl`` and ``study.json`` (None: keep nothing on disk, no resume).
    backend : {"local", "dask", "serial"}
    workers : int, optional
        Processes (local) or LocalCluster workers (dask); default: all cores.
    scheduler : str, optional
        Dask scheduler address ``tcp://host:port`` (implies backend "dask").
    resume : bool
        Reuse the finished cases of ``out_dir`` (False: start afresh, deleting them).
    retry_failed : bool
        Re-run cases recorded with status "error".
    max_resubmits : int
        Resubmissions of a chunk that failed as a whole.
    on_record : callable, optional
        Called in this process after each recorded case (progress hooks, tests).
    client : distributed.Client, optional
        Use this Dask client (backend "dask").
    on_notice : callable, optional
        Called with a one-line notice about the store (bad records quarantined); default: a
        :class:`StudyWarning`.

    Raises
    ------
    StudySpecError
        An invalid specification or output folder, a folder of another study, or one that
        another run is using (before any case runs).
    StorageError
        A record could not be written (disk full, ...): the study stopped, the records on disk
        are whole (the message says how many and how to resume).
    """
    if scheduler is not None or client is not None:
        backend = "dask"
    if backend not in BACKENDS:
        raise StudySpecError(f"backend: must be one of {BACKENDS}, got {backend!r}")
    if workers is not None and workers < 1:
        raise StudySpecError(f"workers: must be >= 1, got {workers}")
    require_studies_extra(study.name, backend)
    t_start = _time.perf_counter()
    with contextlib.ExitStack() as stack:
        path = None
        records: dict[str, dict] = {}
        quarantined = 0
        if out_dir is not None:
            out = Path(out_dir)
            problem = output_problem(out)
            if problem is not None:
                raise StudySpecError(f"output folder {out}: {problem}")
            try:
                stack.enter_context(folder_lock(out))
            except FolderBusy as exc:
                raise StudySpecError(f"{exc}; wait for it to finish or use another --out") from None
            path = out / RESULTS_FILE
            records, quarantined = _open_store(study, out, resume, on_notice)
        return _run(study, path, records, quarantined, t_start, backend=backend, workers=workers,
                    scheduler=scheduler, retry_failed=retry_failed, progress=progress, max_resubmits=max_resubmits,
                    on_record=on_record, client=client)


def _open_store(study: Study, out: Path, resume: bool,
                on_notice: Callable[[str], None] | None) -> tuple[dict[str, dict], int]:
    """The records of ``out`` to resume from (bad ones quarantined and reported), after the
    fingerprint check; the previous outputs removed.  Returns (records, bad records moved)."""
    path = out / RESULTS_FILE
    manifest = out / MANIFEST_FILE
    info = {"name": study.name, "fingerprint": study.fingerprint, "context": jsonable(study.context)}
    if manifest.exists() and resume:
        try:
            old = json.loads(manifest.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            old = None
        if not isinstance(old, dict) or old.get("fingerprint") != study.fingerprint:
            name = old.get("name") if isinstance(old, dict) else "unreadable study.json"
            raise StudySpecError(
                f"{out}: holds results of a different study ({name}, other settings); use another --out or --fresh")
    if not resume:
        path.unlink(missing_ok=True)
    atomic_write_text(manifest, json.dumps(info, indent=2) + "\n")
    clear_outputs(out)
    bad: list[tuple[int, bytes, str]] = []
    records = load_records(path, bad=bad)
    if bad:
        side = _quarantine(path, bad)
        first = "; ".join(f"line {n}: {why}" for n, _, why in bad[:3]) + (" ..." if len(bad) > 3 else "")
        notice = (f"{path}: {len(bad)} bad record(s) moved to {side.name} ({first}); the cases without a "
                  "good record run again")
        if on_notice is None:
            warnings.warn(notice, StudyWarning, stacklevel=3)
        else:
            on_notice(notice)
    return records, len(bad)


def _run(study: Study, path: Path | None, records: dict[str, dict], quarantined: int, t_start: float, *,
         backend: str, workers: int | None, scheduler: str | None, retry_failed: bool, progress: bool,
         max_resubmits: int, on_record: Callable[[dict], None] | None, client: Any) -> StudyRun:
    """The cases of ``study`` not in ``records``, recorded in ``path``; the table of all."""
    wanted = dict(zip(study.case_ids, study.cases))
    done_before = sum(1 for cid in wanted if cid in records and
                      (records[cid].get("status") == "ok" or not retry_failed))
    todo = [(cid, p) for cid, p in wanted.items()
            if cid not in records or (retry_failed and records[cid].get("status") != "ok")]
    if retry_failed:
        for cid, _ in todo:
            records.pop(cid, None)
    n_workers = workers or os.cpu_count() or 1
    size = study.chunk_size or max(1, min(64, math.ceil(len(todo) / (8 * n_workers)))) if todo else 1
    chunks = _chunks(todo, size)
    recorder = _Recorder(path, records)
    stats: dict[str, Any] = {"study": study.name, "cases": len(study.cases), "done_before": done_before,
                             "to_run": len(todo), "chunks": len(chunks), "chunk_size": size, "backend": backend,
                             "workers": n_workers, "resubmitted_chunks": 0, "quarantined": quarantined}
    bar = progress_bar(len(study.cases), progress, unit="case", desc=study.name, initial=done_before,
                       smoothing=0.05, dynamic_ncols=True)
    executed = 0

    def take(recs: list[dict]) -> None:
        nonlocal executed
        taken = recorder.add([rec for rec in recs if rec["case_id"] in wanted])
        executed += len(taken)
        bar.update(len(taken))
        if on_record is not None:
            for rec in taken:
                on_record(rec)

    try:
        if chunks:
            if backend == "serial":
                for chunk in chunks:
                    take(_run_chunk(study.runner, chunk, study.context))
            elif backend == "local":
                stats["resubmitted_chunks"] = _run_local(study, chunks, n_workers, take, max_resubmits)
            else:
                dask_stats = _run_dask(study, chunks, workers, scheduler, client, take, max_resubmits)
                stats.update(dask_stats)
    except StorageError as exc:
        exc.hint = (f"the study stopped; its {len(records)} finished case(s) are kept whole in {path}; "
                    "free space and rerun the same command to resume")
        raise
    finally:
        bar.close()
        recorder.close()
    stats["executed"] = executed
    stats["duplicates_ignored"] = recorder.duplicates
    stats["wall_s"] = _time.perf_counter() - t_start
    table = _table(study, records)
    stats["errors"] = int((table["status"] != "ok").sum()) if len(table) else 0
    return StudyRun(table, {cid: records[cid] for cid in study.case_ids if cid in records}, stats)


def _mp_context():
    """Start method of the local pool.

    ``fork`` while this process has a single thread (fast, and scripts need no
    ``if __name__ == "__main__"`` guard); ``forkserver`` with the study modules preloaded
    once it has threads (e.g. after a Dask client), since forking a threaded process can
    deadlock (a script then needs the guard, as with ``spawn``).
    """
    import multiprocessing as mp
    import threading

    # tqdm's monitor thread (class TMonitor) only sleeps on an Event: harmless for fork
    others = [t for t in threading.enumerate()
              if t is not threading.main_thread() and type(t).__name__ != "TMonitor"]
    if not others and "fork" in mp.get_all_start_methods():
        return mp.get_context("fork")
    try:
        ctx = mp.get_context("forkserver")
    except ValueError:  # pragma: no cover - not on POSIX
        return mp.get_context("spawn")
    ctx.set_forkserver_preload(["asteroid_hover.studies.design", "asteroid_hover.studies.montecarlo", "asteroid_hover.studies.batch"])
    return ctx


def _run_local(study: Study, chunks: list, n_workers: int, take: Callable, max_resubmits: int) -> int:
    """Process pool; a broken pool (a worker killed) is rebuilt and its pending chunks resubmitted."""
    pending = list(range(len(chunks)))
    attempts = [0] * len(chunks)
    resubmitted = 0
    while pending:
        pool = ProcessPoolExecutor(max_workers=n_workers, mp_context=_mp_context(), initializer=_worker_init)
        futures = {}
        broken = False
        try:
            for i in pending:
                futures[pool.submit(_run_chunk, study.runner, chunks[i], study.context)] = i
            remaining = set(futures)
            while remaining:
                done, remaining = wait(remaining, return_when=FIRST_COMPLETED)
                for fut in done:
                    i = futures[fut]
                    try:
                        take(fut.result())
                        pending.remove(i)
                    except StorageError:  # the store, not the chunk, failed: stop
                        raise
                    except BrokenProcessPool:
                        broken = True
                    except Exception as exc:  # noqa: BLE001 - the runner itself raised
                        attempts[i] += 1
                        if attempts[i] > max_resubmits:
                            take(_error_records(chunks[i], f"chunk failed: {type(exc).__name__}: {exc}"))
                            pending.remove(i)
                        else:
                            resubmitted += 1
                            nf = pool.submit(_run_chunk, study.runner, chunks[i], study.context)
                            futures[nf] = i
                            remaining.add(nf)
                if broken:
                    break
        except BaseException:  # Ctrl-C or an error here: stop the workers now, the records are on disk
            # (ProcessPoolExecutor has no public way to stop running workers before Python 3.14)
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                proc.terminate()
            # Wait for the pool's manager thread (it sees the workers gone, fails their futures and
            # ends): it closes its wake-up pipe as it ends, and one still running at exit races the
            # interpreter's exit handler, which writes to that pipe without a lock ("Bad file
            # descriptor" after Ctrl-C, about 1 run in 30 on Python 3.11; CPython gh-125451 gave
            # the pipe its own lock). shutdown(wait=False) would drop the thread unjoined.
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown(wait=not broken, cancel_futures=True)
        if broken:
            for i in list(pending):
                attempts[i] += 1
                if attempts[i] > max_resubmits + 1:
                    take(_error_records(chunks[i], "chunk failed: worker process died repeatedly"))
                    pending.remove(i)
            resubmitted += len(pending)
    return resubmitted


def _run_dask(study: Study, chunks: list, workers: int | None, scheduler: str | None, client: Any,
              take: Callable, max_resubmits: int) -> dict[str, Any]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:  # pragma: no cover - the studies extra installs it
        raise StudySpecError("backend dask: needs the 'distributed' package (pip install 'asteroid-hover[studies]')") \
            from exc
    own_client = client is None
    cluster = None
    if own_client:
        if scheduler is not None:
            client = Client(scheduler)
        else:
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                   processes=True, dashboard_address=None)
            client = Client(cluster)
    info = {"scheduler": client.scheduler.address, "dask_workers": len(client.scheduler_info()["workers"])}
    token = study.fingerprint
    attempts = [0] * len(chunks)
    futures = {}
    try:
        for i, chunk in enumerate(chunks):
            key = f"{study.name}-{token}-{i}-0"
            futures[client.submit(_run_chunk, study.runner, chunk, study.context, key=key, pure=False,
                                  retries=1)] = i
        ac = as_completed(list(futures))
        resubmitted = 0
        for fut in ac:
            i = futures[fut]
            if fut.status == "finished":
                take(fut.result())
            else:
                attempts[i] += 1
                try:
                    exc = fut.exception()
                    msg = f"{type(exc).__name__}: {exc}"
                except Exception as e:  # noqa: BLE001
                    msg = f"{type(e).__name__}: {e}"
                if attempts[i] > max_resubmits:
                    take(_error_records(chunks[i], f"chunk failed: {msg}"))
                else:
                    resubmitted += 1
                    nf = client.submit(_run_chunk, study.runner, chunks[i], study.context,
                                       key=f"{study.name}-{token}-{i}-{attempts[i]}", pure=False, retries=1)
                    futures[nf] = i
                    ac.add(nf)
            fut.release()
        info["resubmitted_chunks"] = resubmitted
    finally:
        if own_client:
            client.close()
            if cluster is not None:
                cluster.close()
    return info


def _table(study: Study, records: dict[str, dict]):
    import pandas as pd

    rows = []
    param_cols: list[str] = []
    for p in study.cases:
        for k in p:
            if k not in param_cols:
                param_cols.append(k)
    result_cols: list[str] = []
    for cid, p in zip(study.case_ids, study.cases):
        rec = records.get(cid)
        row = dict(p)
        if rec is None:
            row.update(status="missing", error="not run", case_id=cid)
        else:
            res = {k: v for k, v in (rec.get("result") or {}).items() if k not in study.table_exclude}
            for k in res:
                if k not in result_cols and k not in param_cols:
                    result_cols.append(k)
            row.update({k: v for k, v in res.items() if k not in param_cols})
            row.update(status=rec.get("status", "error"), error=rec.get("error", ""), case_id=cid)
        rows.append(row)
    cols = param_cols + result_cols + ["status", "error", "case_id"]
    df = pd.DataFrame(rows, columns=cols)
    for c in result_cols:  # JSON null -> NaN for numeric columns, <NA> for boolean ones
        if df[c].dtype != object:
            continue
        vals = [v for v in df[c] if v is not None and not (isinstance(v, float) and math.isnan(v))]
        if vals and all(isinstance(v, (bool, np.bool_)) for v in vals):
            df[c] = pd.array([None if v is None or (isinstance(v, float) and math.isnan(v)) else bool(v)
                              for v in df[c]], dtype="boolean")
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            df[c] = pd.to_numeric(df[c])
    return df
