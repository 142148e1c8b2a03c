"""`hst pipeline run`: lock against overlapping runs, idempotence, logging, validation."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dataset import store
from pipelines.cli import main as cli
from pipelines.jobs.pipeline import load_pipeline

from helpers import assert_plausible_ctqs, assert_valid_dataset

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
       "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
WAIT_S = 400


def write_pipeline(tmp_path, target=2, extra=""):
    p = tmp_path / "nightly.toml"
    p.write_text(f"""
[pipeline]
name = "test-nightly"
log_file = "logs/pipeline.log"

[generate]
dir = "data"
target = {target}
batches_per_run = 1
batch_size = {target}
workers = 1
{extra}
""")
    return p


def hst(*args):
    return [sys.executable, "-m", "pipelines.cli", *args]


@pytest.mark.slow   # 24 s; the locks of train and generate stay in make test
def test_overlapping_runs_second_exits_with_a_clear_message(tmp_path):
    pipe = write_pipeline(tmp_path, target=2)
    data = tmp_path / "data"
    first = subprocess.Popen(hst("pipeline", "run", str(pipe)), cwd=ROOT, env=ENV,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             start_new_session=True)
    try:
        t0 = time.time()
        while store.lock_holder(data) is None:
            assert first.poll() is None, first.communicate()
            assert time.time() - t0 < 120, "first run never took the lock"
            time.sleep(0.05)
        second = subprocess.run(hst("pipeline", "run", str(pipe)), cwd=ROOT, env=ENV,
                                capture_output=True, text=True, timeout=120)
        still_running = first.poll() is None
        out, err = first.communicate(timeout=WAIT_S)
    finally:
        if first.poll() is None:
            os.killpg(first.pid, signal.SIGKILL)
            first.wait()
    assert still_running, "the first run ended before the second tried the lock"
    assert second.returncode != 0
    assert second.returncode == 75
    assert "hst: error: data set" in second.stderr
    assert "locked by another run" in second.stderr
    assert f"pid {first.pid}" in second.stderr
    assert "Traceback" not in second.stderr
    assert first.returncode == 0, out + err
    df, m = assert_valid_dataset(data, 2)
    assert_plausible_ctqs(df)
    log = (tmp_path / "logs" / "pipeline.log").read_text()
    assert "wrote batch(es) 00000" in log
    assert "not run: data set" in log

    # idempotent: the target is reached, a further run does nothing
    files = {p.name: p.stat().st_mtime_ns for p in data.glob("batch-*.parquet")}
    again = subprocess.run(hst("pipeline", "run", str(pipe)), cwd=ROOT, env=ENV,
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    assert "nothing to do" in again.stderr
    assert {p.name: p.stat().st_mtime_ns for p in data.glob("batch-*.parquet")} == files
    assert_valid_dataset(data, 2)


def test_dry_run_changes_nothing(capsys, tmp_path):
    pipe = write_pipeline(tmp_path)
    rc = cli.main(["pipeline", "run", str(pipe), "--dry-run"])
    err = capsys.readouterr().err
    assert rc == 0
    assert "would label up to 1 new batch(es) towards 2 designs" in err
    assert not (tmp_path / "data").exists()
    log = (tmp_path / "logs" / "pipeline.log").read_text()
    assert "run start" in log and "[dry run]" in log


def test_paths_are_relative_to_the_pipeline_file(tmp_path):
    p = load_pipeline(write_pipeline(tmp_path, target=5))
    assert p.generate.dir == tmp_path / "data"
    assert p.log_file == tmp_path / "logs" / "pipeline.log"
    assert (p.generate.target, p.generate.batch_size, p.generate.workers) == (5, 5, 1)
    example = load_pipeline(ROOT / "pipelines" / "example_pipeline.toml")
    assert example.generate.dir == ROOT / "data_store" / "nightly"
    assert example.planned == ["train", "evaluate", "report"], "the example runs every stage"
    assert (example.generate.sampling, example.generate.space_filling) == ("adaptive", 64)
    assert example.stages.models_dir == ROOT / "data_store" / "nightly" / "models"
    assert example.stages.report_dir == ROOT / "data_store" / "nightly" / "report"


@pytest.mark.parametrize("extra, words", [
    ("colour = 'red'", ["[generate]", "colour"]),
    ("seed = -4", ["seed = -4", "[0, "]),
    ("\n[deploy]\n", ["deploy"]),
])
def test_bad_pipeline_file_exits_2_naming_the_entry(capsys, tmp_path, extra, words):
    pipe = write_pipeline(tmp_path, extra=extra)
    rc = cli.main(["pipeline", "run", str(pipe)])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("hst: error: ") and "Traceback" not in err
    for w in words:
        assert w in err, (w, err)


def test_missing_pipeline_file(capsys, tmp_path):
    rc = cli.main(["pipeline", "run", str(tmp_path / "nope.toml")])
    err = capsys.readouterr().err
    assert rc == 2 and "nope.toml" in err and "cannot read" in err
