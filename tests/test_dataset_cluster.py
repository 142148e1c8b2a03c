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

from helpers import assert_plausible_ctqs, assert_valid_dataset

ROOT = Path(__file__).resolve().parents[1]
DASK = str(Path(sys.executable).with_name("dask"))
ENV = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
       "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
WAIT_S = 400  # the first run after a change of highfid compiles numba (cached afterwards)
PLAIN = ("--boundary-share", "0", "--boundary-test", "0")
"""These tests are about kills, hangs and locks: plain Latin-hypercube batches, no
boundary designs (tests/test_boundary.py covers those)."""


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


def wait_for_journal(proc, d):
    """Until the first design of the run ``proc`` is journalled in data set ``d``."""
    t0 = time.time()
    while not journal_lines(d):
        assert proc.poll() is None, proc.stdout.read()
        assert time.time() - t0 < WAIT_S, "no design journalled in time"
        time.sleep(0.05)


@pytest.mark.slow   # 24 s; a worker killed mid-batch (below) stays in make test
def test_sigkill_mid_batch_then_resume_completes_exactly_the_batch(tmp_path):
    d = tmp_path / "ds"
    n = 3
    cmd = hst("dataset", "generate", *PLAIN, "--n", str(n), "--batch-size", str(n), "--workers", "1",
              "--dir", str(d), "--no-progress")
    proc = start(cmd)
    try:
        wait_for_journal(proc, d)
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


@pytest.mark.slow   # 27 s; the local cluster's runs (a killed worker, the lock) stay in make test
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
        r = subprocess.run(hst("dataset", "generate", *PLAIN, "--n", "2", "--dir", str(d),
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
    """The issue's acceptance run: `hst dataset generate --n 20` with every default."""
    r = subprocess.run([str(Path(sys.executable).with_name("hst")), "dataset", "generate",
                        "--n", "20"], cwd=tmp_path, env=ENV, capture_output=True, text=True,
                       timeout=1800)
    assert r.returncode == 0, r.stdout + r.stderr
    # 20 designs in all: 16 (4 of them on the boundary) and the boundary test set, 20 %
    df, m = assert_valid_dataset(tmp_path / "data_store" / "dataset", 16 + 4)
    assert m["n_designs"] == 16 and m["n_boundary_test"] == 4
    assert_plausible_ctqs(df)
    assert m["space_hash"] and m["git_commit"]


HANG_RPM = 1433.4
"""With 3 designs, the Latin hypercube puts one pump speed in each third of 700-1800 rpm:
exactly one design lies above this value and hangs (``dataset.label.FAULT_HANG_ENV``)."""
TIMEOUT_FACTOR = 10.0
"""The hang tests run on the default limit (a multiple of the warm-up design's wall time,
measured by the run on its own workers) at this factor: above the slowest designs of the
space (about 5.5 x the nominal design), far below the hang (a day)."""


def assert_hang_recorded(d):
    """The hung design failed with a timeout once it had run for the limit, the limit
    was TIMEOUT_FACTOR x the measured warm-up design, and the others were labelled."""
    from dataset import store
    df = store.load_dataset(d, status="all")
    assert len(df) == 3 and df["sample_id"].is_unique
    limit = store.read_manifest(d)["batches"][0]["design_timeout"]
    assert limit["limit_s"] == pytest.approx(TIMEOUT_FACTOR * limit["warm_up_design_s"])
    hung = df[df["pump_speed_rpm"] > HANG_RPM]
    assert len(hung) == 1
    assert (hung["status"] == "failed").all()
    assert hung["error"].iloc[0].startswith("timeout: ")
    assert limit["limit_s"] <= hung["wall_s"].iloc[0] < limit["limit_s"] + 5.0
    rest = df[df["pump_speed_rpm"] <= HANG_RPM]
    assert (rest["status"] == "ok").all(), rest[["status", "error"]]
    assert_plausible_ctqs(rest)
    return limit["limit_s"]


def processes_with_fault_env():
    """Live processes that carry the fault-injection variable in their environment: the
    ones this test started (the command, its workers and the restarted workers)."""
    mine = []
    for env in Path("/proc").glob("[0-9]*/environ"):
        try:
            if b"HST_FAULT_HANG_ABOVE_RPM=" in env.read_bytes():
                mine.append(env.parent.name)
        except OSError:
            continue
    return mine


def wait_gone(seconds=15.0):
    t0 = time.time()
    while processes_with_fault_env() and time.time() - t0 < seconds:
        time.sleep(0.2)
    return processes_with_fault_env()


@pytest.mark.slow
def test_a_hung_design_times_out_on_a_local_cluster_and_the_batch_goes_on(tmp_path):
    """Slow: the restart of a local cluster's worker and the finished designs it keeps are
    covered by test_dataset_timeout.py in seconds; this runs the command end to end."""
    d = tmp_path / "ds"
    env = {**ENV, "HST_FAULT_HANG_ABOVE_RPM": str(HANG_RPM)}
    t0 = time.time()
    r = subprocess.run(hst("dataset", "generate", *PLAIN, "--n", "3", "--batch-size", "3", "--workers",
                           "2", "--dir", str(d), "--timeout-factor", str(TIMEOUT_FACTOR),
                           "--no-progress", "-q"),
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=WAIT_S)
    wall = time.time() - t0
    assert r.returncode == 0, r.stdout + r.stderr
    assert "timed out" in r.stderr
    limit = assert_hang_recorded(d)
    print(f"local cluster: batch of 3 with one hung design in {wall:.1f} s "
          f"(limit {limit:.1f} s)")
    assert wait_gone() == [], "a worker of the run is still alive"


@pytest.mark.slow   # 47 s; the local cluster's timeout stays in make test (test_dataset_timeout)
def test_a_hung_design_times_out_on_a_scheduler_and_worker_pair(tmp_path):
    d = tmp_path / "ds"
    port = 18000 + os.getpid() % 1000
    sched = start([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                   "--no-dashboard"])
    env = {**ENV, "HST_FAULT_HANG_ABOVE_RPM": str(HANG_RPM)}
    worker = subprocess.Popen([DASK, "worker", f"tcp://127.0.0.1:{port}", "--nworkers", "1",
                               "--nthreads", "1", "--no-dashboard", "--local-directory",
                               str(tmp_path / "wd")], cwd=ROOT, env=env,
                              start_new_session=True, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    try:
        t0 = time.time()
        r = subprocess.run(hst("dataset", "generate", *PLAIN, "--n", "3", "--batch-size", "3",
                               "--scheduler", f"tcp://127.0.0.1:{port}", "--dir", str(d),
                               "--timeout-factor", str(TIMEOUT_FACTOR), "--no-progress",
                               "-q"),
                           cwd=ROOT, env=ENV, capture_output=True, text=True,
                           timeout=WAIT_S)
        wall = time.time() - t0
        assert r.returncode == 0, r.stdout + r.stderr
        limit = assert_hang_recorded(d)
        print(f"scheduler + worker: batch of 3 with one hung design in {wall:.1f} s "
              f"(limit {limit:.1f} s)")
    finally:
        stop(worker)
        stop(sched)
    assert wait_gone() == [], "a worker of the run is still alive"


def test_a_second_generate_on_the_same_directory_refuses_while_the_first_runs(tmp_path):
    """One writer per data set: the second command exits 75 at once, naming the holder;
    the first is not disturbed."""
    d = tmp_path / "ds"
    env = {**ENV, "HST_FAULT_HANG_ABOVE_RPM": "0"}          # the first one hangs: busy
    first = subprocess.Popen(hst("dataset", "generate", *PLAIN, "--n", "2", "--workers", "1",
                                 "--dir", str(d), "--design-timeout", "0", "--no-progress"),
                             cwd=ROOT, env=env, start_new_session=True,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        t0 = time.time()
        while not (d / "_work").exists():
            assert first.poll() is None, first.stdout.read()
            assert time.time() - t0 < WAIT_S
            time.sleep(0.1)
        t1 = time.time()
        second = subprocess.run(hst("dataset", "generate", *PLAIN, "--n", "2", "--dir", str(d),
                                    "--no-progress"), cwd=ROOT, env=ENV, capture_output=True,
                                text=True, timeout=120)
        assert second.returncode == 75
        assert "locked by another run" in second.stderr and str(first.pid) in second.stderr
        assert "Traceback" not in second.stderr
        assert time.time() - t1 < 60
        assert first.poll() is None
    finally:
        stop(first, signal.SIGKILL)
    assert wait_gone() == []


def test_a_worker_killed_mid_batch_loses_and_doubles_no_design(tmp_path):
    """SIGKILL one of the two workers of a local cluster while the batch runs: the
    scheduler moves its design to the other worker (its nanny restarts it); the batch
    holds every design exactly once, all labelled."""
    d = tmp_path / "ds"
    mark = f"HST_TEST_RUN={os.getpid()}-{time.time_ns()}"
    env = {**ENV, mark.split("=")[0]: mark.split("=")[1]}
    proc = subprocess.Popen(hst("dataset", "generate", *PLAIN, "--n", "4", "--batch-size", "4",
                                "--workers", "2", "--dir", str(d), "--no-progress"),
                            cwd=ROOT, env=env, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_for_journal(proc, d)
        workers = []
        for env_file in Path("/proc").glob("[0-9]*/environ"):
            try:
                if mark.encode() in env_file.read_bytes():
                    cmd = (env_file.parent / "cmdline").read_bytes()
                    if b"spawn_main" in cmd or b"multiprocessing" in cmd:
                        workers.append(int(env_file.parent.name))
            except OSError:
                continue
        assert workers, "no worker process found"
        os.kill(workers[0], signal.SIGKILL)
        out, _ = proc.communicate(timeout=WAIT_S)
        assert proc.returncode == 0, out
    finally:
        stop(proc, signal.SIGKILL)
    df, m = assert_valid_dataset(d, 4)
    assert (df["status"] == "ok").all(), df[["status", "error"]]
    assert_plausible_ctqs(df)
    recs = [json.loads(x) for x in journal_lines(d)] if journal_lines(d) else []
    assert recs == []                       # the batch was written, its journal removed


@pytest.mark.slow
def test_compiling_the_model_on_a_cold_cache_counts_against_no_design(tmp_path):
    """With an empty numba cache every worker compiles the kernels (tens of seconds);
    generation warms the workers up before the designs start, so a design timeout far
    below the compile time times no design out."""
    env = {**ENV, "HST_NUMBA_CACHE": str(tmp_path / "cold-cache")}
    r = subprocess.run(hst("dataset", "generate", *PLAIN, "--dir", str(tmp_path / "d"), "--n", "2",
                           "--workers", "2", "--design-timeout", "15", "-q"),
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=WAIT_S)
    assert r.returncode == 0, r.stdout + r.stderr
    df, _ = assert_valid_dataset(tmp_path / "d", 2)
    assert not df["error"].str.startswith("timeout").any(), df["error"].tolist()
    assert (df["status"] == "ok").any()
