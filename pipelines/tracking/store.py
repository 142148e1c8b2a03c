"""MLflow tracking of every model's fidelity: where runs go and what they log.

Where: an explicit ``--tracking-uri``, else ``$MLFLOW_TRACKING_URI``, else the embedded
default, a SQLite store ``sqlite:///<cwd>/mlruns.db`` with the artifacts in
``<cwd>/mlartifacts`` (MLflow no longer accepts its old file store, so a plain folder
or ``file:`` URI is refused with that advice). A SQLite store anywhere keeps its
artifacts in ``mlartifacts/`` beside the database file; a tracking server
(``http://HOST:PORT``) decides itself where artifacts go.

What: one run per model (``hst.stage = model``, named ``<model> on <data set>``) with its
hyper-parameters, the data set (``mlflow.data`` inputs, with its digest and the
generator's ``_manifest.json``), the held-out and test-data metrics (headline:
``R2_heldout.<ctq>``, ``Table4_max_error_pct``), timings, plots and the pyfunc model
(``pipelines/tracking/pyfunc.py``, logged from code with the saved model directory as its
artifact).

How it looks: the experiment is tagged as model training (``mlflow.experimentKind``) and
carries a saved runs-table view (``RUNS_VIEW``) of the model runs and headline metrics;
``ui_page`` is its address (MLflow 3.18 opens an experiment as a GenAI app otherwise).

Which: the registry and the champion rule, ``pipelines.tracking.registry``.

mlflow (seconds to import) and pandas are imported inside the functions: every ``hst``
command imports this module at start-up for its ``--tracking-uri`` option.
"""
from __future__ import annotations

import contextlib
import json
import logging
import os
import socket
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import urlparse

from dataset.provenance import provenance
from highfid.specs import ParameterError

if TYPE_CHECKING:                 # pandas is imported where a frame is built
    import pandas as pd

log = logging.getLogger("pipelines.tracking.store")

EXPERIMENT = "hst-surrogate"
REGISTERED_MODEL = "hst-surrogate"
CHAMPION = "champion"
SCORE = "heldout.mean_nrmse"
"""Run metric the champion rule compares (lower is better): the mean over the CTQs of the
worse of the interior and the boundary NRMSE (``evaluation.champion_score``)."""
EMBEDDED_DB = "mlruns.db"
EMBEDDED_ARTIFACTS = "mlartifacts"
MODEL_ARTIFACT = "model"
"""Name of the logged pyfunc model inside a run."""
MANIFEST_ARTIFACT = "dataset/manifest.json"
PYFUNC_CODE = Path(__file__).with_name("pyfunc.py")
"""The models-from-code file (not imported here: MLflow runs it when loading)."""
PYFUNC_ARTIFACT = "surrogate"
"""Artifact key of the saved model directory (``pyfunc.ARTIFACT``)."""
TAG_STAGE = "hst.stage"
TAG_MODEL = "hst.model"
TAG_HELDOUT = "hst.heldout_digest"
TAG_INPUTS = "hst.inputs"
EXPERIMENT_KIND_TAG = "mlflow.experimentKind"
EXPERIMENT_KIND = "custom_model_development"
"""The experiment's kind for MLflow 3: model training, not a GenAI app."""
R2_METRIC = "R2_heldout.{ctq}"
"""Held-out R^2 of one CTQ on each model run: the headline metrics. MLflow's UI lists
metric columns in code-point order, capitals before lower case, so these come first."""
TABLE4_METRIC = "Table4_max_error_pct"
"""Largest |error| (%) against the paper's test data (table 4), on each model run."""
RUNS_VIEW = "hst-models"
"""Share key of the saved runs-table view: the model runs with their headline metrics."""
VIEW_TAG_PREFIX = "mlflow.sharedViewState."
VIEW_METRIC_WIDTH = 230
"""Pixels of a metric column in that view (its header, the metric's name, in full)."""
UI_DEFAULT = "http://127.0.0.1:5000"
"""Where ``mlflow ui`` serves by default."""


# --- where -------------------------------------------------------------------------------
def embedded_uri(root: str | os.PathLike | None = None) -> str:
    """``sqlite:///<root>/mlruns.db`` (``root`` defaults to the working directory)."""
    return f"sqlite:///{Path(root or os.getcwd()).resolve() / EMBEDDED_DB}"


def resolve_uri(uri: str | None = None, root: str | os.PathLike | None = None) -> str:
    """The tracking URI: ``uri``, else ``$MLFLOW_TRACKING_URI``, else the embedded store."""
    uri = uri or os.environ.get("MLFLOW_TRACKING_URI") or embedded_uri(root)
    scheme = urlparse(uri).scheme
    if scheme in ("", "file") or (len(scheme) == 1 and os.name == "nt"):
        raise ValueError(f"tracking URI {uri!r} is a file store, which MLflow no longer "
                         f"accepts; use a SQLite store such as {embedded_uri(root)!r} "
                         "or a tracking server http://HOST:PORT")
    if scheme not in ("sqlite", "http", "https", "postgresql", "mysql", "mssql",
                      "databricks") and "+" not in scheme:
        raise ValueError(f"tracking URI {uri!r}: scheme {scheme!r} is not one MLflow "
                         "tracks to (sqlite:///PATH, http://HOST:PORT, a database URL)")
    return uri


def sqlite_path(uri: str) -> Path | None:
    """The database file of a ``sqlite:///`` URI (None for other stores)."""
    if not uri.startswith("sqlite:///"):
        return None
    return Path(uri[len("sqlite:///"):])


def artifact_root(uri: str) -> str | None:
    """Artifact location for new experiments: beside a SQLite database, else the
    server's choice (None)."""
    db = sqlite_path(uri)
    if db is None:
        return None
    return (db.parent / EMBEDDED_ARTIFACTS).resolve().as_uri()


def ui_command(uri: str, experiment_id: str | None = None) -> str:
    """The command that opens the MLflow UI on this store (and, given the experiment,
    the page of its model runs)."""
    page = "" if experiment_id is None else ui_page(experiment_id)
    if sqlite_path(uri) is not None:
        return f"mlflow ui --backend-store-uri {uri}" + (
            f", then open {UI_DEFAULT}/{page}" if page else "")
    return f"open {uri.rstrip('/')}/{page} in a browser"


def ui_page(experiment_id: str) -> str:
    """The UI's page of the experiment's model runs: MLflow 3.18 opens an experiment as
    a GenAI app unless asked (``workflowType``; its own toggle, "Model training", is
    remembered by the browser), and shows no metric column unless a view selects it."""
    return (f"#/experiments/{experiment_id}/runs?workflowType=machine_learning"
            f"&viewStateShareKey={RUNS_VIEW}")


def quiet_mlflow() -> None:
    """Keep MLflow's and alembic's INFO chatter off the console."""
    for name in ("mlflow", "alembic", "alembic.runtime.migration"):
        logging.getLogger(name).setLevel(logging.WARNING)
    warnings.filterwarnings("ignore", message=".*Hint: Inferred schema contains integer.*")
    warnings.filterwarnings("ignore", category=FutureWarning, module="mlflow")
    warnings.filterwarnings("ignore", message=".*Add type hints to the `predict` method.*")
    warnings.filterwarnings("ignore", message=".*dataset source can be interpreted in multiple.*")
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")


@dataclass
class Tracker:
    """An MLflow store and experiment (what ``setup`` returns)."""

    uri: str
    experiment_id: str
    experiment: str = EXPERIMENT

    @property
    def client(self):
        from mlflow import MlflowClient
        return MlflowClient(tracking_uri=self.uri, registry_uri=self.uri)

    @contextlib.contextmanager
    def run(self, name: str, stage: str, parent_run_id: str | None = None,
            tags: dict | None = None):
        """An MLflow run of this experiment (made active; nested under ``parent_run_id``)."""
        import mlflow
        activate(self)
        all_tags = {TAG_STAGE: stage, **_commit_tags(), TAG_HOST: socket.gethostname(),
                    TAG_PID: str(os.getpid()), **(tags or {})}
        with mlflow.start_run(experiment_id=self.experiment_id, run_name=name,
                              parent_run_id=parent_run_id, tags=all_tags,
                              nested=parent_run_id is not None) as r:
            yield r

    def model_runs(self, parent_run_id: str | None = None) -> list:
        """The per-model runs of this experiment (of one parent run when given)."""
        flt = f"tags.`{TAG_STAGE}` = 'model'"
        if parent_run_id:
            flt += f" and tags.`mlflow.parentRunId` = '{parent_run_id}'"
        return self.client.search_runs([self.experiment_id], filter_string=flt,
                                       max_results=1000)


TAG_HOST, TAG_PID = "hst.host", "hst.pid"
"""The process that started a run: a run still RUNNING whose process is gone was left so
by a store that failed before the run ended (``fail_orphans``)."""


def fail_orphans(client, experiment_id: str) -> list[str]:
    """Mark FAILED the runs of the experiment still RUNNING whose process, on this host,
    has ended: what a tracking server killed mid-run leaves behind. Returns their ids."""
    from dataset.store import pid_alive
    host = socket.gethostname()
    runs = client.search_runs([experiment_id], filter_string="attributes.status = 'RUNNING'",
                              max_results=200)
    out = []
    for r in runs:
        pid = r.data.tags.get(TAG_PID)
        if r.data.tags.get(TAG_HOST) != host or not (pid or "").isdigit() or pid_alive(int(pid)):
            continue
        client.set_tag(r.info.run_id, "hst.failed_because",
                       "left RUNNING: the store failed before the run ended")
        client.set_terminated(r.info.run_id, status="FAILED")
        out.append(r.info.run_id)
    return out


def activate(tracker: Tracker) -> None:
    import mlflow
    mlflow.set_tracking_uri(tracker.uri)
    mlflow.set_registry_uri(tracker.uri)


HTTP_RETRIES = "2"
"""Retries of an MLflow HTTP request (MLflow's default, 7 with exponential backoff, keeps
a command waiting for minutes on a server that went away)."""
HTTP_TIMEOUT_S = "30"


def setup(uri: str | None = None, experiment: str = EXPERIMENT,
          root: str | os.PathLike | None = None, create: bool = True) -> Tracker:
    """Point MLflow at the store (see ``resolve_uri``) and make sure ``experiment``
    exists, with its artifacts beside a SQLite database. ``create=False`` (a command that
    only reads): a SQLite store that does not exist is a ValueError, not a new store."""
    import mlflow
    from mlflow import MlflowClient
    quiet_mlflow()
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", HTTP_RETRIES)
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", HTTP_TIMEOUT_S)
    uri = resolve_uri(uri, root)
    db = sqlite_path(uri)
    if db is not None and not create and not db.is_file():
        raise ValueError(f"tracking URI {uri!r}: there is no MLflow store at {db} (this "
                         "command only reads one; `hst run` or `hst train` makes it)")
    if db is not None:
        try:
            db.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ValueError(f"tracking URI {uri!r}: cannot use the MLflow store (cannot "
                             f"create {db.parent}: {exc.strerror})") from None
    if urlparse(uri).scheme in ("http", "https"):
        _probe(uri)
    try:       # any store failure is one ValueError: the work goes on without the store
        client = MlflowClient(tracking_uri=uri, registry_uri=uri)
        exp = client.get_experiment_by_name(experiment)
        if exp is None:
            loc = artifact_root(uri)
            if loc is not None:
                Path(loc[len("file://"):]).mkdir(parents=True, exist_ok=True)
            exp_id = client.create_experiment(experiment, artifact_location=loc)
        else:
            exp_id = exp.experiment_id
        mark_model_training(client, exp_id, {} if exp is None else exp.tags)
        fail_orphans(client, exp_id)
    except Exception as exc:  # noqa: BLE001 - unreachable server, damaged or read-only store
        raise ValueError(f"tracking URI {uri!r}: cannot use the MLflow store "
                         f"({type(exc).__name__}: {str(exc).splitlines()[0][:200]})") from None
    tracker = Tracker(uri, exp_id, experiment)
    activate(tracker)
    mlflow.set_experiment(experiment_id=exp_id)
    return tracker


def headline_metrics() -> list[str]:
    """The metrics a reader of the runs table needs first: held-out R^2 per CTQ, the
    table-4 error and the champion rule's score."""
    from surrogate.data import CTQS
    return [R2_METRIC.format(ctq=c) for c in CTQS] + [TABLE4_METRIC, SCORE]


def runs_view_state() -> dict:
    """The saved view of the runs table (MLflow's shared view state): the model runs,
    best score first (sorted by a metric, MLflow lists them flat instead of folded under
    their job's run), with the headline metrics, then data set and logged model, as
    columns."""
    metrics = [f"metrics.`{m}`" for m in headline_metrics()]
    columns = [*metrics, "attributes.`Dataset`", "attributes.`Models`"]
    return {"searchFilter": f"tags.`{TAG_STAGE}` = 'model'",
            "orderByKey": f"metrics.`{SCORE}`", "orderByAsc": True,
            "selectedColumns": columns, "columnOrder": columns,
            "columnWidths": {m: VIEW_METRIC_WIDTH for m in metrics}}


def mark_model_training(client, experiment_id: str, tags: dict) -> None:
    """Tag the experiment as model training (a kind chosen in the UI stays) and save the
    runs-table view of its model runs (``RUNS_VIEW``) when missing or out of date."""
    if EXPERIMENT_KIND_TAG not in tags:
        client.set_experiment_tag(experiment_id, EXPERIMENT_KIND_TAG, EXPERIMENT_KIND)
    view = json.dumps(runs_view_state())
    if tags.get(VIEW_TAG_PREFIX + RUNS_VIEW) != view:
        client.set_experiment_tag(experiment_id, VIEW_TAG_PREFIX + RUNS_VIEW, view)


def dataset_name(path: str | os.PathLike) -> str:
    """A data set's name: its directory's (what ``log_dataset`` calls it)."""
    return os.path.basename(os.path.normpath(str(path)))


def run_name(what: str, dataset: str) -> str:
    """A run's name: what it did or fitted, and on which data set."""
    return f"{what} on {dataset}"


def _probe(uri: str, timeout: float = 10.0) -> None:
    """Fail fast (instead of MLflow's minutes of retries) when a server does not answer."""
    import urllib.error
    import urllib.request
    try:
        with urllib.request.urlopen(uri.rstrip("/") + "/health", timeout=timeout):
            pass
    except urllib.error.HTTPError:
        pass                  # it answers; a proxy may not route /health
    except (OSError, ValueError) as exc:
        raise ParameterError("tracking_uri", f"{uri!r}: cannot reach the MLflow server "
                             f"({getattr(exc, 'reason', exc)}); start it with `mlflow "
                             "server` or leave it out for the embedded SQLite store") from None


def _commit_tags() -> dict:
    p = provenance()
    return {"hst.git_commit": str(p.get("git_commit")), "hst.git_dirty": str(p.get("git_dirty")),
            "hst.package_version": str(p.get("package_version"))}


# --- what: data set, model, metrics --------------------------------------------------------
def dataset_frame(ds) -> pd.DataFrame:
    """Ids, design parameters and CTQs of a ``surrogate.data.Dataset`` as one frame."""
    import pandas as pd
    return pd.concat([ds.sample_id.rename("sample_id"), ds.X, ds.Y], axis=1)


def log_dataset(ds, manifest: dict | None, context: str, name: str | None = None) -> str:
    """Log ``ds`` as an ``mlflow.data`` input of the active run (and the generator's
    manifest as an artifact); returns the data set's digest."""
    import mlflow
    d = mlflow.data.from_pandas(dataset_frame(ds), source=os.path.abspath(ds.path),
                                name=name or dataset_name(ds.path))
    mlflow.log_input(d, context=context)
    if manifest is not None and context == "training":
        mlflow.log_dict(manifest, MANIFEST_ARTIFACT)
    return d.digest


def digest_of(frame) -> str:
    """The ``mlflow.data`` digest of a data frame (what ``log_dataset`` records)."""
    import mlflow
    return mlflow.data.from_pandas(frame).digest


def flat_params(prefix: str, params: dict) -> dict:
    """Hyper-parameters as MLflow params (nested dicts flattened, values as text)."""
    out = {}
    for k, v in params.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flat_params(f"{key}.", v))
        else:
            out[key] = json.dumps(v) if isinstance(v, (list, tuple)) else v
    return out


def log_pyfunc(model, model_dir: str, X_example):
    """Log a fitted model as an MLflow pyfunc from code, its saved directory as the
    artifact (weights and coefficients; no pickle), with signature and input example.
    Returns the ``ModelInfo``."""
    import mlflow
    from mlflow.models import infer_signature
    X_example = X_example[list(model.space_.names)].astype(float).reset_index(drop=True)
    signature = infer_signature(X_example, model.predict(X_example),
                                params={"return_std": False, "extrapolate": False})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mlflow.pyfunc.log_model(
            name=MODEL_ARTIFACT, python_model=str(PYFUNC_CODE),
            artifacts={PYFUNC_ARTIFACT: os.path.abspath(model_dir)},
            signature=signature, input_example=X_example, pip_requirements=_requirements(),
            tags={TAG_MODEL: model.name})


def _requirements() -> list[str]:
    from importlib import metadata
    out = []
    for pkg in ("mlflow", "numpy", "pandas", "scipy", "scikit-learn", "torch", "numba"):
        try:
            out.append(f"{pkg}=={metadata.version(pkg)}")
        except metadata.PackageNotFoundError:
            out.append(pkg)
    return out
