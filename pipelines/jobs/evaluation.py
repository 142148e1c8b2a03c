"""The numbers of an evaluation: the loaded data set and its split (``Data``,
``load_data``; a model directory's own split, ``load_split_data``), the trained models
(``Trained``, ``load_trained``), and per model the held-out
metrics (``surrogate.metrics.score_frame``), the errors against the paper's test data
(table 4), prediction times and learning curves (``evaluate_models`` -> ``Evaluation``,
what the report shows)."""
from __future__ import annotations

import math
import time
import os
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

import highfid
from dataset.provenance import provenance
from dataset.repeat import ceiling_by_ctq, summarise
from highfid.calibration import load_tests
from highfid.specs import ParameterError
from surrogate.conformal import MIN_CALIBRATION
from dataset import store
from surrogate.data import Dataset, dataset_from_rows, hash_order
from surrogate.metrics import predict_time, score_frame

from pipelines.tracking import store as tracking
from pipelines.jobs.learning import COLUMNS as LEARNING_COLUMNS, learning_curve
from pipelines.tracking.model_dir import SPLIT_FILE, read_split


def mean_nrmse(table: pd.DataFrame) -> float:
    """Mean of ``nrmse`` over the CTQs of a score table."""
    return float(table["nrmse"].mean())


def worse_nrmse(*nrmse):
    """The score rule of the champion and of the registry: of a model's NRMSE on each
    test set (inside the space, on its faces and corners), the worse, i.e. the larger
    (NaN, a constant CTQ, propagates). Scalars or aligned arrays.

    >>> float(worse_nrmse(0.01, 0.03))
    0.03
    """
    return np.maximum.reduce([np.asarray(v, float) for v in nrmse])


def champion_score(interior: pd.DataFrame, boundary: pd.DataFrame | None) -> float:
    """The registry's score (``tracking.SCORE``, lower is better): the mean over the CTQs
    of ``worse_nrmse`` of the interior and the boundary NRMSE (the interior alone when
    the data set has no boundary test set)."""
    if boundary is None or not len(boundary):
        return mean_nrmse(interior)
    b = boundary.set_index("ctq")["nrmse"]
    i = interior.set_index("ctq")["nrmse"]
    return float(worse_nrmse(i, b.reindex(i.index)).mean())


def calibration_mask(sample_ids, eligible=None, seed: int = 0) -> np.ndarray | None:
    """The calibration half of held-out designs (``eligible``; default all): the first
    half in a hash order of their ids of its own, or None when they are fewer than
    2 x ``surrogate.conformal.MIN_CALIBRATION`` (then every one of them is a test design
    and the models stay uncalibrated)."""
    ids = list(sample_ids)
    ok = np.ones(len(ids), bool) if eligible is None else np.asarray(eligible, bool)
    if ok.sum() < 2 * MIN_CALIBRATION:
        return None
    order = [i for i in hash_order(ids, seed + 7919) if ok[i]]
    mask = np.zeros(len(ids), bool)
    mask[order[:len(order) // 2]] = True
    return mask


# --- data ----------------------------------------------------------------------------------
@dataclass
class Data:
    """A loaded data set, its manifest and the shared split."""

    ds: object                   # surrogate.data.Dataset (usable rows)
    manifest: dict
    test_mask: np.ndarray
    digest: str
    boundary: object | None = None
    """The boundary test set (``read_dataset(..., part="test")``), never trained on."""
    calib_mask: np.ndarray | None = None
    """The calibration half of the held-out designs (``calibration_mask``), or None."""
    boundary_calib_mask: np.ndarray | None = None

    @property
    def train(self):
        return self.ds.subset(~self.test_mask)

    @property
    def test(self):
        """The interior test designs: held out, and not the calibration half."""
        keep = self.test_mask if self.calib_mask is None else self.test_mask & ~self.calib_mask
        return self.ds.subset(keep)

    @property
    def calibration(self):
        return None if self.calib_mask is None else self.ds.subset(self.calib_mask)

    @property
    def boundary_test(self):
        if self.boundary is None:
            return None
        if self.boundary_calib_mask is None:
            return self.boundary
        return self.boundary.subset(~self.boundary_calib_mask)

    @property
    def boundary_calibration(self):
        if self.boundary is None or self.boundary_calib_mask is None:
            return None
        return self.boundary.subset(self.boundary_calib_mask)

    def calibration_sets(self) -> dict:
        """Set name -> Dataset of the designs intervals are calibrated and champions
        chosen on: the calibration halves, else (too few) the test designs themselves."""
        out = {"interior": self.calibration if self.calibration is not None else self.test}
        b = self.boundary_calibration if self.boundary_calibration is not None \
            else self.boundary_test
        if b is not None:
            out["boundary"] = b
        return out

    def describe(self) -> dict:
        m = self.manifest
        return {"path": os.path.abspath(self.ds.path), "digest": self.digest,
                "n_rows": int(self.ds.n_rows), "n_usable": int(len(self.ds.X)),
                "n_failed": int(self.ds.n_failed), "n_train": int((~self.test_mask).sum()),
                "n_heldout": int(self.test_mask.sum()),
                "n_interior_test": int(len(self.test.X)),
                "n_calibration": 0 if self.calib_mask is None else int(self.calib_mask.sum()),
                "n_boundary": 0 if self.boundary is None else int(len(self.boundary.X)),
                "n_boundary_test": 0 if self.boundary is None else
                int(len(self.boundary_test.X)),
                "boundary": m.get("boundary"), "space_name": m.get("space_name"),
                "space_hash": m.get("space_hash"), "seed": m.get("seed"),
                "n_parameters": len(self.ds.space.names),
                "git_commit": m.get("git_commit"), "git_dirty": m.get("git_dirty"),
                "created": m.get("created"), "updated": m.get("updated"),
                "full_model_s_per_design": self.full_model_s()}

    def full_model_s(self) -> float | None:
        w = self.ds.wall_s
        return None if w is None or not len(w) else float(w.mean())


def read_dataset(dataset_dir, require_settled: bool = False,
                 part: str = "train") -> Dataset | None:
    """The usable rows of a data-set directory as the surrogates learn from them: the
    one reader of the store (``dataset.store.read_manifest``, ``load_dataset``) and the
    one view of its rows (``surrogate.data.dataset_from_rows``). ``part`` 'test': the
    boundary test set (None when it has none)."""
    return _datasets(dataset_dir, require_settled, (part,))[1][0]


def _datasets(dataset_dir, require_settled: bool, parts) -> tuple[dict, list]:
    """(manifest, [Dataset of each of ``parts``]) from one read of the directory."""
    manifest = store.read_manifest(dataset_dir)
    rows = store.load_dataset(dataset_dir, status=None)
    return manifest, [dataset_from_rows(rows, manifest, str(dataset_dir), require_settled, p)
                      for p in parts]


def load_data(dataset_dir, test_fraction: float = 0.2, split_seed: int = 0,
              require_settled: bool = False) -> Data:
    """The data set, its boundary test set and the shared split, from one read."""
    manifest, (ds, edge) = _datasets(dataset_dir, require_settled, ("train", "test"))
    mask = ds.heldout_mask(test_fraction, split_seed)
    return Data(ds, manifest, mask, tracking.digest_of(tracking.dataset_frame(ds)), edge,
                calibration_mask(ds.sample_id, mask, split_seed),
                None if edge is None else calibration_mask(edge.sample_id, None, split_seed))


def base_params(manifest: dict) -> dict:
    """The data set's base design (pinned in its manifest; the nominal one otherwise)."""
    return dict(manifest.get("base_params") or highfid.Params.nominal().to_dict())


@dataclass
class Trained:
    name: str
    model: object
    fit_s: float
    dir: str
    run_id: str | None = None
    model_uri: str | None = None


def rom_fit_report(model) -> dict | None:
    """The fitted coefficients of a reduced model (itself, or the prior of a hybrid):
    group -> {coefficients, stderr, ci95, at_bound, ...}; None for other models."""
    rom = model if getattr(model, "name", "") == "rom" else getattr(model, "rom_", None)
    return getattr(rom, "fit_report_", None) if rom is not None else None


# --- evaluate ------------------------------------------------------------------------------
@dataclass
class Evaluation:
    """Everything the report shows. ``evaluate_models`` fills in the scores; the
    registry's decisions (``models``: version, champion; ``pipelines.jobs.mlflow_log``), the
    spot check, the full model on table 4, the batches and the history are added by the
    stages that produce them (``pipelines.jobs.stages.report_stage``)."""

    dataset: dict
    heldout: pd.DataFrame                      # sample_id, X, Y of the held-out designs
    predictions: dict[str, pd.DataFrame]       # model -> held-out predictions
    metrics: pd.DataFrame                      # model, ctq, n, r2, rmse, mae, max_error, nrmse
    table4: pd.DataFrame                       # model rows on the paper's test data
    timing: pd.DataFrame                       # model, fit_s, predict_us_per_design, ...
    learning: pd.DataFrame                     # pipelines.jobs.learning.COLUMNS
    models: dict[str, dict] = field(default_factory=dict)   # model -> run, version, params
    spot: object | None = None                 # pipelines.jobs.spot.SpotCheck
    full_table4: pd.DataFrame | None = None    # the full model on the paper's test data
    commit: dict = field(default_factory=dict)
    batches: list[dict] = field(default_factory=list)   # the data set's batch records
    history: list[dict] = field(default_factory=list)   # pipelines.reports.history lines
    boundary_metrics: pd.DataFrame | None = None  # the same scores on the boundary test set
    worst: pd.DataFrame | None = None          # the worst boundary designs per model, CTQ
    choice: pd.DataFrame | None = None         # the champion's per-CTQ choice table
    pool: pd.DataFrame | None = None           # model, ctq, class, inside, n: the band on
    #                                            the designs that calibrated it (calibration_pool)
    peer: dict = field(default_factory=dict)   # peer -> class, params: scored, not saved

    def both_sets(self) -> pd.DataFrame:
        """model, ctq, then r2 / rmse / max_error / coverage95 inside the space
        (``interior_*``) and on its boundary (``boundary_*``, NaN without a test set)."""
        keys = ["r2", "rmse", "max_error", "coverage95", "n"]
        a = self.metrics[["model", "ctq", *keys]].rename(
            columns={k: f"interior_{k}" for k in keys})
        if self.boundary_metrics is None:
            for k in keys:
                a[f"boundary_{k}"] = np.nan
            return a
        b = self.boundary_metrics[["model", "ctq", *keys]].rename(
            columns={k: f"boundary_{k}" for k in keys})
        return a.merge(b, on=["model", "ctq"], how="left")

    def all_table4(self) -> pd.DataFrame:
        """The full model's table-4 rows (when run) followed by every model's."""
        parts = [self.full_table4] if self.full_table4 is not None else []
        return pd.concat(parts + [self.table4], ignore_index=True)


def table4_designs(space_names, manifest: dict) -> tuple[list, pd.DataFrame]:
    """(test cases, designs): the data set's base design at each table-4 pump speed and
    load pressure, in the model's design parameters."""
    base = base_params(manifest)
    tests = load_tests()
    rows = []
    for tc in tests:
        d = {n: float(base[n]) for n in space_names}
        d["pump_speed_rpm"], d["load_pressure_psi"] = tc.pump_speed_rpm, tc.load_pressure_psi
        rows.append(d)
    return tests, pd.DataFrame(rows, columns=list(space_names))


def table4_rows(label: str, tests, fn, rn, outside=None) -> list[dict]:
    """Rows of the test-data table; ``outside[i]`` lists the design parameters of case
    ``i`` that lie outside the model's trained space (extrapolated when not empty)."""
    rows = []
    for i, tc in enumerate(tests):
        f, r = float(fn[i]), float(rn[i])
        rows.append({"model": label, "case": tc.case, "pump_speed_rpm": tc.pump_speed_rpm,
                     "load_pressure_psi": tc.load_pressure_psi, "test_avg_psi": tc.test_avg_psi,
                     "fn_psi": f, "rn_psi": r,
                     "fn_error_pct": 100.0 * (f / tc.test_avg_psi - 1.0),
                     "rn_error_pct": 100.0 * (r / tc.test_avg_psi - 1.0),
                     "extrapolated": bool(outside[i]) if outside is not None else False,
                     "outside": ", ".join(outside[i]) if outside is not None else ""})
    return rows


def surrogate_table4(name: str, model, manifest: dict) -> list[dict]:
    """A model's neutral pressures at the table-4 designs (extrapolating where a pump
    speed lies outside the trained space, flagged)."""
    space = model.space_
    tests, X = table4_designs(space.names, manifest)
    P = model.predict(X, extrapolate=True)
    mask = space.outside(X[space.names].to_numpy())
    outside = [[n for n, o in zip(space.names, row) if o] for row in mask]
    return table4_rows(name, tests, P["neutral_pressure_fn_psi"], P["neutral_pressure_rn_psi"],
                       outside)


def timing_of(model, space, n: int = 1024, seed: int = 0, repeats: int = 3) -> dict:
    """Prediction time (``surrogate.metrics.predict_time``): per design in a batch of
    ``n`` designs spread over the space, and the latency of one design."""
    per_design, one = predict_time(model, uniform_designs(space, n, seed), repeats)
    return {"predict_us_per_design": per_design * 1e6, "predict_ms_one_design": one * 1e3}


def uniform_designs(space, n: int, seed: int = 0) -> pd.DataFrame:
    """``n`` random designs inside a model's space (``surrogate.space.InputSpace``),
    uniform on each dimension's scale."""
    u = np.random.default_rng(seed).random((n, len(space.dims)))
    return pd.DataFrame(space.from_unit(u), columns=space.names)


WORST_PER_CTQ = 3
"""Worst boundary designs listed per model and CTQ (``worst_designs``)."""


def corner_of(space, x: np.ndarray, rtol: float = 1e-6) -> str:
    """Which bounds a design sits on: 'name=lo, name=hi, ...' (the corner it is in)."""
    parts = []
    for d, v in zip(space.dims, x):
        span = max(d.hi - d.lo, 1e-300)
        if abs(v - d.lo) <= rtol * span:
            parts.append(f"{d.name}=lo")
        elif abs(v - d.hi) <= rtol * span:
            parts.append(f"{d.name}=hi")
    return ", ".join(parts)


def worst_designs(name: str, edge, P: pd.DataFrame, k: int = WORST_PER_CTQ) -> list[dict]:
    """The ``k`` boundary test designs of largest |error| per CTQ, with where they sit."""
    rows = []
    for c in edge.Y.columns:
        err = P[c].to_numpy(float) - edge.Y[c].to_numpy(float)
        for i in np.argsort(-np.abs(err))[:k]:
            rows.append({"model": name, "ctq": c, "sample_id": edge.sample_id.iloc[i],
                         "full_model": float(edge.Y[c].iloc[i]), "predicted": float(P[c].iloc[i]),
                         "error": float(err[i]),
                         "std": float(P[f"{c}_std"].iloc[i]) if f"{c}_std" in P else np.nan,
                         "on_bounds": corner_of(edge.space, edge.X.iloc[i].to_numpy(float))})
    return rows


def calibration_pool(trained: dict[str, Trained]) -> pd.DataFrame:
    """Per model, CTQ and class of design (interior, boundary) the designs that calibrated
    its 95 % band (out-of-fold training designs and the calibration halves,
    ``pipelines.jobs.training.calibrate_interval``) and how many of them lie inside it;
    ``finite`` is False where the class had too few designs for the conformal rank (its
    band is unbounded there)."""
    rows = []
    for name, t in trained.items():
        iv = getattr(t.model, "interval_", None)
        if not iv or "inside" not in iv:
            continue
        for k, n in iv["n"].items():
            for c, q in (iv["quantile"].get(k) or {}).items():
                rows.append({"model": name, "ctq": c, "class": k, "n": int(n),
                             "inside": int(iv["inside"][k][c]),
                             "finite": bool(np.isfinite(q))})
    return pd.DataFrame(rows, columns=["model", "ctq", "class", "n", "inside", "finite"])


def with_peer(trained: dict[str, Trained], data: Data) -> dict[str, Trained]:
    """``trained`` and the off-the-shelf peer (``surrogate.peer.SklearnGP``) fitted here on
    the same training designs: scored in every report, never saved or registered."""
    from surrogate.peer import PEER_NAME, SklearnGP
    t0 = time.perf_counter()
    peer = SklearnGP().fit(data.train.X, data.train.Y, space=data.ds.space)
    return {**trained, PEER_NAME: Trained(PEER_NAME, peer, time.perf_counter() - t0, "")}


def evaluate_models(trained: dict[str, Trained], data: Data, fractions=(),
                    repeat: str | None = None, peer: bool = True) -> Evaluation:
    """Held-out metrics (interior test designs and the boundary test set), table-4
    errors, timings and learning curves of every model: the one scoring of ``hst
    evaluate``, ``hst report``, ``hst run`` and the scheduled pipeline. ``repeat``: pairs
    CSV of ``hst dataset repeat``, the interior metrics get each CTQ's R^2 ceiling.
    ``peer``: score scikit-learn's GP beside them (``with_peer``)."""
    from surrogate.peer import PEER_NAME
    if peer:
        trained = with_peer(trained, data)
    test = data.test
    edge = data.boundary_test
    heldout = pd.concat([test.sample_id.rename("sample_id"), test.X, test.Y], axis=1)
    preds, metrics, t4, timing, learning = {}, [], [], [], []
    bmetrics, worst = [], []
    full_s = data.full_model_s()
    for name, t in trained.items():
        m = t.model
        P = m.predict(test.X, return_std=m.supports_std)
        preds[name] = P
        metrics.append(score_frame(name, test.Y, P))
        if edge is not None:
            PB = m.predict(edge.X, return_std=m.supports_std)
            bmetrics.append(score_frame(name, edge.Y, PB))
            worst += worst_designs(name, edge, PB)
        t4 += surrogate_table4(name, m, data.manifest)
        tm = timing_of(m, m.space_)
        tm.update(model=name, fit_s=t.fit_s, full_model_s_per_design=full_s,
                  speedup=(full_s / (tm["predict_us_per_design"] * 1e-6)) if full_s else None)
        timing.append(tm)
        if fractions and name != "champion":
            learning.append(learning_curve(name, m, data, fractions))
    timing_df = pd.DataFrame(timing)[["model", "fit_s", "predict_us_per_design",
                                      "predict_ms_one_design", "full_model_s_per_design",
                                      "speedup"]]
    ev = Evaluation(
        dataset=data.describe(), heldout=heldout, predictions=preds,
        metrics=pd.concat(metrics, ignore_index=True), table4=pd.DataFrame(t4),
        timing=timing_df,
        learning=(pd.concat(learning, ignore_index=True) if learning else
                  pd.DataFrame(columns=LEARNING_COLUMNS)),
        models={n: {"class": type(t.model).__name__, "params": t.model.get_params(),
                    "dir": t.dir, "run_id": t.run_id, "model_uri": t.model_uri,
                    "version": None, "champion": False,
                    "rom_fit": rom_fit_report(t.model)}
                for n, t in trained.items() if n != PEER_NAME},
        peer={n: {"class": type(t.model).__name__, "params": t.model.get_params(),
                  "fit_s": t.fit_s} for n, t in trained.items() if n == PEER_NAME},
        commit=provenance(),
        boundary_metrics=pd.concat(bmetrics, ignore_index=True) if bmetrics else None,
        worst=pd.DataFrame(worst) if worst else None,
        choice=(pd.DataFrame(trained["champion"].model.scores_)
                if "champion" in trained else None),
        pool=calibration_pool(trained))
    if repeat:
        ev.metrics["r2_ceiling"] = ev.metrics["ctq"].map(r2_ceilings(repeat, test.Y))
    return ev



# --- the split and the models of a model directory ----------------------------------------


def load_split_data(dataset_dir, models_dir) -> Data:
    """The data set of a model directory with the split its models were trained on: the
    held-out and calibration designs are the ones ``MODELDIR/split.json`` lists (a data set
    grown since keeps them; its new designs are neither), read once."""
    split = read_split(models_dir)
    data = load_data(dataset_dir, split["test_fraction"], split["split_seed"],
                     split.get("require_settled", False))
    ids = data.ds.sample_id
    test = ids.isin(set(split["test_ids"])).to_numpy()
    if test.sum() != len(split["test_ids"]):
        raise ValueError(f"data set {dataset_dir!r} holds {int(test.sum())} of the "
                         f"{len(split['test_ids'])} held-out designs of "
                         f"{os.path.join(models_dir, SPLIT_FILE)} (trained on "
                         f"{split['dataset']}); evaluate on the data set the models were "
                         "trained on")
    data.test_mask = test
    if "calibration_ids" in split:
        calib = ids.isin(set(split["calibration_ids"])).to_numpy()
        data.calib_mask = calib if calib.any() else None
    return data


def load_trained(models_dir, names=None) -> dict[str, Trained]:
    """The saved models of ``models_dir`` (``names``, default every saved one), in the
    registry's order; their runs are attached by ``pipelines.jobs.mlflow_log.attach_runs``."""
    from surrogate.registry import SAVED_NAMES, load_model

    from pipelines.tracking.model_dir import check_complete
    check_complete(models_dir)              # a whole directory, one training
    names = list(SAVED_NAMES) if names is None else list(names)
    out = {}
    for name in names:
        d = os.path.join(models_dir, name)
        if os.path.isfile(os.path.join(d, "model.json")):
            out[name] = Trained(name, load_model(d), math.nan, d)
    if not out:
        raise ValueError(f"no trained model {'/'.join(names)} in {str(models_dir)!r}: run "
                         "`hst train` first")
    return out


def r2_ceilings(pairs_csv: str, Y) -> dict:
    """CTQ -> R^2 ceiling on the held-out CTQs ``Y`` from the label noise of the pairs."""
    if not os.path.isfile(pairs_csv):
        raise ParameterError("repeat", f"= {pairs_csv!r}: no such file (write it with "
                             "`hst dataset repeat --out`)")
    pairs = pd.read_csv(pairs_csv)
    missing = [c for c in Y.columns if c not in pairs or f"{c}_tight" not in pairs]
    if missing:
        raise ParameterError("repeat", f"= {pairs_csv!r} is not a file of `hst dataset "
                             f"repeat`: no {missing[0]} / {missing[0]}_tight columns")
    return ceiling_by_ctq(summarise(pairs, Y))
