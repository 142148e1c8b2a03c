"""Parquet store, journal and resume logic, with a stand-in evaluator (no simulation).

``assert_valid_dataset`` is shared with the cluster and pipeline tests.
"""
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from highfid import CTQ_NAMES
from dataset import store
from dataset.generate import generate
from dataset.label import evaluate_design
from dataset.sample import BatchPlan, plan_batch
from dataset.space import DesignSpace

from helpers import ROOT, Fake, assert_valid_dataset


def test_batches_rows_and_failures(tmp_path):
    fake = Fake()
    r = generate(tmp_path, 10, batch_size=4, inline=True, evaluator=fake, seed=5)
    assert r.batches == [0, 1, 2] and r.n_after == 10 and len(fake.calls) == 10
    df, m = assert_valid_dataset(tmp_path, 10)
    assert [b["n"] for b in m["batches"]] == [4, 4, 2]
    assert m["seed"] == 5 and len(m["seeds"]) == 3 and len(set(m["seeds"])) == 3
    fast = df["pump_speed_rpm"] > 1700
    assert (df.loc[fast, "status"] == "failed").all()
    assert (df.loc[~fast, "status"] == "ok").all()
    assert df.loc[fast, "error"].str.startswith("NotSettledError").all()
    assert np.allclose(df.loc[~fast, "starting_torque_nm"], df.loc[~fast, "pump_speed_rpm"] / 10)
    # load_dataset filters by status; pandas reads the directory with the prefixes
    assert len(store.load_dataset(tmp_path)) == int((~fast).sum())
    assert len(store.load_dataset(tmp_path, status="failed")) == int(fast.sum())
    assert len(store.load_dataset(tmp_path, status="all")) == 10
    every = pd.read_parquet(tmp_path, ignore_prefixes=[".", "_", "manifest"])
    assert len(every) == 10
    for b in m["batches"]:
        assert b["discrepancy_cd"] > 0 and b["n_ok"] + b["n_failed"] == b["n"]


def test_n_is_the_total_and_extending_never_repeats(tmp_path):
    fake = Fake()
    generate(tmp_path, 5, batch_size=3, inline=True, evaluator=fake)
    first = set(store.load_dataset(tmp_path, status=None)["sample_id"])
    assert len(first) == 5
    r = generate(tmp_path, 4, inline=True, evaluator=fake)
    assert r.nothing_to_do and len(fake.calls) == 5
    generate(tmp_path, 12, inline=True, evaluator=fake)  # batch size kept from the manifest
    df, m = assert_valid_dataset(tmp_path, 12)
    assert first <= set(df["sample_id"])
    assert [b["n"] for b in m["batches"]] == [3, 2, 3, 3, 1]
    assert len(fake.calls) == 12
    # max_batches caps a call
    r = generate(tmp_path, 100, inline=True, evaluator=fake, max_batches=1)
    assert r.batches == [5] and r.n_after == 15


def test_existing_data_set_keeps_its_space_and_seed(tmp_path):
    generate(tmp_path, 2, inline=True, evaluator=Fake())
    with pytest.raises(ValueError, match="seed"):
        generate(tmp_path, 4, seed=99, inline=True, evaluator=Fake())
    d = DesignSpace.default().to_dict()
    d["parameter"][0]["hi"] = 1700.0
    with pytest.raises(ValueError, match="differs from the space"):
        generate(tmp_path, 4, space=DesignSpace.from_dict(d), inline=True, evaluator=Fake())
    with pytest.raises(ValueError, match="^n = 0 is out of range"):
        generate(tmp_path, 0, inline=True, evaluator=Fake())


def test_a_data_set_keeps_the_formulation_it_was_made_with(tmp_path):
    """``--formulation`` pins a new data set's formulation in its manifest and every
    batch is labelled under it; asking an existing data set for another is refused."""
    seen = []

    def fake(changes, base, settings):
        seen.append(settings["formulation"])
        return Fake()(changes, base, settings)

    generate(tmp_path, 3, batch_size=3, inline=True, evaluator=fake, formulation="trimmed")
    assert store.read_manifest(tmp_path)["solver_settings"]["formulation"] == "trimmed"
    generate(tmp_path, 6, inline=True, evaluator=fake)          # extended, its own kept
    assert seen == ["trimmed"] * 6
    with pytest.raises(ValueError, match="formulation = reference differs from the "
                                         "formulation trimmed"):
        generate(tmp_path, 9, inline=True, evaluator=fake, formulation="reference")
    with pytest.raises(ValueError, match="'bogus' is not a formulation; choices: "
                                         "reference, fast, trimmed"):
        generate(tmp_path / "new", 3, inline=True, evaluator=fake, formulation="bogus")
    assert not (tmp_path / "new" / store.MANIFEST).exists()


def _start_batch(directory, n, fake):
    """Plan batch 0 as generate would, and journal ``fake`` results for some designs."""
    generate(directory, 1, inline=True, evaluator=fake, max_batches=0)  # manifest only
    space = DesignSpace.default()
    plan = plan_batch(space, 0, 0, n)
    work = store.Work(directory, 0)
    work.write_plan(plan.to_dict())
    return space, plan, work


def test_resume_evaluates_only_missing_designs_and_ignores_a_torn_line(tmp_path):
    fake = Fake()
    space, plan, work = _start_batch(tmp_path, 6, fake)
    base = store.read_manifest(tmp_path)["base_params"]
    for i in range(2):
        work.append(dict(fake(space.changes_for(plan.design(i)), base, None),
                         sample_id=plan.sample_ids[i]))
    with open(work.journal_path, "a") as f:  # killed in the middle of a journal write
        f.write('{"sample_id": "%s", "status": "o' % plan.sample_ids[2])
    fake.calls.clear()
    r = generate(tmp_path, 6, inline=True, evaluator=fake)
    assert r.batches == [0] and r.evaluated == 4
    assert len(fake.calls) == 4  # designs 2..5; the torn record is evaluated again
    df, _ = assert_valid_dataset(tmp_path, 6, plan.sample_ids)
    assert list(df["sample_id"]) == plan.sample_ids  # rows in plan order
    assert not (tmp_path / "_work").exists()


def test_resume_finishes_a_planned_batch_even_past_n(tmp_path):
    fake = Fake()
    _, plan, _ = _start_batch(tmp_path, 4, fake)
    r = generate(tmp_path, 2, inline=True, evaluator=fake)
    assert r.batches == [0]
    assert_valid_dataset(tmp_path, 4, plan.sample_ids)


def test_recovery_after_a_kill_between_rename_and_manifest(tmp_path):
    fake = Fake()
    generate(tmp_path, 4, batch_size=2, inline=True, evaluator=fake)
    m = store.read_manifest(tmp_path)
    m["batches"] = m["batches"][:1]  # the manifest update of batch 1 never happened
    store.write_manifest(tmp_path, m)
    (tmp_path / ".batch-00002.parquet.123.tmp").write_bytes(b"PAR1 half a file")
    # and a plan of batch 1 was still in _work
    stale = store.Work(tmp_path, 1)
    stale.write_plan(BatchPlan(1, 0, 0, "x", ["a"], ["id"], [[1.0]]).to_dict())
    r = generate(tmp_path, 4, inline=True, evaluator=fake)
    assert r.nothing_to_do and len(fake.calls) == 4
    df, m = assert_valid_dataset(tmp_path, 4)
    assert [b["batch"] for b in m["batches"]] == [0, 1]
    assert not stale.plan_path.exists()


def test_evaluate_design_records_an_invalid_design_as_failed():
    rec = evaluate_design({"pump_speed_rpm": 1e6}, {}, None)
    assert rec["status"] == "failed"
    assert "pump_speed_rpm" in rec["error"] and "out of range" in rec["error"]
    assert all(rec[k] is None for k in CTQ_NAMES)


def test_lock_is_exclusive_across_processes_and_reentrant(tmp_path):
    probe = ("import sys; from dataset import store\n"
             "try:\n    with store.lock(sys.argv[1]): pass\n"
             "except store.LockedError as e:\n    print(e); sys.exit(3)\n")
    with store.lock(tmp_path, what="test holder"):
        with store.lock(tmp_path):  # re-entrant in this process
            assert store.lock_holder(tmp_path) is not None
        p = subprocess.run([sys.executable, "-c", probe, str(tmp_path)], cwd=ROOT,
                           capture_output=True, text=True, timeout=120)
        assert p.returncode == 3, p.stderr
        assert "locked by another run" in p.stdout and str(os.getpid()) in p.stdout
        assert "test holder" in p.stdout
    assert store.lock_holder(tmp_path) is None
    p = subprocess.run([sys.executable, "-c", probe, str(tmp_path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr


def test_data_set_keeps_its_base_design_and_solver_settings(tmp_path):
    seen = []

    def spy(changes, base, settings):
        seen.append((dict(base), dict(settings)))
        return Fake()(changes, base, settings)

    generate(tmp_path, 1, inline=True, evaluator=spy)
    m = store.read_manifest(tmp_path)
    assert seen[0] == (m["base_params"], m["solver_settings"])
    # the model's nominal moves on; the data set keeps the base it was made with
    m["base_params"]["servo_mass"] = 2.0
    store.write_manifest(tmp_path, m)
    generate(tmp_path, 2, inline=True, evaluator=spy)
    assert seen[1][0]["servo_mass"] == 2.0
    m["base_params"]["servo_mass"] = -1.0  # no longer accepted by the model
    store.write_manifest(tmp_path, m)
    with pytest.raises(ValueError, match="servo_mass"):
        generate(tmp_path, 3, inline=True, evaluator=spy)


def test_load_dataset_columns_and_empty_data_set(tmp_path):
    generate(tmp_path, 6, inline=True, evaluator=Fake(fail_above_rpm=1500.0))
    df = store.load_dataset(tmp_path, columns=["sample_id", "torque_ripple_pct"])
    assert list(df.columns) == ["sample_id", "torque_ripple_pct"]
    assert df["torque_ripple_pct"].notna().all()
    empty = tmp_path / "empty"
    generate(empty, 1, inline=True, evaluator=Fake(), max_batches=0)
    e = store.load_dataset(empty)
    assert len(e) == 0 and "sample_id" in e.columns
    with pytest.raises(ValueError, match="status"):
        store.load_dataset(tmp_path, status="good")
