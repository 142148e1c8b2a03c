"""The design timeout on a real Dask cluster: a design's clock starts when it starts to
execute (not while it waits in a worker's queue), the default limit follows the design
times measured in the run, and restarting a hung design's worker loses no finished
design.

The designs here are stand-ins (``helpers.Sleeper``) whose durations are set by the test,
so every limit is a stated multiple of a stated design time: nothing depends on how
fast the machine is.
"""
from types import SimpleNamespace

import pytest

from dataset.cluster import DesignTimeout, run_on_dask
from dataset.sample import BatchPlan
from helpers import Sleeper

HANG_S = 3600.0
"""A hung design: far longer than any limit below."""


def plan_of(run_s):
    """A batch whose design i runs for run_s[i] seconds."""
    ids = [f"d{i}" for i in range(len(run_s))]
    return BatchPlan(0, 0, 0, "h", ["sample", "run_s"], ids,
                     [[float(i), float(s)] for i, s in enumerate(run_s)])


IDENTITY = SimpleNamespace(changes_for=lambda design: {"sample": int(design["sample"]),
                                                       "run_s": design["run_s"]})


@pytest.fixture(scope="module")
def cluster():
    from distributed import Client, LocalCluster
    from dataset.cluster import quiet_distributed
    quiet_distributed()
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=":0") as lc, Client(lc) as client:
        yield client


def run(client, run_s, timeout, tmp_path):
    log = tmp_path / "calls.txt"
    got = {}
    run_on_dask(client, plan_of(run_s), IDENTITY, list(range(len(run_s))), {}, None,
                Sleeper(log), lambda sid, rec: got.setdefault(sid, []).append(rec), timeout)
    calls = [int(x) for x in log.read_text().split()] if log.exists() else []
    return got, calls


def test_the_limit_is_a_multiple_of_the_design_time_measured_in_the_run():
    t = DesignTimeout(factor=10.0, reference_s=2.0)
    assert t.limit_s() == pytest.approx(20.0)            # the warm-up design alone
    for wall in (3.0, 5.0):
        t.observe({"status": "ok", "wall_s": wall})
    t.observe({"status": "failed", "wall_s": 0.1})        # says nothing of healthy designs
    assert t.limit_s() == pytest.approx(20.0)            # fewer than MIN_OBSERVED
    t.observe({"status": "ok", "wall_s": 4.0})
    assert t.limit_s() == pytest.approx(40.0)            # 10 x the batch's median, 4 s
    t.start_batch()
    assert t.limit_s() == pytest.approx(20.0)
    assert DesignTimeout(fixed_s=7.0).limit_s() == 7.0 and DesignTimeout(fixed_s=0.0).limit_s() is None


def test_a_design_waiting_in_a_worker_queue_is_not_timed_out(cluster, tmp_path):
    """One worker, three designs of 0.6 limits each: every one runs within the limit,
    though the later ones wait in the worker's queue (the scheduler hands a worker more
    than one design) for longer than the limit less their own run."""
    limit = 2.5
    got, calls = run(cluster, [0.6 * limit] * 3, DesignTimeout(fixed_s=limit), tmp_path)
    assert sorted(got) == ["d0", "d1", "d2"]
    assert all(len(r) == 1 and r[0]["status"] == "ok" for r in got.values()), got
    assert sorted(calls) == [0, 1, 2]


def test_a_hung_design_times_out_and_its_worker_restart_loses_no_finished_design(cluster,
                                                                                 tmp_path):
    """One worker, seven designs of 0.3 s and one hung one (the fourth); the limit is 10 x
    the measured design time (the warm-up reference 0.3 s: 3 s). The hung design is
    recorded failed with a timeout after 3-8 s of its own; every other design is recorded
    once and evaluated once: none of the three the worker had finished before it is
    computed again after the restart."""
    run_s = [0.3] * 3 + [HANG_S] + [0.3] * 4
    t = DesignTimeout(factor=10.0, reference_s=0.3)
    got, calls = run(cluster, run_s, t, tmp_path)
    assert sorted(got) == [f"d{i}" for i in range(8)]
    assert all(len(r) == 1 for r in got.values())
    hung = got["d3"][0]
    assert hung["status"] == "failed" and hung["error"].startswith("timeout: "), hung
    assert 3.0 <= hung["wall_s"] < 8.0
    assert all(got[f"d{i}"][0]["status"] == "ok" for i in (0, 1, 2, 4, 5, 6, 7))
    assert sorted(calls) == list(range(8)), calls        # each design started once
