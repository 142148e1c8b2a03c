"""Repair of a data set: the designs of every damaged or missing batch file drawn again
from the batch's record and labelled again on the data set's pinned base design and
solver settings.
"""
from __future__ import annotations

import contextlib
import logging
import os
from pathlib import Path

import numpy as np

from . import store
from .batch import GenerateResult, label_batch, progress_bar
from .opening import reconcile
from .cluster import GenerationError, dask_client
from .label import evaluate_design
from .sample import LHS_RULE, BatchPlan, latin_hypercube
from .space import DesignSpace, sample_id

log = logging.getLogger("dataset.generate")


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
            bar = stack.enter_context(progress_bar(sum(pl.n for _, pl in plans), progress))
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
                rec = label_batch(directory, space, m, plan, work, client, evaluator, None,
                                 bar, None, result)
                m["batches"] = [rec if b["batch"] == plan.batch else b for b in m["batches"]]
                store.write_manifest(directory, m)
                work.remove()
                aside.unlink(missing_ok=True)
        reconcile(directory, m)
        return bad
