"""Serving a registered surrogate over HTTP as a user runs it: ``mlflow models serve`` with
the project's own environment.

``mlflow models serve --env-manager local`` starts ``uvicorn`` through ``PATH``; run as
``.venv/bin/mlflow`` without an activated environment it fails with "uvicorn: not found".
``serve_process`` puts this interpreter's ``bin`` directory first on ``PATH`` and points
MLflow at the same store the other commands use, so ``hst serve`` works from a fresh
shell. The server answers ``POST /invocations`` with ``{"dataframe_records": [design,
...]}`` (one key per design parameter) by the four CTQ columns, ``GET /ping`` with 200.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

from highfid.specs import ParameterError

from pipelines.tracking import registry as model_registry
from pipelines.tracking import store as tracking

DEFAULT_PORT = 5001
"""Default port (MLflow's own default, 5000, is often taken by its UI or the OS)."""


def model_uri(ref: str, tracker: tracking.Tracker) -> str:
    """The ``models:/`` URI of a registry reference, checked against the registry: a
    missing alias or version is a ``ValueError`` that says what there is."""
    uri = model_registry.model_uri_for(ref)
    if uri is None:
        raise ParameterError("model", f"{ref!r}: not a registry reference (champion, "
                             f"@ALIAS, VERSION, {tracking.REGISTERED_MODEL}/VERSION, "
                             "models:/..., runs:/...); a saved model directory is served "
                             "by `hst query`")
    try:
        model_registry.model_version(tracker, uri)
    except Exception as exc:  # noqa: BLE001 - MLflow raises its own RESOURCE_DOES_NOT_EXIST
        raise ParameterError("model", f"{ref!r}: {uri} is not in the registry of "
                             f"{tracker.uri} ({str(exc).splitlines()[0][:160]}); "
                             "`hst train` registers models, `hst run` does all") from None
    return uri


def serve_process(uri: str, tracking_uri: str, port: int, host: str = "127.0.0.1",
                  workers: int = 1) -> tuple[list[str], dict]:
    """The argv and environment of the server of model ``uri``, on the project's
    interpreter and store: what ``mlflow models serve --env-manager local`` runs (the
    model downloaded, ``uvicorn`` on MLflow's scoring app), with the app behind the
    body guard of ``serve_guard`` (a deeply nested body is a 400, not a 500)."""
    import mlflow
    from mlflow.pyfunc import scoring_server
    local = mlflow.artifacts.download_artifacts(artifact_uri=uri, tracking_uri=tracking_uri)
    argv = [sys.executable, "-m", "uvicorn", "--host", host, "--port", str(port),
            "--workers", str(workers), "pipelines.tracking.serve_guard:app"]
    env = dict(os.environ)
    env[scoring_server._SERVER_MODEL_PATH] = local
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parents[2]),
                                         env.get("PYTHONPATH", "")])
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env["MLFLOW_TRACKING_URI"] = tracking_uri
    env["MLFLOW_REGISTRY_URI"] = tracking_uri
    return argv, env
