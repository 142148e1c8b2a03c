"""Label Latin-hypercube batches with ``highfid.evaluate_ctqs`` on dask.distributed.

``generate(DIR, n)`` brings data set ``DIR`` to ``n`` designs: it takes the data set's
lock, finishes a batch left in progress by a killed run (evaluating only the designs
its journal lacks), then plans and labels new batches until the data set holds ``n``
designs. Designs go to Dask one task each (``client.submit``); results are journalled
as they arrive (``as_completed``), so a run killed at any point loses at most the
designs being evaluated at that moment and never duplicates one.

Default cluster: a ``LocalCluster`` with one single-threaded worker process per core
(numba and BLAS pinned to one thread). ``scheduler='tcp://HOST:PORT'`` uses an existing
cluster; its workers need this package installed and should run with
``NUMBA_NUM_THREADS=1`` and ``--nthreads 1``.
"""
from __future__ import annotations

import contextlib
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import highfid
from highfid.formulation import REFERENCE
from highfid import CTQ_NAMES, design_file

from . import store
from .cluster import DesignTimeout, GenerationError, dask_client, run_on_dask, warm_up_workers
from .label import evaluate_design
from .provenance import provenance
from .sample import (BOUNDARY_P, LHS_RULE, BatchPlan, is_test_batch, latin_hypercube,
                     n_boundary_of, plan_batch, plan_boundary_test)
from .space import DesignSpace, sample_id

log = logging.getLogger("dataset.generate")

DEFAULT_BATCH_SIZE = 16
MAX_DESIGNS = 1_000_000
MAX_BATCH_SIZE = 100_000
BOUNDARY_SHARE = 0.25
"""Default share of each space-filling batch that goes to the faces, edges and corners
(``sample.boundary_points``). Chosen by learning curves of interior and boundary error
(``benchmarks/boundary_share.py``; README, "Faces and corners")."""
BOUNDARY_TEST_SHARE = 0.2
"""Default share of a data set's designs (all of them, the optimiser's infill batches left
out) that form its boundary test set: designs on the faces and corners
(``sample.plan_boundary_test``), labelled like any batch and never trained on, where
optimisers end and the interior held-out designs do not look. ``--n 60`` labels 48
training and held-out designs and 12 boundary test designs (before this share, data sets
recorded a test set of 0.25 times their other designs, the same 1 in 5)."""
TIMEOUT_FACTOR = 20.0
"""Default per-design wall-clock limit: this many times the typical design time measured
in the run itself (``cluster.DesignTimeout``). The slowest designs of the default space
take about 5.5 times the nominal design's time (a slow creep lengthens the neutral
window); 20 leaves room for the machine's load to change after the measurement."""


# --- the run ---------------------------------------------------------------------------------
@dataclass
class GenerateResult:
    directory: Path
    n_before: int
    n_after: int
    batches: list[int] = field(default_factory=list)
    evaluated: int = 0
    failed: int = 0
    wall_s: float = 0.0

    @property
    def nothing_to_do(self) -> bool:
        return not self.batches


def _check_int(name: str, value, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or not lo <= value <= hi:
        raise ValueError(f"{name} = {value!r} is out of range: an integer in [{lo}, {hi}]")
    return int(value)


def boundary_record(share: float, test_share: float) -> dict:
    """The manifest's ``boundary`` block: the rule of the boundary designs, the share of
    each space-filling batch they take and the share of all designs that form the
    boundary test set."""
    n_boundary_of(16, share)                    # range check
    if not 0.0 <= test_share < 1.0:
        raise ValueError(f"--boundary-test = {test_share!r} is out of range: the share of "
                         "the data set's designs in its boundary test set, 0 (none) to "
                         "below 1")
    return {"rule": f"each coordinate at one of its bounds with probability {BOUNDARY_P} "
                    "(either bound equally likely), the others uniform",
            "p_bound": BOUNDARY_P, "train_share": float(share),
            "test_share": float(test_share)}


def boundary_test_share(boundary: dict | None) -> float:
    """The share of all designs in the boundary test set, as a manifest's ``boundary``
    block records it. Data sets made before the share recorded ``test_fraction``, the
    test set's size over the other designs: f / (1 + f) of all, so they keep what they
    hold.

    >>> boundary_test_share({"test_share": 0.2}), boundary_test_share({"test_fraction": 0.25})
    (0.2, 0.2)
    """
    b = boundary or {}
    if "test_share" in b:
        return float(b["test_share"])
    f = float(b.get("test_fraction", 0.0))
    return f / (1.0 + f)


def design_targets(n: int, m: dict, infill: bool = False) -> tuple[int, int]:
    """(training and held-out designs, boundary test designs) that ``n`` designs in all
    hold in data set ``m``: the test set is its share of the designs other than the
    optimiser's infill batches (``infill``: the designs this call adds are infill too, so
    the test set stays as it is).

    >>> m = {"boundary": {"test_share": 0.2}, "batches": [], "n_designs": 0}
    >>> design_targets(60, m), design_targets(48, m), design_targets(7, m)
    ((48, 12), (38, 10), (6, 1))
    """
    s = boundary_test_share(m.get("boundary"))
    have_infill = sum(r["n"] for r in m.get("batches", [])
                      if (r.get("sampling") or {}).get("rule") == "infill")
    n_all_now = m.get("n_designs", 0) + m.get("n_boundary_test", 0)
    if infill:
        have_infill += max(0, n - n_all_now)
    n_test = int(round(s * max(0, n - have_infill)))
    return n - n_test, n_test


def project_boundary(directory, share: float | None, test: float | None) -> dict:
    """The boundary arguments of ``generate`` the commands pass: the project's defaults
    for a new data set, what the existing one keeps otherwise (unless given)."""
    new = not store.manifest_path(Path(directory)).exists()
    return {"boundary_share": share if share is not None or not new else BOUNDARY_SHARE,
            "boundary_test": test if test is not None or not new else BOUNDARY_TEST_SHARE}


def open_dataset(directory: Path, space: DesignSpace | None, seed: int | None,
                 batch_size: int | None, boundary: dict | None = None,
                 formulation: str | None = None) -> tuple[dict, DesignSpace]:
    """Create the manifest of a new data set, or check a request against an existing one.
    ``boundary`` (``boundary_record``) is kept by a new data set, and by an existing one
    that has none yet or is asked for other figures (they apply to its new batches).
    ``formulation`` (``highfid.formulation``, default the reference) is pinned in a new
    data set's solver settings; an existing one keeps its own, and asking for another is
    refused, so one data set never mixes two formulations."""
    settings = highfid.SolverSettings(
        **({} if formulation is None else {"formulation": formulation})).to_dict()
    if store.manifest_path(directory).exists():
        m = store.read_manifest(directory)
        have_f = m["solver_settings"].get("formulation", REFERENCE.name)
        if formulation is not None and formulation != have_f:
            raise ValueError(f"--formulation = {formulation} differs from the formulation "
                             f"{have_f} of data set {directory}; leave it out to extend the "
                             "data set, or write to a new directory")
        have = DesignSpace.from_manifest(m, source=f"{directory}/{store.MANIFEST}")
        if space is not None and space.hash != m["space_hash"]:
            raise ValueError(f"design space {space.source} (hash {space.hash}) differs from "
                             f"the space of data set {directory} (hash {m['space_hash']}); "
                             "write it to a new directory")
        if seed is not None and seed != m["seed"]:
            raise ValueError(f"--seed = {seed} differs from the seed {m['seed']} of data set "
                             f"{directory}; leave it out to extend the data set, or write "
                             "to a new directory")
        if space is not None and space.base is not None and \
                space.base.sha256 != design_file.digest(m["base_params"]):
            raise ValueError(f"base design {space.base.source} of space {space.source} "
                             f"differs from the base design data set {directory} was made "
                             "around; write it to a new directory")
        # today's values of the base: the pinned design file's, else the calibrated nominal
        _check_pinned(m, directory, settings, have.base_params().to_dict())
        if batch_size is not None:
            m["batch_size"] = batch_size
        if boundary is not None:
            m["boundary"] = boundary
        return m, have
    space = space or DesignSpace.default()
    base = space.base_params().to_dict()
    m = {"format": store.FORMAT, "format_version": store.FORMAT_VERSION,
         "space_name": space.name, "space_source": space.source,
         "space": space.parameters_list(), "derived": space.derived_list(),
         "space_hash": space.hash, "seed": 0 if seed is None else seed,
         "batch_size": batch_size or DEFAULT_BATCH_SIZE, "seeds": [], "batches": [],
         "ctq_names": list(CTQ_NAMES), "columns": store.columns(space.names),
         **provenance(), "solver_settings": settings, "base_params": base,
         "base_design": space.base.record() if space.base is not None else None,
         "boundary": boundary or boundary_record(0.0, 0.0), "created": store.now()}
    store.write_manifest(directory, m)
    return m, space


def _check_pinned(m: dict, directory: Path, settings: dict, base: dict) -> None:
    """A data set keeps the base design and solver settings it was created with, so all
    its batches are comparable. Check the model still accepts them; log differences
    from today's defaults."""
    try:
        highfid.Params(m["base_params"])
        highfid.SolverSettings.from_dict(m["solver_settings"])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"data set {directory} was made with base parameters or solver "
                         f"settings this model no longer accepts ({exc}); write to a new "
                         "directory") from None
    for key, now_val in (("solver_settings", settings), ("base_params", base)):
        old = m[key]
        diff = sorted(k for k in set(old) | set(now_val) if old.get(k) != now_val.get(k))
        if diff:
            log.warning("%s of data set %s differ from the model's defaults in %s; the "
                        "data set keeps its own", key, directory, ", ".join(diff[:8]))


def reconcile(directory: Path, m: dict) -> dict:
    """Make the manifest agree with the batch files (the files are the truth) and drop
    the work of batches whose file was already written (a run killed after the rename)."""
    store.remove_temporaries(directory)
    files = store.batch_files(directory)
    for w in store.Work.pending(directory):
        if w.k in files:
            w.remove()
    known = {b["batch"]: b for b in m["batches"]}
    batches = []
    for k, path in files.items():
        rec = known.get(k)
        if rec is None:
            rec = dict(store.read_batch_record(path), sha256=store.file_sha256(path))
            log.warning("batch %05d: file present but missing from the manifest; restored "
                        "from the file's metadata", k)
        batches.append(rec)
    lost = sorted(set(known) - set(files))
    if lost:
        log.warning("batches %s are in the manifest but their files are gone; dropped", lost)
    m["batches"] = batches
    m["seeds"] = [b["seed"] for b in batches]
    train = [b for b in batches if not is_test_batch(b)]
    test = [b for b in batches if is_test_batch(b)]
    m["n_designs"] = sum(b["n"] for b in train)
    m["n_ok"] = sum(b["n_ok"] for b in train)
    m["n_failed"] = sum(b["n_failed"] for b in train)
    m["n_boundary_test"] = sum(b["n"] for b in test)
    m["n_boundary_test_failed"] = sum(b["n_failed"] for b in test)
    store.write_manifest(directory, m)
    return m


def generate(directory: str | Path, n: int, space: DesignSpace | None = None,
             seed: int | None = None, batch_size: int | None = None,
             scheduler: str | None = None, n_workers: int | None = None,
             max_batches: int | None = None, progress: bool | None = None,
             client=None, inline: bool = False, evaluator=evaluate_design,
             settings: dict | None = None, on_result=None,
             design_timeout: float | None = None, planner=None,
             timeout_factor: float = TIMEOUT_FACTOR,
             boundary_share: float | None = None,
             boundary_test: float | None = None,
             formulation: str | None = None, infill: bool = False) -> GenerateResult:
    """Bring data set ``directory`` to ``n`` designs in all (ok plus failed), batch by
    batch: first its training and held-out designs, then its boundary test set, the share
    ``boundary_test`` of the ``n`` (``design_targets``); ``boundary_share`` of each
    space-filling batch goes to the faces and corners. Both shares are recorded in the
    manifest's ``boundary`` and kept by later calls unless given; a new data set without
    them has neither (the commands, ``hst dataset generate`` and the jobs, pass the
    project's defaults ``BOUNDARY_SHARE`` and ``BOUNDARY_TEST_SHARE``:
    ``project_boundary``). ``infill``: the designs this call adds (of ``planner``) are the
    optimiser's infill, which does not grow the boundary test set.

    ``design_timeout`` [s] limits the wall time of one design on Dask (0 turns it off;
    default: ``timeout_factor`` times the typical design time measured in this run, see
    ``cluster.DesignTimeout``): a design that runs longer is recorded ``failed`` with a
    'timeout' error, its worker process is restarted once the designs it finished are
    recorded, and the batch goes on. (An inline run cannot interrupt compiled code and
    has no limit.)

    A batch left in progress is completed first (as it was planned, even if that
    passes ``n``). ``max_batches`` caps the batches written by this call. ``client``
    reuses a Dask client; ``inline`` evaluates in this process without Dask (debugging
    and tests). ``on_result(batch, sample_id, record)`` is called after each design.
    Every design is evaluated on the data set's own base parameters and solver settings
    (``base_params`` and ``solver_settings`` of the manifest, pinned at its creation);
    ``settings`` overrides the latter (benchmarks only). Raises ``store.LockedError``
    when another run holds the data set.

    ``planner(space, manifest, k, n, values, ids)`` plans a new batch (default: the
    space-filling ``plan_batch``; ``dataset.adaptive`` for the adaptive rule); its plan
    is written before labelling starts, so a killed batch resumes with its designs.
    ``formulation`` names the CTQ runs' formulation of a new data set (``open_dataset``).
    """
    directory = Path(directory)
    created = not directory.exists()
    try:
        return _generate(directory, n, space, seed, batch_size, scheduler, n_workers,
                         max_batches, progress, client, inline, evaluator, settings,
                         on_result, design_timeout, planner, timeout_factor, boundary_share,
                         boundary_test, formulation, infill)
    except BaseException:
        if created and directory.is_dir() and not store.batch_files(directory) \
                and not any(store.Work.pending(directory)):
            import shutil       # a failed first run leaves no folder of its own behind
            shutil.rmtree(directory, ignore_errors=True)
        raise


def _generate(directory, n, space, seed, batch_size, scheduler, n_workers, max_batches,
              progress, client, inline, evaluator, settings, on_result, design_timeout,
              planner, timeout_factor, boundary_share, boundary_test, formulation,
              infill) -> GenerateResult:
    t_start = time.perf_counter()
    n = _check_int("--n", n, 1, MAX_DESIGNS)
    if batch_size is not None:
        batch_size = _check_int("--batch-size", batch_size, 1, MAX_BATCH_SIZE)
    if seed is not None:
        seed = _check_int("--seed", seed, 0, 2**63 - 1)
    if n_workers is not None:
        n_workers = _check_int("--workers", n_workers, 1, 4096)
    if max_batches is not None:
        max_batches = _check_int("max_batches", max_batches, 0, MAX_DESIGNS)
    if design_timeout is not None and not (0.0 <= float(design_timeout) <= 86400.0):
        raise ValueError(f"--design-timeout = {design_timeout!r} is out of range: 0 (off) "
                         "to 86400 s")
    if not (2.0 <= float(timeout_factor) <= 1000.0):
        raise ValueError(f"--timeout-factor = {timeout_factor!r} is out of range: 2 to 1000")
    boundary = None
    if boundary_share is not None or boundary_test is not None or \
            not store.manifest_path(directory).exists():
        old = (store.read_manifest(directory).get("boundary") or {}) \
            if store.manifest_path(directory).exists() else {}
        boundary = boundary_record(
            float(boundary_share if boundary_share is not None
                  else old.get("train_share", 0.0)),
            float(boundary_test if boundary_test is not None else boundary_test_share(old)))
    with store.lock(directory, what=f"generate --n {n} into {directory}"):
        m, space = open_dataset(directory, space, seed, batch_size, boundary, formulation)
        damaged = [p for p in store.verify(directory, m) if p["problem"] != "unlisted"]
        if damaged:
            raise GenerationError("damaged or missing batch files: " + "; ".join(
                f"{p['file']} ({p['problem']})" for p in damaged)
                + f"; run `hst dataset repair --dir {directory}` first")
        m = reconcile(directory, m)
        count = m["n_designs"]
        result = GenerateResult(directory, count + m.get("n_boundary_test", 0),
                                count + m.get("n_boundary_test", 0))
        n_train, n_test = design_targets(n, m, infill)
        pending = store.Work.pending(directory)
        todo, n_batches = _work_ahead(pending, count, n_train, m["batch_size"], max_batches,
                                      m.get("n_boundary_test", 0), n_test)
        if n_batches == 0:
            log.info("data set %s has %d designs (requested %d): nothing to do",
                     directory, count, n)
            return result
        timeout = DesignTimeout(fixed_s=None if design_timeout is None else
                                float(design_timeout), factor=float(timeout_factor))
        with contextlib.ExitStack() as stack:
            if client is None and not inline and todo > 0:
                client = stack.enter_context(dask_client(scheduler, n_workers))
            if client is not None and todo > 0 and evaluator is evaluate_design:
                warm_up_workers(client, m["base_params"],
                                m["solver_settings"] if settings is None else settings,
                                timeout)
            bar = stack.enter_context(_progress(todo, progress))
            while True:
                if pending:
                    work = pending.pop(0)
                    plan = BatchPlan.from_dict(work.read_plan())
                    if plan.space_hash != m["space_hash"]:
                        raise GenerationError(f"{work.plan_path} was planned in another "
                                              f"design space ({plan.space_hash}); delete it")
                    log.info("batch %05d: resuming (%d designs planned)", work.k, plan.n)
                else:
                    if max_batches is not None and len(result.batches) >= max_batches:
                        break
                    need_test = n_test - m.get("n_boundary_test", 0)
                    if count >= n_train and need_test <= 0:
                        break
                    k = max(store.batch_files(directory), default=-1) + 1
                    ids, values = store.existing_designs(directory, space.names)
                    if count >= n_train:    # the training designs are there: the test set
                        plan = plan_boundary_test(space, m["seed"], k,
                                                  min(m["batch_size"], need_test), ids,
                                                  m["boundary"]["p_bound"])
                    else:
                        size = min(m["batch_size"], n_train - count)
                        plan = (planner or lhs_planner)(space, m, k, size, values, ids)
                    work = store.Work(directory, k)
                    work.write_plan(plan.to_dict())
                    log.info("batch %05d: planned %d designs by %s (seed %d, CD discrepancy "
                             "%.4g, min distance %.3g)", k, plan.n, plan.rule["rule"],
                             plan.seed, plan.figures["discrepancy_cd"],
                             plan.figures["min_distance"] or float("nan"))
                rec = _run_batch(directory, space, m, plan, work, client, evaluator,
                                 settings, bar, on_result, result, timeout)
                m["batches"].append(rec)
                m = reconcile(directory, m)
                work.remove()
                count = m["n_designs"]
                result.batches.append(plan.batch)
                log.info("batch %05d: written, %d designs (%d ok, %d failed) in %.1f s",
                         plan.batch, rec["n"], rec["n_ok"], rec["n_failed"], rec["wall_s"])
        result.n_after = count + m.get("n_boundary_test", 0)
        result.wall_s = time.perf_counter() - t_start
        return result


def lhs_planner(space: DesignSpace, m: dict, k: int, n: int, values, ids) -> BatchPlan:
    """The default planner: the space-filling Latin hypercube of ``sample.plan_batch``,
    with the manifest's boundary share of the batch on the faces and corners."""
    b = m.get("boundary") or {}
    return plan_batch(space, m["seed"], k, n, values, ids,
                      boundary_share=float(b.get("train_share", 0.0)),
                      p_bound=float(b.get("p_bound", BOUNDARY_P)))


FIGURES = ("discrepancy_cd", "min_distance", "min_distance_to_existing",
           "dataset_discrepancy_cd", "dataset_min_distance")
"""Space-filling figures of a batch record (``sample.plan_batch``)."""


def replan(space: DesignSpace, rec: dict) -> BatchPlan:
    """The designs of a written batch drawn again from its record: ``plan_batch`` drew
    them as ``latin_hypercube(d, n, seed)`` with the batch seed it records; an adaptive
    batch (chosen by a model) keeps its designs' values in the record. The ids are
    checked against the ones the manifest kept (a different scipy could draw others)."""
    x = (np.asarray(rec["values"], float) if rec.get("values") is not None else
         space.from_unit(latin_hypercube(space.d, int(rec["n"]), int(rec["seed"]))))
    ids = [sample_id(dict(zip(space.names, row)), space.names) for row in x]
    if rec.get("sample_ids") is not None and list(rec["sample_ids"]) != ids:
        raise GenerationError(f"batch {rec['batch']:05d}: its seed no longer draws the designs "
                              "the manifest lists (another scipy?); it cannot be repaired here")
    return BatchPlan(int(rec["batch"]), int(rec["seed"]), int(rec.get("draw", 0)), space.hash,
                     list(space.names), ids, [[float(v) for v in row] for row in x],
                     {k: rec[k] for k in FIGURES if k in rec},
                     dict(rec.get("sampling") or LHS_RULE))


def repair(directory: str | Path, scheduler: str | None = None, n_workers: int | None = None,
           progress: bool | None = None, client=None, inline: bool = False,
           evaluator=evaluate_design) -> list[dict]:
    """Re-label exactly the designs of every damaged or missing batch file of
    ``directory`` (``store.verify``): the batch's designs are drawn again from its seed
    (``replan``) and labelled on the data set's pinned base parameters and solver
    settings, so a repeatable label comes back as it was. The damaged file is moved to
    ``_damaged-<name>`` (invisible to readers) and deleted once the batch is re-written;
    a killed repair resumes from its journal. Returns the problems repaired."""
    directory = Path(directory)
    with store.lock(directory, what=f"repair {directory}"):
        m = store.read_manifest(directory)
        space = DesignSpace.from_manifest(m, source=str(store.manifest_path(directory)))
        bad = [p for p in store.verify(directory, m) if p["problem"] != "unlisted"]
        if not bad:
            return []
        recs = {b["batch"]: b for b in m["batches"]}
        plans = [(p, replan(space, recs[p["batch"]])) for p in bad]
        result = GenerateResult(directory, m["n_designs"], m["n_designs"])
        with contextlib.ExitStack() as stack:
            if client is None and not inline:
                client = stack.enter_context(dask_client(scheduler, n_workers))
            bar = stack.enter_context(_progress(sum(pl.n for _, pl in plans), progress))
            for p, plan in plans:
                path = Path(p["file"])
                aside = directory / f"_damaged-{path.name}"
                if path.exists():
                    os.replace(path, aside)
                work = store.Work(directory, plan.batch)
                if not work.plan_path.exists():
                    work.write_plan(plan.to_dict())
                log.info("batch %05d: %s; re-labelling its %d designs", plan.batch,
                         p["problem"], plan.n)
                rec = _run_batch(directory, space, m, plan, work, client, evaluator, None,
                                 bar, None, result)
                m["batches"] = [rec if b["batch"] == plan.batch else b for b in m["batches"]]
                store.write_manifest(directory, m)
                work.remove()
                aside.unlink(missing_ok=True)
        reconcile(directory, m)
        return bad


def _work_ahead(pending, count, n, batch_size, max_batches, n_test: int = 0,
                target: int = 0) -> tuple[int, int]:
    """(evaluations, batches) this call will make: the batches in progress, then new ones
    up to ``n`` training designs, then the boundary test batches up to ``target``."""
    evals = batches = 0
    for w in pending:
        plan = w.read_plan()
        ids = plan["sample_ids"]
        evals += len(set(ids) - set(w.records()))
        if is_test_batch(plan):
            n_test += len(ids)
        else:
            count += len(ids)
        batches += 1
    while count < n and (max_batches is None or batches < max_batches):
        size = min(batch_size, n - count)
        evals += size
        count += size
        batches += 1
    while n_test < target and (max_batches is None or batches < max_batches):
        size = min(batch_size, target - n_test)
        evals += size
        n_test += size
        batches += 1
    return evals, batches


class _NoBar:
    def update(self, k=1):
        pass

    def set_postfix_str(self, s, refresh=True):
        pass


@contextlib.contextmanager
def _progress(total: int, enabled: bool | None):
    """A tqdm bar (designs done, failures, ETA) on stderr; off when not a terminal."""
    import sys
    from tqdm import tqdm
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        yield _NoBar()
        return
    with tqdm(total=total, unit="design", dynamic_ncols=True, smoothing=0.1) as bar:
        yield bar


def _run_batch(directory, space, m, plan, work, client, evaluator, settings, bar,
               on_result, result, timeout: DesignTimeout | None = None) -> dict:
    """Evaluate the designs of ``plan`` the journal lacks, then write the batch file."""
    t0 = time.perf_counter()
    started = store.now()
    base = m["base_params"]
    settings = m["solver_settings"] if settings is None else settings
    done = work.records()
    todo = [i for i, sid in enumerate(plan.sample_ids) if sid not in done]
    failed = sum(1 for sid in plan.sample_ids if done.get(sid, {}).get("status") == "failed")

    def record(sid, rec):
        nonlocal failed
        rec = dict(rec, sample_id=sid)
        work.append(rec)
        done[sid] = rec
        result.evaluated += 1
        if rec["status"] == "failed":
            failed += 1
            result.failed += 1
            log.debug("batch %05d: design %s failed: %s", plan.batch, sid, rec["error"])
        bar.set_postfix_str(f"batch {plan.batch}, failed {failed}", refresh=False)
        bar.update(1)
        if on_result is not None:
            on_result(plan.batch, sid, rec)

    if client is None:  # inline
        for i in todo:
            record(plan.sample_ids[i],
                   evaluator(space.changes_for(plan.design(i)), base, settings))
    elif todo:
        if timeout is not None:
            timeout.start_batch()
        run_on_dask(client, plan, space, todo, base, settings, evaluator, record,
                    None if timeout is None or timeout.fixed_s == 0 else timeout)
    missing = [sid for sid in plan.sample_ids if sid not in done]
    if missing:
        raise GenerationError(f"batch {plan.batch}: {len(missing)} designs have no result")
    rows = []
    for i, sid in enumerate(plan.sample_ids):
        r = done[sid]
        rows.append({"sample_id": sid, **plan.design(i),
                     **{k: (np.nan if r.get(k) is None else float(r[k])) for k in CTQ_NAMES},
                     "status": r["status"], "error": r.get("error") or "",
                     "wall_s": float(r.get("wall_s") or 0.0), "batch": plan.batch})
    n_failed = sum(r["status"] == "failed" for r in rows)
    rec = {"batch": plan.batch, "file": store.batch_name(plan.batch), "n": plan.n,
           "n_ok": plan.n - n_failed, "n_failed": n_failed, "seed": plan.seed,
           "draw": plan.draw, **plan.figures, "sampling": plan.rule, "started": started, "finished": store.now(),
           "wall_s": time.perf_counter() - t0, "solver_settings": m["solver_settings"],
           "scheduler": None if client is None else client.scheduler.address,
           "design_timeout": timeout.record() if client is not None and timeout else None,
           "workers": sorted({w for sid in plan.sample_ids
                              if (w := done[sid].get("worker")) is not None}),
           **provenance()}
    path = store.write_batch(directory, plan.batch, rows, space.names, rec)
    # the manifest's copy also holds the file's checksum (``store.verify``) and the
    # designs' ids (``repair`` re-draws exactly these; an adaptive batch's values too)
    values = ({"values": plan.values} if plan.rule.get("rule") != LHS_RULE["rule"]
              or plan.rule.get("n_boundary") else {})
    return dict(rec, sample_ids=list(plan.sample_ids), sha256=store.file_sha256(path),
                **values)


