"""Faults cost nothing (issue 38): a killed retrain, a full disk, a damaged tracking store,
a dead tracking server's runs, lost Dask results and workers, a lost scheduler, a deep
JSON body to ``hst serve``. Each is reproduced on small data (a synthetic data set, the
reduced model, a few full-model designs) and ends as a user can act on: the previous work
whole, one line saying what happened, the documented exit code."""
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers import ROOT, run_hst, synthetic_rom

ENV = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
       "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}


def hst(*args):
    return [sys.executable, "-m", "pipelines.cli", *args]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A synthetic data set and a model directory of the reduced model trained on it."""
    base = tmp_path_factory.mktemp("faults")
    ds, models = synthetic_rom(base, 60)
    return {"base": base, "ds": ds, "models": models}


def copy_models(trained, tmp_path) -> Path:
    import shutil
    d = tmp_path / "models"
    shutil.copytree(trained["models"], d)
    return d


def answer(models) -> str:
    r = subprocess.run(hst("query", "--model", str(models), "--set", "pump_speed_rpm=1000",
                           "--json"), cwd=ROOT, env=ENV, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    return r.stdout


# --- a model directory is written whole or not at all -------------------------------------
def test_a_retrain_killed_midway_leaves_the_previous_models_whole(trained, tmp_path):
    """SIGKILL a retrain of every model once its first model is saved: the directory is
    the old training, bit for bit, and answers as before; the killed run's staging
    directory is removed by the next training."""
    models = copy_models(trained, tmp_path)
    before = (models / "models.json").read_text()
    first = answer(models)
    proc = subprocess.Popen(hst("train", "--dataset", str(trained["ds"]), "--model", "all",
                                "--out", str(models), "--no-tracking"), cwd=ROOT, env=ENV,
                            start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    staging = tmp_path / f".models.staging-{proc.pid}"
    t0 = time.time()
    while not (staging / "rom" / "model.json").exists():
        assert proc.poll() is None and time.time() - t0 < 300
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert (models / "models.json").read_text() == before
    assert answer(models) == first
    assert staging.exists()                 # what the killed run left, beside the models
    rc, _, err = run_hst(["train", "--dataset", str(trained["ds"]), "--model", "rom", "--out",
                          str(models), "--no-tracking"])
    assert rc == 0, err
    assert not staging.exists()


def test_a_mixed_or_incomplete_directory_is_refused_by_every_reader(trained, tmp_path):
    models = copy_models(trained, tmp_path)
    split = json.loads((models / "split.json").read_text())
    split["test_ids"] = split["test_ids"][:-1]              # another training's split
    (models / "split.json").write_text(json.dumps(split))
    for argv in (["query", "--model", str(models), "--set", "pump_speed_rpm=1000"],
                 ["evaluate", "--dataset", str(trained["ds"]), "--models", str(models),
                  "--no-tracking"]):
        rc, out, err = run_hst(argv)
        assert rc == 2 and "mixes trainings: split.json" in err and "Traceback" not in err
    (models / "models.json").unlink()
    rc, out, err = run_hst(["evaluate", "--dataset", str(trained["ds"]), "--models",
                            str(models), "--no-tracking"])
    assert rc == 2 and "incomplete" in err and "models.json" in err


def test_a_full_disk_gives_one_line_and_leaves_the_previous_models(trained, tmp_path):
    """``ulimit -f`` (40 kB) on a retrain of the GP: exit 1, one line naming the model
    directory, the previous models whole."""
    models = copy_models(trained, tmp_path)
    before = (models / "models.json").read_text()

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (40_000, 40_000))

    r = subprocess.run(hst("train", "--dataset", str(trained["ds"]), "--model", "gp", "--out",
                           str(models), "--no-tracking"), cwd=ROOT, env=ENV,
                       capture_output=True, text=True, timeout=600, preexec_fn=small_files)
    assert r.returncode == 1, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("hst: error")]
    assert len(lines) == 1 and str(models) in lines[0] and "as they were" in lines[0]
    assert "Traceback" not in r.stderr
    assert (models / "models.json").read_text() == before
    assert not list(tmp_path.glob(".models.staging-*"))


def test_a_retrain_keeps_the_directory_s_growth_record(trained, tmp_path):
    """The lines each evaluated run appends to ``history.jsonl`` (the report's "accuracy
    after each run") are the model directory's, not one training's: the swap of a
    retrain into place keeps them (it once dropped all but the last run's)."""
    from pipelines.reports.history import HISTORY_FILE
    models = copy_models(trained, tmp_path)
    lines = '{"n_designs": 30}\n{"n_designs": 60}\n'
    (models / HISTORY_FILE).write_text(lines)
    rc, _, err = run_hst(["train", "--dataset", str(trained["ds"]), "--model", "rom", "--out",
                          str(models), "--no-tracking"])
    assert rc == 0, err
    assert (models / HISTORY_FILE).read_text() == lines


# --- the tracking store is never in the way ------------------------------------------------
@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_a_damaged_tracking_store_does_not_stop_training(trained, tmp_path, damage):
    db = tmp_path / "mlruns.db"
    if damage == "garbage":
        db.write_bytes(os.urandom(8192))
    else:                                   # a real store, cut short
        rc, _, err = run_hst(["train", "--dataset", str(trained["ds"]), "--model", "rom",
                              "--out", str(tmp_path / "m0"), "--tracking-uri",
                              f"sqlite:///{db}"])
        assert rc == 0, err
        db.write_bytes(db.read_bytes()[:db.stat().st_size // 3])
    rc, out, err = run_hst(["train", "--dataset", str(trained["ds"]), "--model", "rom",
                            "--out", str(tmp_path / "m"), "--tracking-uri", f"sqlite:///{db}"])
    assert (tmp_path / "m" / "models.json").is_file()
    assert "Traceback" not in err and "models are saved" in err and "logs and registers" in err
    assert rc == 1


def test_runs_a_dead_store_left_running_are_marked_failed(tmp_path):
    from mlflow import MlflowClient

    from pipelines.tracking import store
    uri = f"sqlite:///{tmp_path}/mlruns.db"
    tr = store.setup(uri)
    dead = subprocess.Popen(["true"])
    dead.wait()
    client = MlflowClient(uri)
    run = client.create_run(tr.experiment_id, tags={store.TAG_HOST: __import__("socket")
                                                    .gethostname(),
                                                    store.TAG_PID: str(dead.pid)})
    mine = client.create_run(tr.experiment_id, tags={store.TAG_HOST: __import__("socket")
                                                     .gethostname(),
                                                     store.TAG_PID: str(os.getpid())})
    store.setup(uri)                         # the store answers again
    assert client.get_run(run.info.run_id).info.status == "FAILED"
    assert client.get_run(mine.info.run_id).info.status == "RUNNING"     # alive: kept


# --- lost workers and a lost scheduler -----------------------------------------------------
def test_a_result_lost_with_its_worker_is_waited_for_not_reported_failed(monkeypatch):
    """A finished design whose worker died before its result was fetched is recomputed by
    the scheduler: the run waits for it and records it once (issue 38: it used to abort
    with 'could not be evaluated (NoneType: None)')."""
    import distributed

    from dataset import cluster

    class Fut:
        def __init__(self, states, rec):
            self.states, self.rec = list(states), rec

        @property
        def status(self):
            return self.states[0]

        def result(self):
            return self.rec

        def exception(self):
            return None

        def release(self):
            pass

    class Client:
        status = "running"

        class scheduler:
            address = "tcp://fake"

        def __init__(self):
            self.futs = [Fut(["lost", "finished"], {"status": "ok", "x": 1}),
                         Fut(["finished"], {"status": "ok", "x": 2})]

        def submit(self, *a, **k):
            return self.futs.pop(0)

        def cancel(self, futs):
            pass

    calls = []

    def fake_wait(pending, timeout=None, return_when=None):
        done = set(pending)
        calls.append(len(done))
        for f in done:                      # after this round, a lost one is recomputed
            if f.states[0] == "lost" and len(calls) > 1:
                f.states.pop(0)
        return done, set()

    monkeypatch.setattr(distributed, "wait", fake_wait)

    class Plan:
        batch, n, sample_ids = 0, 2, ["a", "b"]

        def design(self, i):
            return {}

    class Space:
        def changes_for(self, d):
            return {}

    got = []
    cluster.run_on_dask(Client(), Plan(), Space(), [0, 1], {}, {}, None,
                        lambda sid, rec: got.append((sid, rec["x"])))
    assert sorted(got) == [("a", 1), ("b", 2)] and len(calls) == 2


DASK = str(Path(sys.executable).with_name("dask"))


def _start(cmd):
    return subprocess.Popen(cmd, cwd=ROOT, env=ENV, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _stop(proc):
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(timeout=30)


@pytest.mark.slow
def test_a_lost_scheduler_ends_with_one_line_and_exit_1_and_the_run_resumes(tmp_path):
    """Kill the scheduler of an external cluster once a design is journalled: exit 1 (a
    fault of the environment, not bad input), one line saying what was kept and how to
    resume; a new scheduler then completes the batch with every design once."""
    from helpers import assert_valid_dataset, free_port
    port = free_port()
    addr = f"tcp://127.0.0.1:{port}"
    sched = _start([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                    "--no-dashboard"])
    worker = _start([DASK, "worker", addr, "--nthreads", "1", "--no-dashboard"])
    d = tmp_path / "ds"
    try:
        gen = _start(hst("dataset", "generate", "--dir", str(d), "--n", "3", "--batch-size",
                         "3", "--boundary-share", "0", "--boundary-test", "0", "--scheduler",
                         addr, "--no-progress", "--design-timeout", "0"))
        journal = d / "_work" / "batch-00000.journal.jsonl"
        t0 = time.time()
        while not (journal.exists() and journal.read_text().strip()):
            assert gen.poll() is None and time.time() - t0 < 600, gen.stdout.read()
            time.sleep(0.1)
        _stop(sched)
        out, _ = gen.communicate(timeout=300)
        assert gen.returncode == 1, out
        err = [ln for ln in out.splitlines() if ln.startswith("hst: error")]
        assert len(err) == 1 and "scheduler" in err[0] and "resume" in err[0], out
        assert "Traceback" not in out
    finally:
        for p in (worker, sched):
            _stop(p)
    sched = _start([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                    "--no-dashboard"])
    worker = _start([DASK, "worker", addr, "--nthreads", "1", "--no-dashboard"])
    try:
        r = subprocess.run(hst("dataset", "generate", "--dir", str(d), "--n", "3",
                               "--scheduler", addr, "--no-progress"), cwd=ROOT, env=ENV,
                           capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, r.stdout + r.stderr
    finally:
        for p in (worker, sched):
            _stop(p)
    assert_valid_dataset(d, 3)


# --- a deep JSON body to hst serve -----------------------------------------------------------
@pytest.mark.slow
def test_a_deeply_nested_json_body_is_answered_4xx(job, tmp_path):
    """``hst serve`` answers a 100 000-deep nested JSON body with a client error, not 500."""
    import urllib.error
    import urllib.request

    from helpers import free_port, stop, venv_env, wait_http
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "pipelines.cli", "serve", "--model",
                             "champion", "--tracking-uri", job["uri"], "--port", str(port)],
                            env=venv_env(), start_new_session=True, cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_http(f"http://127.0.0.1:{port}/ping", proc, timeout=300)
        body = ("[" * 100_000 + "]" * 100_000).encode()
        req = urllib.request.Request(f"http://127.0.0.1:{port}/invocations", data=body,
                                     headers={"Content-Type": "application/json"})
        with pytest.raises(urllib.error.HTTPError) as exc:
            urllib.request.urlopen(req, timeout=60)
        assert 400 <= exc.value.code < 500
    finally:
        stop(proc)
