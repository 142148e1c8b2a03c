"""The model registry of ``hst-surrogate``: registering a model version, the champion
rule (``register``, ``should_promote``), and loading models back by directory or registry
reference (``load_surrogate``).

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

mlflow is imported inside the functions: importing it takes seconds (see
``pipelines.tracking.store``).
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import json
import logging
import math
import os
import warnings
from dataclasses import dataclass

from dataset import store
from surrogate.registry import load_model

from pipelines.tracking.store import (CHAMPION, MANIFEST_ARTIFACT, PYFUNC_ARTIFACT, REGISTERED_MODEL, SCORE,
                       TAG_HELDOUT, TAG_INPUTS, Tracker, activate, setup)

log = logging.getLogger("pipelines.tracking.registry")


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
    info: dict = {"ref": ref, "run_id": None, "version": None, "manifest": None}
    if os.path.isdir(ref) and not os.path.isfile(os.path.join(ref, "model.json")) and \
            os.path.isfile(os.path.join(ref, "champion", "model.json")):
        ref = os.path.join(ref, "champion")     # a models directory: its per-CTQ champion
    if os.path.isdir(ref):
        from pipelines.tracking.model_dir import check_complete, part_of_models_dir
        whole = part_of_models_dir(ref)
        if whole is not None:                 # a part of a model directory: a whole one
            check_complete(whole)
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
        mv = model_version(tracker, uri)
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


def model_version(tracker: Tracker, uri: str):
    """The registry's ModelVersion a ``models:/NAME@ALIAS`` or ``models:/NAME/N`` URI
    names (MLflow raises when there is none); None for other URIs."""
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
    split = os.path.join(os.path.dirname(os.path.abspath(model_dir)), "split.json")
    try:
        with open(split) as fh:
            return store.read_manifest(json.load(fh)["dataset"])
    except (OSError, ValueError, KeyError):
        return None
