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

The data set opened for a run (its manifest made or checked, the boundary block,
``reconcile``) is ``opening``; labelling one batch ``batch``; ``repair`` is ``repair``;
this module holds the run and names the others' public parts.
"""
from __future__ import annotations

import contextlib
import logging
import time
from pathlib import Path

import numpy as np

from highfid.specs import ParameterError

from . import store
from .batch import GenerateResult, label_batch, progress_bar
from .opening import (BOUNDARY_SHARE, BOUNDARY_TEST_SHARE, DEFAULT_BATCH_SIZE,  # noqa: F401
                    boundary_record, boundary_test_share, design_targets, open_dataset,
                    project_boundary, reconcile)
from .repair import FIGURES, repair, replan  # noqa: F401
from .cluster import DesignTimeout, GenerationError, dask_client, warm_up_workers
from .label import evaluate_design
from .sample import BOUNDARY_P, BatchPlan, is_test_batch, plan_batch, plan_boundary_test
from .space import DesignSpace

log = logging.getLogger("dataset.generate")

MAX_DESIGNS = 1_000_000
MAX_BATCH_SIZE = 100_000
TIMEOUT_FACTOR = 20.0
"""Default per-design wall-clock limit: this many times the typical design time measured
in the run itself (``cluster.DesignTimeout``). The slowest designs of the default space
take about 5.5 times the nominal design's time (a slow creep lengthens the neutral
window); 20 leaves room for the machine's load to change after the measurement."""


def _check_int(name: str, value, lo: int, hi: int) -> int:
    """``value`` as an int in [lo, hi]; otherwise a ``ParameterError`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or not lo <= value <= hi:
        raise ParameterError(name, f"= {value!r} is out of range: an integer in [{lo}, {hi}]")
    return int(value)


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
    n = _check_int("n", n, 1, MAX_DESIGNS)
    if batch_size is not None:
        batch_size = _check_int("batch_size", batch_size, 1, MAX_BATCH_SIZE)
    if seed is not None:
        seed = _check_int("seed", seed, 0, 2**63 - 1)
    if n_workers is not None:
        n_workers = _check_int("n_workers", n_workers, 1, 4096)
    if max_batches is not None:
        max_batches = _check_int("max_batches", max_batches, 0, MAX_DESIGNS)
    if design_timeout is not None and not (0.0 <= float(design_timeout) <= 86400.0):
        raise ParameterError("design_timeout", f"= {design_timeout!r} is out of range: 0 "
                             "(off) to 86400 s")
    if not (2.0 <= float(timeout_factor) <= 1000.0):
        raise ParameterError("timeout_factor", f"= {timeout_factor!r} is out of range: 2 to "
                             "1000")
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
                + "; repair them first (``repair``, `hst dataset repair`)")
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
            return result.count(m, boundary_test_share(m.get("boundary")))
        timeout = DesignTimeout(fixed_s=None if design_timeout is None else
                                float(design_timeout), factor=float(timeout_factor))
        with contextlib.ExitStack() as stack:
            if client is None and not inline and todo > 0:
                client = stack.enter_context(dask_client(scheduler, n_workers))
            if client is not None and todo > 0 and evaluator is evaluate_design:
                warm_up_workers(client, m["base_params"],
                                m["solver_settings"] if settings is None else settings,
                                timeout)
            bar = stack.enter_context(progress_bar(todo, progress))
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
                rec = label_batch(directory, space, m, plan, work, client, evaluator,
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
        return result.count(m, boundary_test_share(m.get("boundary")))


def lhs_planner(space: DesignSpace, m: dict, k: int, n: int, values, ids) -> BatchPlan:
    """The default planner: the space-filling Latin hypercube of ``sample.plan_batch``,
    with the manifest's boundary share of the batch on the faces and corners."""
    b = m.get("boundary") or {}
    return plan_batch(space, m["seed"], k, n, values, ids,
                      boundary_share=float(b.get("train_share", 0.0)),
                      p_bound=float(b.get("p_bound", BOUNDARY_P)))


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
