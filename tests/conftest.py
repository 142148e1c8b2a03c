import os
import tempfile

os.environ.setdefault("MPLBACKEND", "Agg")
# Tests never write into the project's own MLflow store: a throw-away SQLite store per
# session unless a test sets its own URI.
_MLFLOW_TMP = tempfile.mkdtemp(prefix="hst-test-mlflow-")
os.environ.setdefault("MLFLOW_TRACKING_URI", f"sqlite:///{_MLFLOW_TMP}/mlruns.db")
