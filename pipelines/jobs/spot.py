"""The spot check: the full model at K new designs inside the data set's space and
absent from it, every model scored on them (``spot_check`` -> ``SpotCheck``), and the
full model on the paper's test data (table 4), on a Dask cluster (``run_full_model``)."""
from __future__ import annotations

import contextlib
import json
import logging
import time
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

import highfid
from dataset import store
from dataset.cluster import dask_client
from dataset.label import evaluate_design
from dataset.sample import plan_batch
from dataset.space import DesignSpace
from highfid.calibration import load_tests, table
from surrogate.data import CTQS
from surrogate.metrics import score_frame

from pipelines.jobs.evaluation import base_params, table4_rows

log = logging.getLogger("pipelines.jobs.spot")


@dataclass
class SpotCheck:
    """The full model at K new designs, and every model on them."""

    designs: pd.DataFrame          # sample_id + design parameters
    results: pd.DataFrame          # sample_id, status, error, CTQs, wall_s
    predictions: dict[str, pd.DataFrame]
    metrics: pd.DataFrame          # model, ctq, n, r2, rmse, mae, max_error, nrmse
    seed: int
    batch: int

    @property
    def ok(self) -> pd.DataFrame:
        return self.results[self.results.status == "ok"].reset_index(drop=True)


def spot_designs(dataset_dir, manifest: dict, k: int, seed: int | None = None):
    """(plan, space): ``k`` new Latin-hypercube designs inside the data set's space that
    repeat none of its designs (``dataset.sample.plan_batch`` against the store)."""
    space = DesignSpace.from_manifest(manifest, f"{dataset_dir}/_manifest.json")
    ids, values = store.existing_designs(dataset_dir, space.names)
    seed = manifest.get("seed", 0) if seed is None else seed
    batch = 1_000_000 + len(ids)     # never one of the data set's own batch indices
    plan = plan_batch(space, int(seed) + 7919, batch, k, values, ids)
    return plan, space


def run_full_model(jobs: list[tuple], workers: int | None = 2, scheduler: str | None = None,
                   client=None) -> list:
    """Run ``fn(*args)`` for each ``(fn, *args)`` on a Dask cluster (inline for one job)."""
    if not jobs:
        return []
    if client is None and len(jobs) == 1 and not scheduler:
        fn, *args = jobs[0]
        return [fn(*args)]
    with warnings.catch_warnings(), (contextlib.nullcontext(client) if client is not None
                                     else dask_client(scheduler,
                                                      min(workers or 2, len(jobs)))) as c:
        warnings.filterwarnings("ignore", message=r"Port \d+ is already in use")
        futs = [c.submit(fn, *args, pure=False) for fn, *args in jobs]
        return c.gather(futs)


def full_table4(manifest: dict, case_index: int):
    """The full model's (F-to-N, R-to-N) neutral pressures at table-4 case ``case_index``
    on the data set's base design (``highfid.calibration.table``)."""
    tc = load_tests()[case_index]
    prm = highfid.Params(base_params(manifest))
    try:
        row = table(prm, [tc])[0]
        return {"ok": True, "fn": row["model_f_to_n_psi"], "rn": row["model_r_to_n_psi"]}
    except Exception as exc:  # noqa: BLE001 - reported in the table, not fatal
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}"[:300]}


def spot_check(dataset_dir, manifest: dict, models: dict, k: int, seed: int | None = None,
               workers: int | None = 2, scheduler: str | None = None,
               with_table4: bool = True) -> tuple[SpotCheck, pd.DataFrame | None]:
    """Run the full model at ``k`` new designs (and, with ``with_table4``, at the two
    table-4 designs), then score every model of ``models`` on the new designs."""
    base = base_params(manifest)
    settings = manifest.get("solver_settings")
    jobs = []
    plan = None
    if k > 0:
        plan, space = spot_designs(dataset_dir, manifest, k, seed)
        jobs = [(evaluate_design, space.changes_for(plan.design(i)), base, settings)
                for i in range(plan.n)]
    n_spot = len(jobs)
    tests = load_tests() if with_table4 else []
    keys = [_table4_key(manifest, i) for i in range(len(tests))]
    todo4 = [i for i, k in enumerate(keys) if k not in _TABLE4_DONE]
    jobs += [(full_table4, manifest, i) for i in todo4]
    log.info("spot check: full model at %d new designs%s", n_spot,
             " and the table-4 designs" if tests else "")
    t0 = time.perf_counter()
    out = run_full_model(jobs, workers, scheduler)
    log.info("spot check: done in %.1f s", time.perf_counter() - t0)
    recs = out[:n_spot]
    fresh = dict(zip(todo4, out[n_spot:]))
    for i, r in fresh.items():
        if r["ok"]:
            _TABLE4_DONE[keys[i]] = r
    t4 = [fresh[i] if i in fresh else _TABLE4_DONE[keys[i]] for i in range(len(tests))]
    full = _full_table4_frame(tests, t4) if tests else None
    if plan is None:
        return None, full
    designs = pd.DataFrame(plan.values, columns=plan.names)
    designs.insert(0, "sample_id", plan.sample_ids)
    results = pd.DataFrame([{"sample_id": sid, "status": r["status"], "error": r["error"],
                             **{c: r.get(c) for c in CTQS}, "wall_s": r.get("wall_s")}
                            for sid, r in zip(plan.sample_ids, recs)])
    ok = results.status.to_numpy() == "ok"
    preds, metrics = {}, []
    Xok = designs.loc[ok, plan.names].reset_index(drop=True)
    Yok = results.loc[ok, list(CTQS)].astype(float).reset_index(drop=True)
    for name, m in models.items():
        if len(Xok):
            P = m.predict(Xok[m.space_.names])
            preds[name] = P
            metrics.append(score_frame(name, Yok, P))
    sc = SpotCheck(designs, results, preds,
                   pd.concat(metrics, ignore_index=True) if metrics else
                   pd.DataFrame(columns=["model", "ctq", "n", "r2", "rmse", "mae",
                                         "max_error", "nrmse"]),
                   plan.seed, plan.batch)
    return sc, full

_TABLE4_DONE: dict[str, dict] = {}
"""The full model's table-4 results already computed in this process, by design (the
simulator is deterministic and its code fixed once imported): a process that reports
twice on one base design simulates it once."""


def _table4_key(manifest: dict, case_index: int) -> str:
    return json.dumps([base_params(manifest), manifest.get("solver_settings"), case_index],
                      sort_keys=True, default=str)


def _full_table4_frame(tests, results) -> pd.DataFrame:
    rows = []
    for tc, r in zip(tests, results):
        if r["ok"]:
            rows += table4_rows("full model", [tc], [r["fn"]], [r["rn"]])
        else:
            rows.append({"model": "full model", "case": tc.case,
                         "pump_speed_rpm": tc.pump_speed_rpm,
                         "load_pressure_psi": tc.load_pressure_psi,
                         "test_avg_psi": tc.test_avg_psi, "fn_psi": np.nan,
                         "rn_psi": np.nan, "fn_error_pct": np.nan, "rn_error_pct": np.nan,
                         "extrapolated": False, "outside": "", "error": r["error"]})
    return pd.DataFrame(rows)
