"""Helpers the test modules share (fixtures are in ``conftest.py``): the main job's
constants and readers, running ``hst`` in-process, the data-set format checks and the
stand-in evaluator of the generation tests."""
import contextlib
import json
import io
import math
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from highfid import CTQ_NAMES
from dataset.label import failed_record
from pipelines.cli.main import main

ROOT = Path(__file__).resolve().parents[1]

N_DESIGNS = 15
TINY_HYPER = {"mlp": {"n_members": 2, "max_epochs": 300, "patience": 100, "hidden": [16, 16]},
              "gp": {"n_restarts": 0},
              "hybrid": {"gp_params": {"n_restarts": 0}},
              "mlp_physics": {"mlp_params": {"n_members": 2, "max_epochs": 300, "patience": 100,
                                             "hidden": [16, 16]}}}
_CACHE: dict = {}


MLFLOW_ENV = ("MLFLOW_TRACKING_URI", "MLFLOW_REGISTRY_URI")


@contextlib.contextmanager
def mlflow_env_restored():
    """MLflow exports the URIs it is pointed at to os.environ (for its subprocesses);
    keep that from leaking out of a test."""
    saved = {k: os.environ.get(k) for k in MLFLOW_ENV}
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_hst(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def synthetic_rom(base: Path, n: int) -> tuple[Path, Path]:
    """(data set, model directory): ``n`` synthetic designs in ``base/ds`` and the reduced
    model trained on them into ``base/models`` (the small world of the fault and the
    bad-input tests)."""
    from _surrogate_synth import write_dataset
    ds, models = base / "ds", base / "models"
    write_dataset(ds, n=n)
    rc, out, err = run_hst(["train", "--dataset", str(ds), "--model", "rom", "--out",
                            str(models), "--no-tracking"])
    assert rc == 0, err
    return ds, models


def copy_job_models(job, dst: Path) -> Path:
    """A copy of the job's model directory (tests that must not touch the original)."""
    shutil.copytree(job["models"], dst)
    return dst


def champion_name(job) -> str:
    (name,) = job["state"]["champion"]
    return name


def load_local(job, name):
    from surrogate.registry import load_model
    return load_model(os.path.join(job["models"], name))


MANIFEST_KEYS = {"space", "space_hash", "seeds", "batches", "package_version", "git_commit",
                 "solver_settings", "created"}
TORQUE_LIMIT_NM = 49e-6 * 320e5 / (2 * math.pi)  # ideal torque of 49 cc at the 320 bar IPOR


def assert_valid_dataset(directory, n_expected, ids_expected=None):
    """Independent checks of a data-set directory against the format contract."""
    directory = Path(directory)
    m = json.loads((directory / "_manifest.json").read_text())
    assert MANIFEST_KEYS <= set(m)
    names = [p["name"] for p in m["space"]]
    for p in m["space"]:
        assert {"name", "unit", "nominal", "lo", "hi", "scale", "description"} <= set(p)
    files = sorted(directory.glob("batch-*.parquet"))
    assert [f.name for f in files] == [f"batch-{k:05d}.parquet" for k in range(len(files))]
    assert len(m["batches"]) == len(files)
    frames = [pq.read_table(f).to_pandas() for f in files]  # every file readable
    df = pd.concat(frames, ignore_index=True)
    expected_cols = ["sample_id", *names, *CTQ_NAMES, "status", "error", "wall_s", "batch"]
    assert list(df.columns) == expected_cols
    assert len(df) == n_expected
    assert df["sample_id"].is_unique
    if ids_expected is not None:
        assert set(df["sample_id"]) == set(ids_expected)
    assert set(df["status"]) <= {"ok", "failed"}
    for p in m["space"]:
        assert df[p["name"]].between(p["lo"], p["hi"]).all(), p["name"]
    ok = df[df["status"] == "ok"]
    bad = df[df["status"] == "failed"]
    assert (ok["error"] == "").all()
    assert (bad["error"].str.len() > 0).all()
    assert bad[list(CTQ_NAMES)].isna().all().all()
    assert np.isfinite(ok[list(CTQ_NAMES)].to_numpy()).all()
    assert (df["wall_s"] >= 0).all()
    for k, f in enumerate(frames):
        assert (f["batch"] == k).all()
    # nothing half-written visible or left behind
    leftovers = [p.name for p in directory.iterdir()
                 if p.name.endswith(".tmp") or p.name.startswith(".batch")]
    assert leftovers == []
    return df, m


def assert_plausible_ctqs(df):
    ok = df[df["status"] == "ok"]
    assert (ok["starting_torque_nm"] > 0).all()
    assert (ok["starting_torque_nm"] < TORQUE_LIMIT_NM).all()
    for c in ("neutral_pressure_fn_psi", "neutral_pressure_rn_psi"):
        assert ok[c].between(0.0, 1000.0).all()
    assert ok["torque_ripple_pct"].between(0.0, 100.0, inclusive="neither").all()


class Fake:
    """Stand-in evaluator: deterministic CTQs from the design, fails fast pumps, and
    counts calls by design."""

    def __init__(self, fail_above_rpm=1700.0):
        self.calls = []
        self.fail_above = fail_above_rpm

    def __call__(self, changes, base, settings):
        self.calls.append(dict(changes))
        if changes["pump_speed_rpm"] > self.fail_above:
            return failed_record("NotSettledError: torque_ripple_pct has not settled: "
                                 f"{changes['pump_speed_rpm']:.3g} over the window", 0.01)
        return {"status": "ok", "error": "", "neutral_pressure_fn_psi": 30.0,
                "neutral_pressure_rn_psi": 31.0,
                "starting_torque_nm": changes["pump_speed_rpm"] / 10.0,
                "torque_ripple_pct": 2.5, "wall_s": 0.01}


class Sleeper:
    """Stand-in evaluator for timing tests on a real Dask cluster: a design 'runs' for
    ``changes['run_s']`` seconds (its modelled duration), and every start is appended
    to ``log`` (one line per evaluation, across worker processes)."""

    def __init__(self, log):
        self.log = str(log)

    def __call__(self, changes, base, settings):
        import time
        with open(self.log, "a") as fh:
            fh.write(f"{changes['sample']}\n")
        time.sleep(changes["run_s"])
        return {"status": "ok", "error": "", "neutral_pressure_fn_psi": 30.0,
                "neutral_pressure_rn_psi": 31.0, "starting_torque_nm": 200.0,
                "torque_ripple_pct": 2.5, "wall_s": float(changes["run_s"])}


# --- servers the tests start themselves ------------------------------------------------
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_http(url: str, proc, timeout: float = 120.0) -> None:
    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc.poll() is not None:
            raise RuntimeError(f"server exited with code {proc.returncode}")
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                if r.status == 200:
                    return
        except OSError:
            time.sleep(0.5)
    raise TimeoutError(f"{url} did not answer in {timeout} s")


def venv_env(**extra) -> dict:
    """The environment of a subprocess: our venv first on PATH, no MLflow URI inherited
    from this process (MLflow exports the last one it used)."""
    env = {k: v for k, v in os.environ.items() if k not in ("MLFLOW_TRACKING_URI",
                                                            "MLFLOW_REGISTRY_URI")}
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env.update(extra)
    return env


def stop(proc) -> None:
    """Terminate a server we started (its whole session if it does not stop)."""
    proc.terminate()
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)
        proc.wait()


def markdown_table(md_text: str, title: str) -> tuple[list[str], list[list[str]]]:
    """(headers, rows) of the table under ``## title`` of a report.md: the tests read the
    report as a reader would (the library hands its numbers over as data)."""
    lines = md_text.splitlines()
    try:
        i = lines.index(f"## {title}")
    except ValueError:
        raise ValueError(f"report has no section {title!r}") from None
    rows = []
    for ln in lines[i + 1:]:
        if ln.startswith("## "):
            break
        if ln.startswith("|"):
            cells = re.split(r"(?<!\\)\|", ln.strip()[1:-1])
            rows.append([c.strip().replace("\\|", "|") for c in cells])
    if not rows:
        raise ValueError(f"section {title!r} has no table")
    return rows[0], [r for r in rows[2:]]


def stalled_neutral_design(speed_rpm: float, notch_deg: float, index_deg: float):
    """A design whose motor stalls at neutral (the lowest null offset and spring rate, the
    tightest pump bores, the highest friction of the default space): the full-model checks
    of the reduced model's neutral balance."""
    from highfid.params import Params
    return Params.nominal().replace(
        pump_speed_rpm=speed_rpm, servo_spring_rate=5e4, servo_null_offset=5.5e-5,
        notch_length=math.radians(notch_deg), pump_plate_index=math.radians(index_deg),
        pump_piston_clearance=1e-5, motor_coulomb_torque=1.13,
        motor_breakaway_torque=1.13 * 5 / 3)
