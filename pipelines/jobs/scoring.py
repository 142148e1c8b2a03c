"""Scoring a models directory: the work of ``hst evaluate``.

The models of ``MODELDIR`` scored on the designs ``hst train`` held out
(``MODELDIR/split.json``), inside the space and on its faces and corners, with each
CTQ's R^2 ceiling from the label noise of ``hst dataset repeat`` when given; then the
scores logged into each model's MLflow run, the models registered and the champion rule
applied. A store that fails on the way does not lose the scores: the result says what
was done before it failed.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from pipelines.jobs.evaluation import Data, Evaluation


@dataclass
class ScoreOptions:
    """What ``score_directory`` scores.

    Parameters
    ----------
    dataset : str
        The data-set directory the models were trained on.
    models_dir : str
        The directory ``hst train`` wrote.
    names : list of str or None
        The models to score (None: every saved one).
    repeat : str or None
        CSV of ``hst dataset repeat --out``: each CTQ's R^2 ceiling.
    tracking_uri : str or None
        The MLflow store (None: the embedded default).
    tracking : bool
        Log the scores, register the models and move the champion.
    """

    dataset: str
    models_dir: str
    names: list[str] | None = None
    repeat: str | None = None
    tracking_uri: str | None = None
    tracking: bool = True


@dataclass
class Scores:
    """What ``score_directory`` found: ``data`` (with its split), ``evaluation`` (None
    when the store failed before scoring), ``store_failed`` (the exception and what had
    been done by then) and ``logged`` (model name -> its run and registry decision)."""

    data: Data
    evaluation: Evaluation | None = None
    store_failed: tuple[Exception, str] | None = None
    logged: dict = field(default_factory=dict)

    def tables(self) -> dict[str, pd.DataFrame]:
        """Test set (``interior``, ``boundary`` when the data set has one) -> the score
        table: model x CTQ with R^2, RMSE, max error, NRMSE, the prediction time per
        design (``us_per_design``) and the R^2 ceiling when known."""
        ev = self.evaluation
        out = {"interior": _with_time(ev.metrics, ev)}
        if self.data.boundary_test is not None:
            out["boundary"] = _with_time(ev.boundary_metrics, ev)
        return out


def _with_time(metrics: pd.DataFrame, ev: Evaluation) -> pd.DataFrame:
    us = ev.timing.set_index("model")["predict_us_per_design"]
    t = metrics.drop(columns="r2_ceiling", errors="ignore")
    t = t.assign(us_per_design=t["model"].map(us))
    return t.assign(r2_ceiling=metrics["r2_ceiling"]) if "r2_ceiling" in metrics else t


def score_directory(opts: ScoreOptions) -> Scores:
    """Score the models of ``opts.models_dir`` on their held-out designs and log them.

    Parameters
    ----------
    opts : ScoreOptions

    Returns
    -------
    Scores
        ``store_failed`` set when the tracking store failed: before the scoring
        (``evaluation`` None) or after it (the scores are there, the registry moved only
        on whole scores).

    Raises
    ------
    ValueError
        No split file, a data set that does not hold the split's designs, a tracking URI
        that cannot be reached.
    """
    from surrogate.registry import SAVED_NAMES

    from pipelines.jobs.config import SplitConfig
    from pipelines.jobs.evaluation import evaluate_models, load_split_data, load_trained
    from pipelines.tracking.model_dir import read_split

    data = load_split_data(opts.dataset, opts.models_dir)   # the split of these models
    trained = load_trained(opts.models_dir, opts.names or SAVED_NAMES)
    out = Scores(data)
    tracker = None
    if opts.tracking:   # each model's run in this store: the one `hst train` made, else new
        from pipelines.jobs.mlflow_log import attach_runs
        from pipelines.tracking import store as tracking
        tracker = tracking.setup(opts.tracking_uri)      # unreachable: a ValueError
        try:
            attach_runs(tracker, trained, opts.models_dir,
                        SplitConfig.from_split_file(read_split(opts.models_dir)), data)
        except Exception as exc:  # noqa: BLE001 - the store failed on the way
            out.store_failed = (exc, "nothing is scored yet")
            return out
    out.evaluation = ev = evaluate_models(trained, data, repeat=opts.repeat)
    if tracker is not None:     # metrics into each model's run, registry, champion rule
        from pipelines.jobs.mlflow_log import log_evaluation
        try:
            log_evaluation(tracker, ev, data, register=True,
                           plots_dir=Path(opts.models_dir) / "plots")
        except Exception as exc:  # noqa: BLE001 - the store failed on the way
            out.store_failed = (exc, "the scores above are computed")
            return out
        out.logged = dict(ev.models)
    return out
