"""Real generation: SIGKILL mid-batch and resume, and labelling on an external Dask cluster.

These run the high-fidelity model (a few designs, ~2-5 s each) in subprocesses.
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from test_dataset_store import assert_plausible_ctqs, assert_valid_dataset

ROOT = Path(__file__).resolve().parents[1]
DASK = str(Path(sys.executable).with_name("dask"))
ENV = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
       "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
WAIT_S = 400  # the first run after a change of highfid compiles numba (cached afterwards)


def hst(*args):
    return [sys.executable, "-m", "pipelines.cli", *args]


def start(cmd, **kw):
    return subprocess.Popen(cmd, cwd=ROOT, env=ENV, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)


def stop(proc, sig=signal.SIGTERM):
    """End a process we started and everything in its session."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, sig)
            proc.wait(timeout=30)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)


def journal_lines(directory):
    j = Path(directory) / "_work" / "batch-00000.journal.jsonl"
    return j.read_text().splitlines() if j.exists() else []


def test_sigkill_mid_batch_then_resume_completes_exactly_the_batch(tmp_path):
    d = tmp_path / "ds"
    n = 3
    cmd = hst("dataset", "generate", "--n", str(n), "--batch-size", str(n), "--workers", "1",
              "--dir", str(d), "--no-progress")
    proc = start(cmd)
    try:
        t0 = time.time()
        while not journal_lines(d):
            assert proc.poll() is None, proc.stdout.read()
            assert time.time() - t0 < WAIT_S, "no design journalled in time"
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)  # the generator itself, mid-batch
        proc.wait(timeout=30)
    finally:
        stop(proc, signal.SIGKILL)  # and whatever it left in its session
    assert proc.returncode == -signal.SIGKILL
    assert not list(d.glob("batch-*.parquet")), "the batch was complete before the kill"
    plan = json.loads((d / "_work" / "batch-00000.plan.json").read_text())
    done = {}
    for line in journal_lines(d):
        try:
            rec = json.loads(line)
            done[rec["sample_id"]] = rec
        except json.JSONDecodeError:
            pass  # torn last line: that design is evaluated again
    assert 1 <= len(done) < n

    again = subprocess.run(cmd, cwd=ROOT, env=ENV, capture_output=True, text=True,
                           timeout=WAIT_S)
    assert again.returncode == 0, again.stdout + again.stderr
    assert "resuming" in again.stderr
    df, m = assert_valid_dataset(d, n, plan["sample_ids"])
    assert_plausible_ctqs(df)
    # journalled designs were kept, not evaluated again
    rows = df.set_index("sample_id")
    for sid, rec in done.items():
        assert rows.loc[sid, "status"] == rec["status"]
        assert rows.loc[sid, "wall_s"] == pytest.approx(rec["wall_s"], rel=1e-12)
    assert f"this run evaluated {n - len(done)} " in again.stdout
    assert not (d / "_work").exists()
    # a third run has nothing to do and changes nothing
    files = {p.name: p.stat().st_mtime_ns for p in d.glob("batch-*.parquet")}
    third = subprocess.run(cmd, cwd=ROOT, env=ENV, capture_output=True, text=True,
                           timeout=WAIT_S)
    assert third.returncode == 0 and "nothing to do" in third.stderr
    assert {p.name: p.stat().st_mtime_ns for p in d.glob("batch-*.parquet")} == files


def test_generate_on_an_existing_dask_cluster(tmp_path):
    from distributed import Client

    sched_file = tmp_path / "scheduler.json"
    scheduler = start([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0",
                       "--no-dashboard", "--scheduler-file", str(sched_file)])
    worker = None
    try:
        t0 = time.time()
        while not sched_file.exists():
            assert scheduler.poll() is None, scheduler.stdout.read()
            assert time.time() - t0 < 60, "scheduler did not start"
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        worker = start([DASK, "worker", "--scheduler-file", str(sched_file), "--nthreads", "1",
                        "--nworkers", "1", "--no-dashboard", "--name", "external-worker",
                        "--local-directory", str(tmp_path / "worker")])
        with Client(address, timeout=30) as c:
            c.wait_for_workers(1, timeout=60)
            workers = set(c.scheduler_info()["workers"])
        d = tmp_path / "ds"
        r = subprocess.run(hst("dataset", "generate", "--n", "2", "--dir", str(d),
                               "--scheduler", address, "--no-progress"),
                           cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=WAIT_S)
        assert r.returncode == 0, r.stdout + r.stderr
        df, m = assert_valid_dataset(d, 2)
        assert_plausible_ctqs(df)
        batch = m["batches"][0]
        assert batch["scheduler"] == address
        assert batch["workers"] and set(batch["workers"]) <= workers
    finally:
        if worker is not None:
            stop(worker)
        stop(scheduler)


@pytest.mark.slow
def test_generate_16_with_defaults_from_a_clean_directory(tmp_path):
    """The issue's acceptance run: `hst dataset generate --n 16` with every default."""
    r = subprocess.run([str(Path(sys.executable).with_name("hst")), "dataset", "generate",
                        "--n", "16"], cwd=tmp_path, env=ENV, capture_output=True, text=True,
                       timeout=1800)
    assert r.returncode == 0, r.stdout + r.stderr
    df, m = assert_valid_dataset(tmp_path / "data_store" / "dataset", 16)
    assert_plausible_ctqs(df)
    assert m["space_hash"] and m["git_commit"]
