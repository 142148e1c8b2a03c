"""Labelling one planned batch: the designs its journal lacks evaluated (inline or on
Dask, each result journalled as it arrives), then the batch file written with its
record; and what a generation or repair run counts (``GenerateResult``).
"""
from __future__ import annotations

import contextlib
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from highfid import CTQ_NAMES

from . import store
from .cluster import DesignTimeout, GenerationError, run_on_dask
from .provenance import provenance
from .sample import LHS_RULE

log = logging.getLogger("dataset.generate")


@dataclass
class GenerateResult:
    """What a run of ``generate`` (or ``repair``) did, and the data set it left.

    Attributes
    ----------
    directory : Path
        The data set.
    n_before, n_after : int
        Designs in all (ok and failed, the boundary test set among them) before and
        after the run.
    batches : list of int
        The batches this run wrote.
    evaluated, failed : int
        Designs this run evaluated, and of them those that failed.
    wall_s : float
        Wall time of the run [s].
    n_designs, n_ok, n_failed : int
        The data set's training and held-out designs after the run, ok and failed.
    n_boundary_test, n_boundary_test_failed : int
        Its boundary test designs after the run, and the failed ones among them.
    n_batches : int
        Its batches after the run.
    test_share : float
        The share of all designs its boundary test set aims at (manifest ``boundary``).
    """
    directory: Path
    n_before: int
    n_after: int
    batches: list[int] = field(default_factory=list)
    evaluated: int = 0
    failed: int = 0
    wall_s: float = 0.0
    n_designs: int = 0
    n_ok: int = 0
    n_failed: int = 0
    n_boundary_test: int = 0
    n_boundary_test_failed: int = 0
    n_batches: int = 0
    test_share: float = 0.0

    @property
    def nothing_to_do(self) -> bool:
        """Whether the run wrote no batch."""
        return not self.batches

    def count(self, m: dict, test_share: float) -> "GenerateResult":
        """This result with the counts of manifest ``m`` (reconciled with the files)."""
        self.n_designs, self.n_ok, self.n_failed = m["n_designs"], m["n_ok"], m["n_failed"]
        self.n_boundary_test = m.get("n_boundary_test", 0)
        self.n_boundary_test_failed = m.get("n_boundary_test_failed", 0)
        self.n_batches, self.test_share = len(m["batches"]), test_share
        return self


class _NoBar:
    def update(self, k=1):
        pass

    def set_postfix_str(self, s, refresh=True):
        pass


@contextlib.contextmanager
def progress_bar(total: int, enabled: bool | None):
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


def label_batch(directory, space, m, plan, work, client, evaluator, settings, bar,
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
