"""The scheduled job: ``hst pipeline run PIPELINE.toml``.

A pipeline file names a data set and how to grow it. Each run takes the data set's
lock (a second, overlapping run stops at once with a message naming the holder),
finishes a batch a killed run left behind, then labels the next ``batches_per_run``
batches until the data set holds ``target`` designs, and logs what it did. Running it
again when there is nothing left to do changes nothing (idempotent), so it can be
scheduled as often as wanted (cron, systemd timer, CI).

Stages after generation (``[train]``, ``[evaluate]``, ``[report]``; keys in
``pipelines.jobs.config.parse_stage_tables``) then run through ``pipelines.jobs.stages``: every
model is trained, evaluated and logged to MLflow, and the report written; when the data
set has not changed since the last completed run they are skipped.

Relative paths in the file are relative to the file's directory.
"""
from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
import tomllib
import uuid
from dataclasses import dataclass, field
from pathlib import Path

log = logging.getLogger("pipelines.jobs.pipeline")

PLANNED_STAGES = ("train", "evaluate", "report")
_SECTIONS = {"pipeline", "generate", *PLANNED_STAGES}
_PIPELINE_KEYS = {"name", "log_file"}
_GENERATE_KEYS = {"dir", "target", "batches_per_run", "batch_size", "seed", "space",
                  "workers", "scheduler", "sampling", "space_filling", "candidates"}
SAMPLING = ("lhs", "adaptive")
SPACE_FILLING = 100
"""Designs of a new data set drawn space-filling before ``sampling = "adaptive"`` takes
over (the champion needs data to be unsure about)."""


@dataclass
class GenerateStage:
    """``[generate]``: grow data set ``dir`` towards ``target`` designs."""

    dir: Path
    target: int
    batches_per_run: int = 1
    batch_size: int | None = None
    seed: int | None = None
    space: Path | None = None
    workers: int | None = None
    scheduler: str | None = None
    sampling: str = "lhs"
    space_filling: int = SPACE_FILLING
    candidates: int | None = None


@dataclass
class Pipeline:
    name: str
    path: Path
    generate: GenerateStage
    log_file: Path | None = None
    planned: list[str] = field(default_factory=list)
    stages: object | None = None    # pipelines.jobs.config.JobConfig of the planned stages


def load_pipeline(path: str | Path) -> Pipeline:
    """Read and validate a pipeline file; errors name the file, key and value."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ValueError(f"pipeline file {str(path)!r}: cannot read it ({exc.strerror})") \
            from None
    except UnicodeDecodeError:
        raise ValueError(f"pipeline file {str(path)!r}: not a text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"pipeline file {str(path)!r}: not valid TOML ({exc})") from None
    where = f"pipeline file {path}"
    unknown = set(data) - _SECTIONS
    if unknown:
        raise ValueError(f"{where}: unknown section(s) {sorted(unknown)} "
                         f"(allowed: {', '.join(sorted(_SECTIONS))})")
    base = path.resolve().parent
    head = _table(data, "pipeline", where, _PIPELINE_KEYS)
    gen = _table(data, "generate", where, _GENERATE_KEYS)
    if "generate" not in data:
        raise ValueError(f"{where}: needs a [generate] section with dir and target")
    tag = f"{where}: [generate]"

    def opt_int(key, lo, hi):
        if key not in gen:
            return None
        v = gen[key]
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise ValueError(f"{tag} {key} = {v!r} is out of range: an integer in [{lo}, {hi}]")
        return v

    def opt_path(table, key, t):
        if key not in table:
            return None
        v = table[key]
        if not isinstance(v, str) or not v.strip():
            raise ValueError(f"{t} {key} = {v!r} must be a non-empty path")
        p = Path(os.path.expanduser(v))
        return Path(os.path.normpath(p if p.is_absolute() else base / p))

    if "dir" not in gen or "target" not in gen:
        raise ValueError(f"{tag} needs both dir and target")
    scheduler = gen.get("scheduler") or None
    if scheduler is not None and not isinstance(scheduler, str):
        raise ValueError(f"{tag} scheduler = {scheduler!r} must be a tcp://HOST:PORT string")
    sampling = gen.get("sampling", "lhs")
    if sampling not in SAMPLING:
        raise ValueError(f"{tag} sampling = {sampling!r} must be one of {', '.join(SAMPLING)}")
    space_filling = opt_int("space_filling", 2, 10**6)
    stage = GenerateStage(dir=opt_path(gen, "dir", tag), target=opt_int("target", 1, 10**6),
                          batches_per_run=opt_int("batches_per_run", 1, 10**6) or 1,
                          batch_size=opt_int("batch_size", 1, 10**5),
                          seed=opt_int("seed", 0, 2**63 - 1),
                          space=opt_path(gen, "space", tag),
                          workers=opt_int("workers", 1, 4096), scheduler=scheduler,
                          sampling=sampling,
                          space_filling=SPACE_FILLING if space_filling is None
                          else space_filling,
                          candidates=opt_int("candidates", 1, 2**22))
    name = head.get("name", path.stem)
    if not isinstance(name, str):
        raise ValueError(f"{where}: [pipeline] name = {name!r} must be a string")
    planned = [s for s in PLANNED_STAGES if s in data]
    jobs = None
    if planned:   # validated now, so that a bad key stops the run before generation
        from pipelines.jobs.config import parse_stage_tables
        jobs = parse_stage_tables({s: data[s] for s in planned}, base, where, stage.dir)
    return Pipeline(name=name, path=path, generate=stage,
                    log_file=opt_path(head, "log_file", f"{where}: [pipeline]"),
                    planned=planned, stages=jobs)


def _table(data: dict, key: str, where: str, allowed: set[str]) -> dict:
    t = data.get(key, {})
    if not isinstance(t, dict):
        raise ValueError(f"{where}: [{key}] must be a table")
    if key in PLANNED_STAGES:
        return t
    unknown = set(t) - allowed
    if unknown:
        raise ValueError(f"{where}: [{key}] unknown key(s) {sorted(unknown)} "
                         f"(allowed: {', '.join(sorted(allowed))})")
    return t


class _RunLog:
    """Attach the pipeline's log file (and stderr) to our loggers for one run."""

    FORMAT = "%(asctime)s %(levelname)s [%(run)s] %(name)s: %(message)s"

    def __init__(self, pipeline: Pipeline, run_id: str, stderr: bool):
        self.handlers: list[logging.Handler] = []
        self.run_id = run_id
        if pipeline.log_file is not None:
            pipeline.log_file.parent.mkdir(parents=True, exist_ok=True)
            self.handlers.append(logging.FileHandler(pipeline.log_file))
        if stderr:
            self.handlers.append(logging.StreamHandler(sys.stderr))
        self.loggers = [logging.getLogger("pipelines"), logging.getLogger("dataset")]

    def __enter__(self):
        fmt = logging.Formatter(self.FORMAT)
        run = self.run_id

        def add_run(record):
            record.run = run
            return True

        for h in self.handlers:
            h.setFormatter(fmt)
            h.addFilter(add_run)
        for lg in self.loggers:
            lg.setLevel(logging.INFO)
            lg.propagate = False
            for h in self.handlers:
                lg.addHandler(h)
        return self

    def __exit__(self, *exc):
        for lg in self.loggers:
            for h in self.handlers:
                lg.removeHandler(h)
            lg.propagate = True
        for h in self.handlers:
            h.close()


def run_pipeline(pipeline: Pipeline, dry_run: bool = False, progress: bool | None = None,
                 stderr_log: bool = True) -> dict:
    """One scheduled run. Returns what it did; raises ``LockedError`` when another run
    holds the data set (after logging it)."""
    from dataset import store
    from dataset.generate import generate, project_boundary
    from dataset.space import DesignSpace

    run_id = uuid.uuid4().hex[:8]
    t0 = time.perf_counter()
    st = pipeline.generate
    did: dict = {"run": run_id, "pipeline": pipeline.name, "dir": str(st.dir),
                 "batches": [], "evaluated": 0, "failed": 0, "dry_run": dry_run}
    with _RunLog(pipeline, run_id, stderr_log):
        log.info("run start: pipeline %r (%s), pid %d%s", pipeline.name, pipeline.path,
                 os.getpid(), " [dry run]" if dry_run else "")
        try:
            guard = (contextlib.nullcontext() if dry_run and not st.dir.exists() else
                     store.lock(st.dir, what=f"hst pipeline run {pipeline.path} (run {run_id})"))
            with guard:
                before = _count(st.dir)
                did["before"] = before
                log.info("generate: data set %s has %d designs (%d ok, %d failed), target "
                         "%d, up to %d batch(es) per run", st.dir, before["n"], before["ok"],
                         before["failed"], st.target, st.batches_per_run)
                if dry_run:
                    _log_plan(st, before)
                else:
                    space = DesignSpace.load(st.space) if st.space else None
                    r = generate(st.dir, st.target, space=space, seed=st.seed,
                                 batch_size=st.batch_size, scheduler=st.scheduler,
                                 n_workers=st.workers, max_batches=st.batches_per_run,
                                 progress=progress, planner=_planner(pipeline),
                                 **project_boundary(st.dir, None, None))
                    did.update(batches=r.batches, evaluated=r.evaluated, failed=r.failed)
                    after = _count(st.dir)
                    did["after"] = after
                    if r.nothing_to_do:
                        log.info("generate: nothing to do (%d of %d designs)",
                                 after["n"], st.target)
                    else:
                        log.info("generate: wrote batch(es) %s: %d designs evaluated "
                                 "(%d failed); data set now %d designs (%d ok, %d failed)",
                                 ", ".join(f"{k:05d}" for k in r.batches), r.evaluated,
                                 r.failed, after["n"], after["ok"], after["failed"])
                if pipeline.planned and dry_run:
                    log.info("%s: would run after generation (dry run)",
                             ", ".join(pipeline.planned))
                elif pipeline.planned:
                    from pipelines.jobs.stages import run_planned
                    did["stages"] = run_planned(pipeline.stages, pipeline.planned,
                                                workers=st.workers, scheduler=st.scheduler)
                    log.info("%s: %s", ", ".join(pipeline.planned),
                             "up to date, skipped" if did["stages"].get("skipped") else
                             f"done; report {did['stages'].get('report', {}).get('html')}")
        except store.LockedError as exc:
            log.error("not run: %s", exc.args[0].split(";")[0])
            raise
        except Exception as exc:
            log.exception("run failed: %s", exc)
            raise
        did["wall_s"] = time.perf_counter() - t0
        log.info("run end: %.1f s", did["wall_s"])
    return did


def _planner(pipeline: Pipeline):
    """The batch planner of ``sampling``: None (space-filling) for "lhs"; for "adaptive"
    the registry champion's rule, space-filling below ``space_filling`` designs and while
    there is no usable champion (none yet, or one of another design space)."""
    st = pipeline.generate
    if st.sampling != "adaptive":
        return None
    from dataset import store
    from dataset.adaptive import CANDIDATES

    from pipelines.jobs.adaptive import adaptive_planner
    m = store.read_manifest(st.dir) if store.manifest_path(st.dir).exists() else None
    if m is None or m["n_designs"] < st.space_filling:
        log.info("generate: space-filling batches until the data set holds %d designs "
                 "(sampling = adaptive)", st.space_filling)
        return None
    uri = getattr(pipeline.stages, "tracking_uri", None)
    try:
        planner = adaptive_planner(st.dir, "champion", uri, st.candidates or CANDIDATES,
                                   st.space_filling, manifest=m)
    except ValueError as exc:
        log.warning("generate: no usable champion for the adaptive rule (%s); this run's "
                    "batches are space-filling", str(exc)[:300])
        return None
    log.info("generate: adaptive batches chosen by the registry champion")
    return planner


def _count(directory: Path) -> dict:
    from dataset import store
    try:
        m = store.read_manifest(directory)
    except ValueError:
        return {"n": 0, "ok": 0, "failed": 0, "batches": 0}
    return {"n": m.get("n_designs", 0), "ok": m.get("n_ok", 0),
            "failed": m.get("n_failed", 0), "batches": len(m.get("batches", []))}


def _log_plan(st: GenerateStage, before: dict) -> None:
    from dataset import store
    pending = store.Work.pending(st.dir)
    for w in pending:
        log.info("generate: would resume batch %05d (%d designs journalled)", w.k,
                 len(w.records()))
    if before["n"] >= st.target and not pending:
        log.info("generate: would do nothing (target reached)")
    elif before["n"] < st.target:
        log.info("generate: would label up to %d new batch(es) towards %d designs",
                 st.batches_per_run - len(pending), st.target)
