"""Crash-safe Parquet store of a data set: one file per batch, a manifest, a journal.

Layout of a data-set directory ``DIR`` (the format other tools rely on)::

    DIR/_manifest.json         space, space hash, seeds and batches (with the SHA-256 of
                               each batch file), versions, settings
    DIR/batch-00000.parquet    one file per completed batch
    DIR/batch-00001.parquet
    DIR/.lock                  advisory lock of the run that writes DIR (flock)
    DIR/_work/                 the batch in progress: its plan and its journal

Every file is written under a name starting with '.' or '_' and renamed into place
(``os.replace``) only when complete and synced, so a reader never sees a partial file
and a killed writer leaves nothing corrupt. The batch in progress keeps a plan (its
designs, fixed before any is evaluated) and a journal with one JSON line per evaluated
design, synced after each design: a re-run evaluates only the designs the journal
lacks. Each batch file also carries its batch record (seed, space-filling figures,
versions) in its Parquet metadata, so the manifest can always be rebuilt from the files.

Rows: ``sample_id``, one column per design parameter (named as the ``Params`` field),
the four CTQs (NaN when failed), ``status`` ('ok' or 'failed'), ``error`` ('' when ok),
``wall_s``, ``batch``. Read them with ``load_dataset``, or with any Parquet reader of a
directory: ``pandas.read_parquet(DIR)``, ``pyarrow.dataset.dataset(DIR)`` and
``dask.dataframe.read_parquet(DIR)`` skip the '.'/'_'-prefixed metadata and return the
same rows. Data sets written before the manifest was renamed (``manifest.json``) are
read as they are; the next write of their manifest renames it.

``verify`` checks every batch file against the manifest (present, its SHA-256, readable
with the schema); ``hst dataset status`` reports what it finds, ``hst dataset repair``
re-labels the designs of a damaged or missing batch (``dataset.generate.repair``).
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from highfid import CTQ_NAMES

from .file_lock import LOCK_FILE, LockedError, lock, lock_holder, pid_alive  # noqa: F401
from .provenance import now  # noqa: F401  (the stores' timestamps)

MANIFEST = "_manifest.json"
LEGACY_MANIFEST = "manifest.json"
"""The manifest's name before it was made invisible to Parquet readers: still read."""
WORK_DIR = "_work"
FORMAT = "hst-dataset"
FORMAT_VERSION = 1
BATCH_RE = re.compile(r"^batch-(\d{5})\.parquet$")
META_KEY = b"hst_batch"
STATUSES = ("ok", "failed")


def batch_name(k: int) -> str:
    return f"batch-{k:05d}.parquet"


# --- atomic files ------------------------------------------------------------------
def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a synced '.'-prefixed temporary and os.replace."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


# --- manifest ----------------------------------------------------------------------
def manifest_path(directory: str | Path) -> Path:
    """The manifest of ``directory``: ``_manifest.json``, or the legacy ``manifest.json``
    of an older data set that has only that."""
    d = Path(directory)
    if not (d / MANIFEST).exists() and (d / LEGACY_MANIFEST).exists():
        return d / LEGACY_MANIFEST
    return d / MANIFEST


def read_manifest(directory: str | Path) -> dict:
    """The manifest of data set ``directory`` (ValueError when it is not a data set)."""
    if not Path(directory).is_dir():
        raise ValueError(f"data set directory {directory} does not exist")
    p = manifest_path(directory)
    try:
        m = json.loads(p.read_text())
    except FileNotFoundError:
        raise ValueError(f"{directory} is not a data set: it has no {MANIFEST} "
                         "(make one with `hst dataset generate`)") from None
    except UnicodeDecodeError:
        raise ValueError(f"{p} is not a manifest: it is not text (a binary or damaged "
                         "file)") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{p} is not valid JSON ({exc})") from None
    check_manifest(m, p)
    return m


MANIFEST_KEYS = {"space": list, "space_hash": str, "seed": int, "batches": list,
                 "base_params": dict, "solver_settings": dict}
"""The keys readers of a manifest rely on, and their JSON types: ``space`` every reader
(a data set written by another tool may hold only it), the others where present."""


def check_manifest(m, path) -> None:
    """ValueError naming ``path`` for a manifest of the wrong shape or version: not an
    object, not this format, a version this toolkit does not read, a key readers rely on
    missing or of the wrong type (a manifest made but never filled: an empty design
    space)."""
    if not isinstance(m, dict):
        raise ValueError(f"{path} is not a data-set manifest: it holds a JSON "
                         f"{type(m).__name__}, not an object")
    if m.get("format") != FORMAT:
        raise ValueError(f"{path} is not an {FORMAT} manifest (format = "
                         f"{m.get('format')!r})")
    v = m.get("format_version", FORMAT_VERSION)
    if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= FORMAT_VERSION:
        raise ValueError(f"{path}: format_version = {v!r} is not one this toolkit reads "
                         f"(1 to {FORMAT_VERSION}); a newer toolkit wrote it")
    for key, kind in MANIFEST_KEYS.items():
        if key not in m:
            if key == "space":
                raise ValueError(f"{path} is not a whole manifest: it has no 'space' (the "
                                 "design space its designs were drawn from)")
            continue
        if not isinstance(m[key], kind) or (kind is int and isinstance(m[key], bool)):
            raise ValueError(f"{path}: {key!r} is a JSON {type(m[key]).__name__}, not "
                             f"{'an' if kind in (int, list) else 'a'} "
                             f"{ {list: 'array', str: 'string', int: 'integer', dict: 'object'}[kind]}")
    if not m["space"]:
        raise ValueError(f"{path} has an empty design space: a data set that was never "
                         "made; remove the directory and generate it again")


def write_manifest(directory: str | Path, manifest: dict) -> None:
    """Write the manifest atomically as ``_manifest.json`` (and drop a legacy
    ``manifest.json``, which Parquet readers of the directory would trip over)."""
    manifest = dict(manifest, updated=now())
    atomic_write_text(Path(directory) / MANIFEST, json.dumps(manifest, indent=2) + "\n")
    legacy = Path(directory) / LEGACY_MANIFEST
    if legacy.exists():
        legacy.unlink()
        _fsync_dir(Path(directory))


# --- batch files -------------------------------------------------------------------
def columns(names) -> list[str]:
    """Column order of a batch file for design parameters ``names``."""
    return ["sample_id", *names, *CTQ_NAMES, "status", "error", "wall_s", "batch"]


def schema(names) -> pa.Schema:
    fields = [pa.field("sample_id", pa.string())]
    fields += [pa.field(n, pa.float64()) for n in names]
    fields += [pa.field(c, pa.float64()) for c in CTQ_NAMES]
    fields += [pa.field("status", pa.string()), pa.field("error", pa.string()),
               pa.field("wall_s", pa.float64()), pa.field("batch", pa.int64())]
    return pa.schema(fields)


def batch_files(directory: str | Path) -> dict[int, Path]:
    """Completed batch files of ``directory`` by batch index."""
    d = Path(directory)
    if not d.is_dir():
        return {}
    out = {}
    for p in d.iterdir():
        m = BATCH_RE.match(p.name)
        if m:
            out[int(m.group(1))] = p
    return dict(sorted(out.items()))


def write_batch(directory: str | Path, k: int, rows: list[dict], names, record: dict) -> Path:
    """Write batch ``k`` atomically: a synced '.'-prefixed temporary, then os.replace."""
    directory = Path(directory)
    cols = columns(names)
    data = {c: [r[c] for r in rows] for c in cols}
    table = pa.Table.from_pydict(data, schema=schema(names))
    table = table.replace_schema_metadata({META_KEY: json.dumps(record).encode()})
    final = directory / batch_name(k)
    tmp = directory / f".{final.name}.{os.getpid()}.tmp"
    with open(tmp, "wb") as f:
        pq.write_table(table, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, final)
    _fsync_dir(directory)
    return final


def file_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def verify(directory: str | Path, manifest: dict | None = None) -> list[dict]:
    """Problems of the batch files against the manifest, one dict per bad batch:
    ``{"batch", "file", "problem"}`` with problem 'missing' (in the manifest, no file),
    'checksum' (its SHA-256 differs from the manifest's), 'unreadable: ...' (not Parquet
    with the data set's schema) or 'unlisted' (a batch file the manifest lacks). Empty
    when every file is whole. Batches recorded before checksums are only read."""
    m = read_manifest(directory) if manifest is None else manifest
    names = [p["name"] for p in m["space"]]
    files = batch_files(directory)
    out = []
    listed = set()
    for rec in m.get("batches", []):
        k = rec["batch"]
        listed.add(k)
        path = Path(directory) / rec.get("file", batch_name(k))
        if k not in files:
            out.append({"batch": k, "file": str(path), "problem": "missing"})
            continue
        if rec.get("sha256") and file_sha256(files[k]) != rec["sha256"]:
            out.append({"batch": k, "file": str(files[k]), "problem": "checksum"})
            continue
        try:
            t = pq.read_table(files[k], schema=schema(names))
            if t.num_rows != rec.get("n", t.num_rows):
                raise ValueError(f"{t.num_rows} rows, the manifest says {rec['n']}")
        except Exception as exc:                     # noqa: BLE001 (any reader error)
            out.append({"batch": k, "file": str(files[k]),
                        "problem": f"unreadable: {type(exc).__name__}: {exc}"[:200]})
    for k, path in files.items():
        if k not in listed:
            out.append({"batch": k, "file": str(path), "problem": "unlisted"})
    return out


def read_batch_record(path: str | Path) -> dict:
    """The batch record stored in a batch file's Parquet metadata."""
    meta = pq.read_schema(path).metadata or {}
    return json.loads(meta[META_KEY]) if META_KEY in meta else {}


def load_dataset(directory: str | Path, status: str | None = "ok",
                 columns: list[str] | None = None, skip=()) -> pd.DataFrame:
    """All rows of the completed batches of ``directory``, in batch order.

    ``status``: 'ok' (default) keeps the labelled designs, 'failed' the failures, None
    or 'all' every row. ``skip``: batch indices left out. A damaged batch file is a
    ValueError that names it (``verify``).
    """
    if status not in (None, "all", *STATUSES):
        raise ValueError(f"status = {status!r} must be one of ok, failed, all")
    m = read_manifest(directory)
    names = [p["name"] for p in m["space"]]
    present = batch_files(directory)
    gone = [f"batch-{int(b['batch']):05d}" for b in m.get("batches", [])
            if isinstance(b, dict) and "batch" in b and int(b["batch"]) not in present
            and int(b["batch"]) not in set(skip)]
    if gone:
        raise ValueError(f"data set {directory}: the batch file(s) {', '.join(gone)} its "
                         "manifest lists are missing; ``generate.repair`` (`hst dataset "
                         "repair`) labels them again")
    files = [f for k, f in present.items() if k not in set(skip)]
    read = None if columns is None else list(dict.fromkeys([*columns, "status"]))
    want = set(schema(names).names)
    for f in files:                # a column the manifest promises and a file lacks
        try:
            lacks = sorted(want - set(pq.read_schema(f).names))
        except (OSError, pa.ArrowException):
            lacks = []             # unreadable: the read below names the damage
        if lacks:
            raise ValueError(f"data set {directory}: {Path(f).name} lacks the columns "
                             f"{lacks} of its manifest's space")
    if files:
        try:
            frame = pq.read_table(files, schema=schema(names), columns=read).to_pandas()
        except (OSError, ValueError, pa.ArrowException) as exc:
            bad = [p for p in verify(directory, m) if p["problem"] != "missing"]
            what = "; ".join(f"{p['file']}: {p['problem']}" for p in bad) or str(exc)
            raise ValueError(f"data set {directory} has a damaged batch file ({what}); "
                             "``generate.repair`` (`hst dataset repair`) re-labels its "
                             "designs") from None
    else:
        frame = pd.DataFrame({c: pd.Series(dtype=t.to_pandas_dtype()) for c, t in
                              zip(schema(names).names, schema(names).types)})
    if status in STATUSES:
        frame = frame[frame["status"] == status]
    if columns is not None:
        frame = frame[list(columns)]
    return frame.reset_index(drop=True)


def existing_designs(directory: str | Path, names) -> tuple[set[str], np.ndarray]:
    """The sample ids and design values (m, d) of every completed row (ok or failed)."""
    files = list(batch_files(directory).values())
    if not files:
        return set(), np.empty((0, len(names)))
    t = pq.read_table(files, columns=["sample_id", *names])
    ids = set(t.column("sample_id").to_pylist())
    return ids, np.column_stack([t.column(n).to_numpy() for n in names])


# --- the batch in progress ----------------------------------------------------------
class Work:
    """Plan and journal of a batch in progress, under ``DIR/_work``."""

    def __init__(self, directory: str | Path, k: int):
        self.dir = Path(directory) / WORK_DIR
        self.k = k
        self.plan_path = self.dir / f"batch-{k:05d}.plan.json"
        self.journal_path = self.dir / f"batch-{k:05d}.journal.jsonl"

    @classmethod
    def pending(cls, directory: str | Path) -> list["Work"]:
        """Batches with a plan in ``DIR/_work``, in batch order."""
        d = Path(directory) / WORK_DIR
        if not d.is_dir():
            return []
        ks = sorted(int(m.group(1)) for p in d.iterdir()
                    if (m := re.match(r"^batch-(\d{5})\.plan\.json$", p.name)))
        return [cls(directory, k) for k in ks]

    def write_plan(self, plan: dict) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.plan_path, json.dumps(plan) + "\n")

    def read_plan(self) -> dict:
        return json.loads(self.plan_path.read_text())

    def records(self) -> dict[str, dict]:
        """Journalled results by sample id; a torn last line (killed mid-write) is
        ignored, so that design is evaluated again."""
        out: dict[str, dict] = {}
        try:
            text = self.journal_path.read_text()
        except FileNotFoundError:
            return out
        for line in text.splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and "sample_id" in rec and rec.get("status") in STATUSES:
                out[rec["sample_id"]] = rec
        return out

    def append(self, record: dict) -> None:
        """Append one result and sync it to disk before returning."""
        self.dir.mkdir(parents=True, exist_ok=True)
        line = json.dumps(record, allow_nan=False) + "\n"
        with open(self.journal_path, "a") as f:
            if f.tell() and not self._ends_with_newline():
                f.write("\n")  # close a torn line left by a killed run
            f.write(line)
            f.flush()
            os.fsync(f.fileno())

    def _ends_with_newline(self) -> bool:
        with open(self.journal_path, "rb") as f:
            f.seek(-1, os.SEEK_END)
            return f.read(1) == b"\n"

    def remove(self) -> None:
        for p in (self.journal_path, self.plan_path):
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
        with contextlib.suppress(OSError):
            self.dir.rmdir()  # only when empty


def remove_temporaries(directory: str | Path) -> list[Path]:
    """Delete '.batch-*.tmp' / '._manifest.json.*.tmp' files left by a killed writer."""
    gone = []
    for d in (Path(directory), Path(directory) / WORK_DIR):
        if d.is_dir():
            for p in d.iterdir():
                if p.name.startswith(".") and p.name.endswith(".tmp"):
                    p.unlink()
                    gone.append(p)
    return gone


# --- status ------------------------------------------------------------------------
def failure_reason(message: str) -> str:
    """An error message with its numbers replaced by '#', so that failures of the same
    kind group together ('NotSettledError: torque_ripple_pct has not settled: # ...')."""
    text = re.sub(r"(?<![A-Za-z_])[-+]?\d+(\.\d*)?([eE][-+]?\d+)?", "#", message or "")
    return text.strip()[:160] or "unknown error"


def summary(directory: str | Path, bins: int = 10) -> dict:
    """Counts, failures by reason, batches, the batch in progress and space coverage."""
    from .sample import space_filling
    from .space import DesignSpace

    m = read_manifest(directory)
    space = DesignSpace.from_manifest(m, source=str(manifest_path(directory)))
    problems = verify(directory, m)
    every = load_dataset(directory, status=None,
                         skip=[p["batch"] for p in problems if p["problem"] != "unlisted"])
    from .sample import is_test_batch
    tests = {int(b["batch"]) for b in m.get("batches", []) if is_test_batch(b)}
    in_test = every["batch"].astype(int).isin(tests) if len(every) else every.index == 0
    df, edge = every[~in_test], every[in_test]
    failed = every.loc[every["status"] == "failed", "error"].map(failure_reason)
    out = {"directory": str(directory), "space_name": m.get("space_name"),
           "space_hash": m["space_hash"], "seed": m["seed"], "n_parameters": space.d,
           "n_designs": len(df), "n_ok": int((df["status"] == "ok").sum()),
           "n_failed": int((df["status"] == "failed").sum()),
           "n_batches": len(batch_files(directory)), "batches": m.get("batches", []),
           "duplicates": int(df["sample_id"].duplicated().sum()),
           "lock": lock_holder(directory), "in_progress": [], "problems": problems,
           "boundary": m.get("boundary"), "n_boundary_test": len(edge),
           "n_boundary_test_ok": int((edge["status"] == "ok").sum())}
    out["failures_by_reason"] = {str(k): int(v) for k, v in failed.value_counts().items()}
    for w in Work.pending(directory):
        plan = w.read_plan()
        recs = w.records()
        out["in_progress"].append({"batch": w.k, "planned": len(plan["sample_ids"]),
                                   "journalled": len(set(recs) & set(plan["sample_ids"]))})
    coverage = []
    if len(df):
        u = space.to_unit(df[list(space.names)].to_numpy())
        out.update({f"all_{k}": v for k, v in space_filling(u).items()})
        for j, p in enumerate(space.parameters):
            filled = len(np.unique(np.clip((u[:, j] * bins).astype(int), 0, bins - 1)))
            coverage.append({"name": p.name, "unit": p.unit, "lo": p.lo, "hi": p.hi,
                             "min": float(df[p.name].min()), "max": float(df[p.name].max()),
                             "bins_filled": filled, "bins": bins})
    out["coverage"] = coverage
    return out
