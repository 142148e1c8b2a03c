"""The files ``hst train`` writes into a model directory beside the models themselves:
``split.json`` (the data set and its held-out designs) and ``tracking.json`` (each
model's MLflow run). Shared by the commands and ``stages`` (which import this, not each
other)."""
from __future__ import annotations

import json
from pathlib import Path

SPLIT_FILE = "split.json"
TRACKING_FILE = "tracking.json"


def read_tracking_file(models_dir) -> dict:
    """Model name -> its run (``run_id``, ``model_uri``, ``tracking_uri``); {} if none."""
    p = Path(models_dir) / TRACKING_FILE
    return json.loads(p.read_text()) if p.is_file() else {}


def write_tracking_file(models_dir, doc: dict) -> None:
    Path(models_dir, TRACKING_FILE).write_text(json.dumps(doc, indent=1))
