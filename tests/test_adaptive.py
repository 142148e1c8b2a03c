"""Adaptive data generation (issue 15): batches where the model is least sure, spread out,
recorded with the rule and the model, resumed as chosen, never in the held-out set."""
import numpy as np
import pandas as pd
import pytest

from dataset import adaptive, store
from dataset.generate import generate, repair
from dataset.space import DesignSpace
from pipelines.jobs.adaptive import adaptive_planner
from surrogate.data import CTQS
from pipelines.jobs.evaluation import read_dataset

from helpers import Fake, run_hst

HOT = "pump_speed_rpm"


class StubModel:
    """A model whose uncertainty grows with the pump speed (all CTQs alike)."""

    name = "stub"
    supports_std = True

    def __init__(self, space: DesignSpace):
        self.space_ = space
        self.calls = 0

    def predict(self, X, return_std=False, extrapolate=False):
        self.calls += 1
        p = self.space_.parameter(HOT)
        sd = (X[HOT].to_numpy(float) - p.lo) / (p.hi - p.lo)
        out = {c: np.zeros(len(X)) for c in CTQS}
        out.update({f"{c}_std": sd for c in CTQS})
        return pd.DataFrame(out)


class Killed(Exception):
    pass


class DiesAfter(Fake):
    """The Fake evaluator, killed after ``k`` designs."""

    def __init__(self, k):
        super().__init__(fail_above_rpm=1e9)
        self.k = k

    def __call__(self, changes, base, settings):
        if len(self.calls) >= self.k:
            raise Killed()
        return super().__call__(changes, base, settings)


@pytest.fixture
def grown(tmp_path):
    d = tmp_path / "ds"
    generate(d, 24, batch_size=12, inline=True, evaluator=Fake(fail_above_rpm=1e9), seed=5)
    return d


def planner_for(directory, **kw):
    space = DesignSpace.default()
    return adaptive_planner(directory, "stub", model=StubModel(space), info={"version": "7"},
                            **kw)


def test_greedy_picks_keep_their_distance():
    rng = np.random.default_rng(0)
    u = rng.random((2000, 3))
    score = u[:, 0]                              # best in the u0 = 1 face
    chosen = adaptive.pick_spread(score, u, None, 10, r_min=0.3)
    assert len(chosen) == 10
    d = np.linalg.norm(u[chosen][:, None] - u[chosen][None], axis=2)
    assert d[np.triu_indices(10, 1)].min() >= 0.3
    assert u[chosen, 0].mean() > 0.75, "the picks sit where the score is high"


def test_adaptive_batch_goes_where_the_model_is_unsure_and_is_recorded(grown):
    generate(grown, 32, inline=True, evaluator=Fake(fail_above_rpm=1e9),
             planner=planner_for(grown, n_candidates=4096))
    m = store.read_manifest(grown)
    last = m["batches"][-1]
    rule = last["sampling"]
    assert rule["rule"] == adaptive.RULE and rule["model"]["name"] == "stub"
    assert rule["model"]["version"] == "7" and rule["candidates"] == 4096
    assert [b["sampling"]["rule"] for b in m["batches"][:2]] == ["lhs", "lhs"]
    rows = store.load_dataset(grown)
    chosen = rows[rows.batch == last["batch"]]
    space = DesignSpace.default()
    p = space.parameter(HOT)
    # the candidates are uniform; the chosen ones lie in the upper part of the hot range
    assert ((chosen[HOT] - p.lo) / (p.hi - p.lo)).mean() > 0.7
    assert rule["score_chosen_mean"] > 2 * rule["score_candidates_mean"]
    assert [list(v) for v in chosen[list(space.names)].to_numpy()] == last["values"]
    rc, out, _ = run_hst(["dataset", "status", "--dir", str(grown)])
    assert rc == 0 and f"{adaptive.RULE} (stub, version 7)" in out


def test_a_killed_adaptive_batch_resumes_with_the_designs_it_had_chosen(grown):
    planner = planner_for(grown, n_candidates=2048)
    with pytest.raises(Killed):
        generate(grown, 32, inline=True, evaluator=DiesAfter(3), planner=planner)
    (work,) = store.Work.pending(grown)
    chosen = work.read_plan()["sample_ids"]
    assert work.read_plan()["rule"]["rule"] == adaptive.RULE
    assert len(work.records()) == 3
    again = Fake(fail_above_rpm=1e9)
    generate(grown, 32, inline=True, evaluator=again)    # no model any more: plan stands
    assert len(again.calls) == len(chosen) - 3, "only the designs not yet labelled"
    m = store.read_manifest(grown)
    assert m["batches"][-1]["sample_ids"] == chosen
    assert m["batches"][-1]["sampling"]["rule"] == adaptive.RULE


def test_a_damaged_adaptive_batch_is_repaired_from_its_recorded_designs(grown):
    generate(grown, 32, inline=True, evaluator=Fake(fail_above_rpm=1e9),
             planner=planner_for(grown, n_candidates=1024))
    m = store.read_manifest(grown)
    before = store.load_dataset(grown).sort_values("sample_id").reset_index(drop=True)
    path = grown / m["batches"][-1]["file"]
    path.unlink()
    fixed = repair(grown, inline=True, evaluator=Fake(fail_above_rpm=1e9))
    assert [p["batch"] for p in fixed] == [m["batches"][-1]["batch"]]
    after = store.load_dataset(grown).sort_values("sample_id").reset_index(drop=True)
    pd.testing.assert_frame_equal(before.drop(columns="wall_s"), after.drop(columns="wall_s"))


def test_adaptive_designs_are_never_held_out(grown):
    generate(grown, 48, inline=True, evaluator=Fake(fail_above_rpm=1e9),
             planner=planner_for(grown, n_candidates=2048))
    ds = read_dataset(str(grown))
    m = store.read_manifest(grown)
    adaptive_ids = {s for b in m["batches"] if b["sampling"]["rule"] != "lhs"
                    for s in b["sample_ids"]}
    assert len(adaptive_ids) == 24
    test = ds.heldout_mask(0.2, 0)
    held = set(ds.sample_id[test])
    assert not held & adaptive_ids
    assert len(held) == round(0.2 * 24), "a fifth of the space-filling designs"
    # before the adaptive batches the same space-filling designs were held out
    lhs_only = ds.subset(~ds.sample_id.isin(adaptive_ids).to_numpy())
    assert set(lhs_only.sample_id[lhs_only.heldout_mask(0.2, 0)]) == held


def test_adaptive_cli_refuses_what_it_cannot_do(tmp_path, grown):
    rc, _, err = run_hst(["dataset", "generate", "--dir", str(tmp_path / "none"), "--n", "8",
                          "--adaptive", "champion"])
    assert rc == 2 and "has no designs yet" in err
    rc, _, err = run_hst(["dataset", "generate", "--dir", str(grown), "--n", "30",
                          "--adaptive", "champion", "--candidates", "0"])
    assert rc == 2 and "--candidates = 0 is out of range" in err
    rc, _, err = run_hst(["train", "--dataset", str(grown), "--model", "rom", "--out",
                          str(tmp_path / "models"), "--no-tracking"])
    assert rc == 0, err
    rc, _, err = run_hst(["dataset", "generate", "--dir", str(grown), "--n", "30",
                          "--adaptive", str(tmp_path / "models" / "rom")])
    assert rc == 2 and "gives no uncertainty" in err and "Traceback" not in err
    assert store.read_manifest(grown)["n_designs"] == 24, "nothing labelled"


def test_pipeline_sampling_must_be_lhs_or_adaptive(tmp_path):
    pipe = tmp_path / "p.toml"
    pipe.write_text('[generate]\ndir = "d"\ntarget = 4\nsampling = "random"\n')
    rc, _, err = run_hst(["pipeline", "run", str(pipe)])
    assert rc == 2 and "sampling = 'random' must be one of lhs, adaptive" in err
