"""MLflow tracking of every model's fidelity: where runs go, what they log, which model
is the champion.

Where: an explicit ``--tracking-uri``, else ``$MLFLOW_TRACKING_URI``, else the embedded
default, a SQLite store ``sqlite:///<cwd>/mlruns.db`` with the artifacts in
``<cwd>/mlartifacts`` (MLflow no longer accepts its old file store, so a plain folder
or ``file:`` URI is refused with that advice). A SQLite store anywhere keeps its
artifacts in ``mlartifacts/`` beside the database file; a tracking server
(``http://HOST:PORT``) decides itself where artifacts go.

What: one run per model (``hst.stage = model``) with its hyper-parameters, the data set
(``mlflow.data``, with its digest and the generator's ``_manifest.json``), the held-out
and test-data metrics, timings, plots and the pyfunc model (``pipelines/pyfunc_model.py``,
logged from code with the saved model directory as its artifact).

Which: every model evaluated on a generated data set (one with the generator's
manifest) is registered as a version of ``hst-surrogate``. The alias
``champion`` moves to a new version only when it beats the current champion on the
held-out designs: its score ``heldout.mean_nrmse`` (the mean over the four CTQs of the
held-out RMSE divided by the standard deviation of that CTQ over the held-out designs;
lower is better) must be strictly lower. When the two versions were scored on different
held-out designs, the champion is scored again on the candidate's held-out designs
(when it can predict them) so that both numbers are on the same designs. Ties,
candidates without a finite score and candidates that take other design parameters
than the champion (whose clients rely on its input columns) leave the champion where
it is.
"""
from __future__ import annotations

import contextlib
import io
import json
import logging
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlparse

log = logging.getLogger("pipelines.tracking")

EXPERIMENT = "hst-surrogate"
REGISTERED_MODEL = "hst-surrogate"
CHAMPION = "champion"
SCORE = "heldout.mean_nrmse"
"""Run metric the champion rule compares (lower is better)."""
EMBEDDED_DB = "mlruns.db"
EMBEDDED_ARTIFACTS = "mlartifacts"
MODEL_ARTIFACT = "model"
"""Name of the logged pyfunc model inside a run."""
MANIFEST_ARTIFACT = "dataset/manifest.json"
PYFUNC_CODE = Path(__file__).with_name("pyfunc_model.py")
"""The models-from-code file (not imported here: MLflow runs it when loading)."""
PYFUNC_ARTIFACT = "surrogate"
"""Artifact key of the saved model directory (``pyfunc_model.ARTIFACT``)."""
TAG_STAGE = "hst.stage"
TAG_MODEL = "hst.model"
TAG_HELDOUT = "hst.heldout_digest"
TAG_INPUTS = "hst.inputs"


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


def add_cli_options(p, no_tracking: bool = True) -> None:
    """``--tracking-uri`` (and ``--no-tracking``) of the commands that log to MLflow."""
    p.add_argument("--tracking-uri", metavar="URI",
                   help="MLflow store (default $MLFLOW_TRACKING_URI, else sqlite:///<cwd>/"
                   "mlruns.db)")
    if no_tracking:
        p.add_argument("--no-tracking", action="store_true", help="do not log to MLflow")


def ui_command(uri: str) -> str:
    """The command that opens the MLflow UI on this store."""
    if sqlite_path(uri) is not None:
        return f"mlflow ui --backend-store-uri {uri}"
    return f"open {uri} in a browser"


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
        all_tags = {TAG_STAGE: stage, **_commit_tags(), **(tags or {})}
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


def activate(tracker: Tracker) -> None:
    import mlflow
    mlflow.set_tracking_uri(tracker.uri)
    mlflow.set_registry_uri(tracker.uri)


HTTP_RETRIES = "2"
"""Retries of an MLflow HTTP request (MLflow's default, 7 with exponential backoff, keeps
a command waiting for minutes on a server that went away)."""
HTTP_TIMEOUT_S = "30"


def setup(uri: str | None = None, experiment: str = EXPERIMENT,
          root: str | os.PathLike | None = None) -> Tracker:
    """Point MLflow at the store (see ``resolve_uri``) and make sure ``experiment``
    exists, with its artifacts beside a SQLite database."""
    import mlflow
    from mlflow import MlflowClient
    quiet_mlflow()
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", HTTP_RETRIES)
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", HTTP_TIMEOUT_S)
    uri = resolve_uri(uri, root)
    db = sqlite_path(uri)
    if db is not None:
        db.parent.mkdir(parents=True, exist_ok=True)
    if urlparse(uri).scheme in ("http", "https"):
        _probe(uri)
    client = MlflowClient(tracking_uri=uri, registry_uri=uri)
    try:
        exp = client.get_experiment_by_name(experiment)
    except Exception as exc:  # noqa: BLE001 - unreachable server, bad database
        raise ValueError(f"tracking URI {uri!r}: cannot reach the MLflow store "
                         f"({type(exc).__name__}: {str(exc).splitlines()[0][:200]})") from None
    if exp is None:
        loc = artifact_root(uri)
        if loc is not None:
            Path(loc[len("file://"):]).mkdir(parents=True, exist_ok=True)
        exp_id = client.create_experiment(experiment, artifact_location=loc)
    else:
        exp_id = exp.experiment_id
    tracker = Tracker(uri, exp_id, experiment)
    activate(tracker)
    mlflow.set_experiment(experiment_id=exp_id)
    return tracker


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
        raise ValueError(f"tracking URI {uri!r}: cannot reach the MLflow server "
                         f"({getattr(exc, 'reason', exc)}); start it with `mlflow server` "
                         "or leave --tracking-uri out for the embedded SQLite store") from None


def _commit_tags() -> dict:
    from dataset.generate import provenance
    p = provenance()
    return {"hst.git_commit": str(p.get("git_commit")), "hst.git_dirty": str(p.get("git_dirty")),
            "hst.package_version": str(p.get("package_version"))}


# --- what: data set, model, metrics --------------------------------------------------------
def dataset_frame(ds) -> "pd.DataFrame":
    """Ids, design parameters and CTQs of a ``surrogate.data.Dataset`` as one frame."""
    import pandas as pd
    return pd.concat([ds.sample_id.rename("sample_id"), ds.X, ds.Y], axis=1)


def log_dataset(ds, manifest: dict | None, context: str, name: str | None = None) -> str:
    """Log ``ds`` as an ``mlflow.data`` input of the active run (and the generator's
    manifest as an artifact); returns the data set's digest."""
    import mlflow
    d = mlflow.data.from_pandas(dataset_frame(ds), source=os.path.abspath(ds.path),
                                name=name or os.path.basename(os.path.normpath(ds.path)))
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


# --- which: registry and the champion --------------------------------------------------------
@dataclass
class Decision:
    """The outcome of ``register``: the new version and whether it became champion."""

    version: str
    promoted: bool
    score: float
    champion_before: str | None
    champion_score: float | None
    basis: str

    def describe(self) -> str:
        if self.champion_before is None:
            return f"version {self.version} is the first champion ({SCORE} {self.score:.4g})"
        verdict = "beats" if self.promoted else "does not beat"
        if self.champion_score is None:
            return (f"version {self.version} ({SCORE} {self.score:.4g}) is not compared "
                    f"with champion version {self.champion_before}: {self.basis}; champion "
                    "unchanged")
        return (f"version {self.version} ({SCORE} {self.score:.4g}) {verdict} champion "
                f"version {self.champion_before} ({self.champion_score:.4g}, {self.basis})"
                + ("; champion moved" if self.promoted else "; champion unchanged"))


def should_promote(candidate: float | None, champion: float | None) -> bool:
    """The alias rule: a finite score strictly below the champion's (or no champion)."""
    if candidate is None or not math.isfinite(candidate):
        return False
    if champion is None or not math.isfinite(champion):
        return True
    return candidate < champion


def _inputs_key(model_uri: str) -> str:
    """Hash (12 hex) of a logged model's input columns (its signature)."""
    import hashlib
    from mlflow.models import get_model_info
    sig = get_model_info(model_uri).signature
    names = sig.inputs.input_names() if sig is not None else []
    return hashlib.sha256(",".join(map(str, names)).encode()).hexdigest()[:12]


def champion_version(tracker: Tracker, name: str = REGISTERED_MODEL):
    """The ``ModelVersion`` the alias ``champion`` points at (None when there is none)."""
    from mlflow.exceptions import MlflowException
    try:
        return tracker.client.get_model_version_by_alias(name, CHAMPION)
    except MlflowException:
        return None


def version_score(tracker: Tracker, mv) -> float | None:
    """The held-out score of a model version (its run's metric ``SCORE``)."""
    if mv is None or not mv.run_id:
        return None
    return tracker.client.get_run(mv.run_id).data.metrics.get(SCORE)


def register(tracker: Tracker, model_uri: str, score: float, heldout_digest: str,
             rescore=None, tags: dict | None = None, name: str = REGISTERED_MODEL) -> Decision:
    """Register ``model_uri`` as a new version of ``name`` and apply the alias rule.

    ``score`` is the candidate's ``SCORE`` on held-out designs with digest
    ``heldout_digest``. When the champion was scored on other held-out designs,
    ``rescore(model) -> float`` scores the champion's model on the candidate's ones
    (ValueError when it cannot; then the logged scores are compared). A candidate that
    takes other design parameters than the champion never takes the alias (clients of
    ``models:/hst-surrogate@champion`` keep their input columns); move it by hand then.
    """
    import mlflow
    from mlflow.exceptions import MlflowException
    activate(tracker)
    client = tracker.client
    with contextlib.suppress(MlflowException):
        client.create_registered_model(name, description="CTQ models of the HST toolkit "
                                       "(reduced, learned, hybrid); alias 'champion' is the "
                                       f"best on held-out designs by {SCORE}")
    with warnings.catch_warnings(), contextlib.redirect_stderr(io.StringIO()), \
            contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")
        inputs = _inputs_key(model_uri)
        mv = mlflow.register_model(model_uri, name, tags={SCORE: f"{score:.6g}",
                                                          TAG_HELDOUT: heldout_digest,
                                                          TAG_INPUTS: inputs,
                                                          **(tags or {})})
    cur = champion_version(tracker, name)
    cur_score, basis = None, "no champion yet"
    if cur is not None and (cur.tags or {}).get(TAG_INPUTS, inputs) != inputs:
        d = Decision(str(mv.version), False, float(score), str(cur.version), None,
                     "the champion takes other design parameters")
        client.set_model_version_tag(name, mv.version, "hst.champion_decision",
                                     d.describe()[:500])
        log.info("registry: %s", d.describe())
        return d
    if cur is not None:
        cur_score = version_score(tracker, cur)
        basis = "same held-out designs"
        if (cur.tags or {}).get(TAG_HELDOUT) != heldout_digest and rescore is not None:
            try:
                cur_score = float(rescore(load_surrogate(f"models:/{name}/{cur.version}",
                                                         tracker)[0]))
                basis = "champion re-scored on the candidate's held-out designs"
            except (ValueError, MlflowException) as exc:
                basis = f"logged scores on different held-out designs ({exc})"[:200]
    promoted = should_promote(score, cur_score) if cur is not None else should_promote(score, None)
    if promoted:
        client.set_registered_model_alias(name, CHAMPION, mv.version)
    d = Decision(str(mv.version), promoted, float(score),
                 None if cur is None else str(cur.version), cur_score, basis)
    client.set_model_version_tag(name, mv.version, "hst.champion_decision", d.describe()[:500])
    log.info("registry: %s", d.describe())
    return d


# --- loading models back -----------------------------------------------------------------------
def model_uri_for(ref: str, name: str = REGISTERED_MODEL) -> str | None:
    """A ``models:/`` URI for a registry reference ('champion', '@alias', '3',
    'hst-surrogate/3', 'models:/...', 'runs:/...'); None when ``ref`` is not one."""
    if ref.startswith(("models:/", "runs:/")):
        return ref
    if ref.startswith("@"):
        return f"models:/{name}{ref}"
    if ref == CHAMPION:
        return f"models:/{name}@{CHAMPION}"
    if ref.isdigit():
        return f"models:/{name}/{ref}"
    if ref.count("/") == 1 and ref.split("/")[1].isdigit() and not os.path.exists(ref):
        return f"models:/{ref}"
    return None


def load_surrogate(ref: str, tracker: Tracker | None = None, dst: str | None = None):
    """(surrogate model, info) for a saved model directory or a registry reference
    (see ``model_uri_for``). ``info`` holds the model's directory, the run id and the
    data-set manifest (from the run's artifacts, or the ``split.json`` of ``hst train``)
    when they can be found."""
    from surrogate.registry import load_model
    info: dict = {"ref": ref, "run_id": None, "version": None, "manifest": None}
    if os.path.isdir(ref):
        info["dir"] = os.path.abspath(ref)
        info["manifest"] = _manifest_beside(ref)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            return load_model(ref), info
    uri = model_uri_for(ref)
    if uri is None:
        raise ValueError(f"model {ref!r} is neither a saved model directory nor a registry "
                         f"reference (champion, @ALIAS, VERSION, {REGISTERED_MODEL}/VERSION, "
                         "models:/..., runs:/...)")
    tracker = tracker or setup()
    import mlflow
    from mlflow.exceptions import MlflowException
    activate(tracker)
    try:
        local = mlflow.artifacts.download_artifacts(artifact_uri=uri, dst_path=dst,
                                                    tracking_uri=tracker.uri)
        mv = _model_version(tracker, uri)
    except MlflowException as exc:
        msg = str(exc).splitlines()[0][:300]
        raise ValueError(f"model {ref!r} ({uri}) is not in the registry of {tracker.uri}: "
                         f"{msg}; train one with `hst run` or `hst train`") from None
    mdir = _artifact_dir(local)
    if mdir is None:
        raise ValueError(f"model {ref!r} ({uri}) was not logged by this toolkit (its MLmodel "
                         f"has no python_function artifact {PYFUNC_ARTIFACT!r})")
    info.update(dir=mdir, uri=uri)
    if mv is not None:
        info.update(version=str(mv.version), run_id=mv.run_id)
        info["manifest"] = _run_manifest(tracker, mv.run_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return load_model(mdir), info


def _artifact_dir(local: str) -> str | None:
    """The saved model directory inside a downloaded MLflow model (from its MLmodel)."""
    from mlflow.models import Model
    try:
        flavor = Model.load(local).flavors["python_function"]
        rel = flavor["artifacts"][PYFUNC_ARTIFACT]["path"]
    except (OSError, KeyError, TypeError):
        return None
    path = os.path.join(local, rel)
    return path if os.path.isfile(os.path.join(path, "model.json")) else None


def _model_version(tracker: Tracker, uri: str):
    rest = uri[len("models:/"):] if uri.startswith("models:/") else None
    if rest is None:
        return None
    client = tracker.client
    if "@" in rest:
        name, alias = rest.split("@", 1)
        return client.get_model_version_by_alias(name, alias)
    if "/" in rest:
        name, version = rest.split("/", 1)
        if version.isdigit():
            return client.get_model_version(name, version)
    return None


def _run_manifest(tracker: Tracker, run_id: str | None) -> dict | None:
    if not run_id:
        return None
    import mlflow
    try:
        return mlflow.artifacts.load_dict(f"runs:/{run_id}/{MANIFEST_ARTIFACT}")
    except Exception:  # noqa: BLE001 - a run logged without its manifest
        return None


def _manifest_beside(model_dir: str) -> dict | None:
    """The manifest of the data set recorded in ``<model_dir>/../split.json``."""
    from surrogate.data import read_manifest
    split = os.path.join(os.path.dirname(os.path.abspath(model_dir)), "split.json")
    try:
        with open(split) as fh:
            return read_manifest(json.load(fh)["dataset"])
    except (OSError, ValueError, KeyError):
        return None
