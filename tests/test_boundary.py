"""Issue 22: boundary designs in the data set, calibrated intervals, the per-CTQ champion.

The generation tests use the stand-in evaluator (``helpers.Fake``); the interval and
champion tests use analytic functions (``_surrogate_synth``): facts of the machinery, not
of the simulator.
"""
import json

import numpy as np
import pandas as pd
import pytest

from dataset.generate import generate
from dataset.sample import BOUNDARY_P, boundary_points, plan_batch
from dataset.space import DesignSpace
from helpers import Fake
from surrogate.conformal import (LEVEL, boundary_class, conformal_quantile, fit_interval,
                                 interval_factor)
from surrogate.data import CTQS
from pipelines.jobs.evaluation import read_dataset


# --- the sampler ---------------------------------------------------------------------------
def test_boundary_points_put_the_given_share_of_coordinates_on_a_bound():
    u = boundary_points(12, 5000, seed=3)
    on = np.isin(u, (0.0, 1.0))
    assert abs(on.mean() - BOUNDARY_P) < 0.01                   # binomial sd 0.0020
    assert abs((u == 0.0).mean() - (u == 1.0).mean()) < 0.01    # both bounds alike
    free = u[~on]
    assert abs(free.mean() - 0.5) < 0.01 and free.min() > 0 and free.max() < 1
    np.testing.assert_array_equal(u, boundary_points(12, 5000, seed=3))


def test_a_batch_gives_its_boundary_share_to_the_faces_and_corners():
    space = DesignSpace.default()
    plan = plan_batch(space, seed=1, batch=0, n=16, boundary_share=0.25)
    assert plan.n == 16 and plan.rule["n_boundary"] == 4
    u = space.to_unit(np.asarray(plan.values))
    on = np.isclose(u, 0.0, atol=1e-9) | np.isclose(u, 1.0, atol=1e-9)
    assert on[:12].sum() == 0                   # the Latin hypercube: inside the space
    assert on[12:].mean() > 0.3                 # the last four: on the bounds
    assert len(set(plan.sample_ids)) == 16


# --- the data set --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def grown(tmp_path_factory):
    d = tmp_path_factory.mktemp("bnd") / "ds"
    generate(d, 50, seed=2, batch_size=16, inline=True, evaluator=Fake(9999.0),
             progress=False, boundary_share=0.25, boundary_test=0.2)
    return d


def test_the_boundary_test_set_is_recorded_and_never_trained_on(grown):
    m = json.loads((grown / "_manifest.json").read_text())
    assert m["boundary"]["train_share"] == 0.25 and m["boundary"]["test_share"] == 0.2
    assert m["n_designs"] == 40 and m["n_boundary_test"] == 10     # 50 in all, 20 % test
    test_batches = [b for b in m["batches"] if b["sampling"].get("role") == "test"]
    assert sum(b["n"] for b in test_batches) == 10
    ds, edge = read_dataset(str(grown)), read_dataset(str(grown), part="test")
    assert len(ds.X) == 40 and len(edge.X) == 10
    assert not set(ds.sample_id) & set(edge.sample_id)
    assert boundary_class(edge.space.to_unit(edge.X.to_numpy())).mean() >= 0.9


def test_interior_held_out_designs_come_from_the_latin_hypercube_only(grown):
    m = json.loads((grown / "_manifest.json").read_text())
    edge_ids = {sid for b in m["batches"] if b["sampling"].get("n_boundary")
                for sid in b["sample_ids"][-b["sampling"]["n_boundary"]:]}
    ds = read_dataset(str(grown))
    held = set(ds.sample_id[ds.heldout_mask(0.2, 0)])
    assert len(edge_ids) == 10 and held and not held & edge_ids


def test_extending_keeps_the_share_and_grows_the_test_set(grown, tmp_path):
    import shutil
    d = tmp_path / "ds"
    shutil.copytree(grown, d)
    generate(d, 70, inline=True, evaluator=Fake(9999.0), progress=False)
    m = json.loads((d / "_manifest.json").read_text())
    assert m["n_designs"] == 56 and m["n_boundary_test"] == 14     # 70 in all, 20 % test
    new = [b for b in m["batches"] if b["batch"] >= 4 and not b["sampling"].get("role")]
    assert new and all(b["sampling"]["n_boundary"] == 4 for b in new)


@pytest.mark.parametrize("n", [7, 20, 48, 61])
def test_n_designs_means_the_designs_in_all(tmp_path, n):
    """``--n N`` labels N designs in all (issue 35), the boundary test set its stated share
    of them: counted in the batch files, not in the manifest's own figures."""
    import pandas as pd
    d = tmp_path / "ds"
    generate(d, n, seed=1, batch_size=8, inline=True, evaluator=Fake(9999.0), progress=False,
             boundary_share=0.25, boundary_test=0.2)
    rows = pd.concat([pd.read_parquet(p) for p in sorted(d.glob("batch-*.parquet"))])
    m = json.loads((d / "_manifest.json").read_text())
    tests = {b["batch"] for b in m["batches"] if b["sampling"].get("role") == "test"}
    assert len(rows) == n and rows.sample_id.is_unique
    assert rows.batch.isin(tests).sum() == round(0.2 * n) == m["n_boundary_test"]


def test_a_data_set_of_the_old_test_fraction_keeps_what_it_holds(grown, tmp_path):
    """A manifest that recorded the test set as 0.25 of the other designs (before the
    share of all) holds 40 + 10: asked for its 50 designs, nothing is labelled."""
    import shutil
    d = tmp_path / "ds"
    shutil.copytree(grown, d)
    path = d / "_manifest.json"
    m = json.loads(path.read_text())
    m["boundary"]["test_fraction"] = 0.25
    del m["boundary"]["test_share"]
    path.write_text(json.dumps(m))
    r = generate(d, 50, inline=True, evaluator=Fake(9999.0), progress=False)
    assert r.nothing_to_do and r.n_after == 50


# --- intervals -----------------------------------------------------------------------------
def test_conformal_quantile_is_the_finite_sample_rank():
    scores = np.random.default_rng(0).random(99)
    q = conformal_quantile(scores, 0.95)
    assert q == np.sort(scores)[94]                  # ceil(100 * 0.95) = 95th smallest


def _residual_sets(rng, n, sd_in, sd_b):
    """Unit designs, half inside and half on the faces, with CTQ errors of sd sd_in / sd_b."""
    U = np.vstack([rng.uniform(0.1, 0.9, (n, 12)), boundary_points(12, n, int(rng.integers(1e9)))])
    sd = np.r_[np.full(n, sd_in), np.full(n, sd_b)]
    Y = pd.DataFrame({c: rng.normal(0.0, sd) for c in CTQS})
    P = pd.DataFrame({c: np.zeros(2 * n) for c in CTQS})
    return U, Y, P, sd


def test_per_class_calibration_holds_its_level_inside_and_on_the_boundary():
    """A model without a std whose errors are 5x larger on the faces: one pooled width
    would cover nearly every interior error; the per-class widths hold 95 % on each."""
    rng = np.random.default_rng(7)
    U, Y, P, _ = _residual_sets(rng, 200, 0.2, 1.0)
    iv = fit_interval(U, Y, P, LEVEL)
    assert iv["kind"] == "constant" and iv["n"] == {"interior": 200, "boundary": 200}
    U2, Y2, _, _ = _residual_sets(rng, 4000, 0.2, 1.0)
    half = 1.959963984540054 * interval_factor(iv, U2)
    inside = np.abs(Y2.to_numpy()) <= half
    cls = boundary_class(U2)
    for cover in (inside[~cls].mean(), inside[cls].mean()):
        assert 0.93 <= cover <= 0.985
    pooled = np.quantile(np.abs(Y.to_numpy()), 0.95)
    assert (np.abs(Y2.to_numpy()[~cls]) <= pooled).mean() > 0.999


def test_a_model_std_is_rescaled_not_replaced():
    """Errors of sd 3 s for a model reporting s: the factor comes out near 3."""
    rng = np.random.default_rng(1)
    n = 400
    U = rng.uniform(0.1, 0.9, (n, 12))
    s = rng.uniform(0.5, 2.0, n)
    Y = pd.DataFrame({c: rng.normal(0.0, 3.0 * s) for c in CTQS})
    P = pd.DataFrame({**{c: np.zeros(n) for c in CTQS}, **{f"{c}_std": s for c in CTQS}})
    iv = fit_interval(U, Y, P)
    assert iv["kind"] == "scaled" and iv["n"]["boundary"] == 0
    for c in CTQS:
        assert 2.6 < iv["scale"]["interior"][c] < 3.4
        assert iv["scale"]["boundary"][c] == iv["scale"]["interior"][c]   # no boundary data


def test_gp_leave_one_out_is_a_gp_that_never_saw_the_design():
    """The closed form (Rasmussen & Williams eq. 5.12) against a GP conditioned on the
    other designs with the same hyper-parameters."""
    from sklearn.gaussian_process import GaussianProcessRegressor

    from _surrogate_synth import SPACE, analytic, design
    from surrogate.gp import _kernel
    from surrogate.registry import make_model
    X = design(40, seed=4)
    Y = analytic(X)
    Y[CTQS[1]] += np.random.default_rng(4).normal(0.0, 0.3, 40)     # a noisy CTQ
    gp = make_model("gp", n_restarts=0).fit(X, Y, space=SPACE)
    mean, std = gp.out_of_fold()
    U, Z = SPACE.to_unit(X.to_numpy()), gp.transform_.forward(Y[list(CTQS)].to_numpy())
    for i in (0, 17, 39):
        rest = np.arange(40) != i
        for k in range(4):
            h = gp.kernels_[k]
            g = GaussianProcessRegressor(_kernel(h["constant"], h["length_scale"], gp.nu,
                                                 h["noise"] or None, fixed=True),
                                         alpha=1e-10, optimizer=None).fit(U[rest], Z[rest, k])
            zm, zs = g.predict(U[[i]], return_std=True)
            zs = np.sqrt(zs ** 2 + 1e-10)     # a new label: plus the jitter alpha
            z = np.zeros((1, 4))
            z[0, k] = zm[0]
            s = np.ones((1, 4))
            s[0, k] = zs[0] * gp.std_scale_[k]
            ym, ys = gp.transform_.inverse(z, s)
            assert mean[i, k] == pytest.approx(ym[0, k], rel=1e-6, abs=1e-9)
            # a noise-free CTQ's leave-one-out variance is near the 1e-10 jitter: a
            # difference of O(1) terms, good to about 1e-13 absolute (1e-3 of it)
            assert std[i, k] == pytest.approx(ys[0, k], rel=1e-2 if h["noise"] < 1e-8 else 1e-6)


def test_training_designs_calibrate_the_interval_out_of_fold():
    """Cross-conformal: with no held-out calibration designs at all, the out-of-fold
    predictions of the 240 training designs set the band, and it holds 95 % of the
    errors of new designs (binomial sd 0.4 % on 3000)."""
    from _surrogate_synth import SPACE, analytic, design
    from pipelines.jobs.evaluation import Data
    from pipelines.jobs.training import calibrate_interval
    from surrogate.data import Dataset
    from surrogate.registry import make_model
    rng = np.random.default_rng(5)

    def noisy(X):
        Y = analytic(X)
        return Y + rng.normal(0.0, 1.0, Y.shape) * np.array([0.5, 0.5, 3.0, 0.0])

    X = design(240, seed=5)
    ds = Dataset(X, noisy(X), pd.Series([f"d{i}" for i in range(240)]), SPACE, "", 240, 0)
    data = Data(ds, {}, np.zeros(240, bool), "")
    gp = make_model("gp", n_restarts=0).fit(data.train.X, data.train.Y, space=SPACE)
    iv = calibrate_interval(gp, data)
    assert iv["n_out_of_fold"] == 240 and iv["n"]["interior"] == 240
    Xn = design(3000, seed=6)
    Yn = noisy(Xn)
    P = gp.predict(Xn, return_std=True)
    for c in CTQS[:3]:
        cover = (np.abs(Yn[c] - P[c]) <= 1.959963984540054 * P[f"{c}_std"]).mean()
        assert 0.92 <= cover <= 0.98, (c, cover)


# --- the champion per CTQ ------------------------------------------------------------------
def analytic_data():
    """120 designs of the analytic test function, the first 40 held out."""
    from _surrogate_synth import SPACE, analytic, design
    from pipelines.jobs.evaluation import Data
    from surrogate.data import Dataset
    X = design(120, seed=1)
    ds = Dataset(X, analytic(X), pd.Series([f"d{i}" for i in range(120)]), SPACE, "", 120, 0)
    test = np.zeros(120, bool)
    test[:40] = True
    return Data(ds, {}, test, "")


def test_the_champion_answers_each_ctq_with_its_chosen_model(tmp_path):
    from _surrogate_synth import SPACE
    from pipelines.jobs.training import compose_champion
    from surrogate.registry import load_model, make_model

    data = analytic_data()
    rng = np.random.default_rng(0)
    good = make_model("gp", n_restarts=0).fit(data.train.X, data.train.Y, space=SPACE)
    noisy = data.train.Y.copy()
    noisy[CTQS[2]] += rng.normal(0, 5.0, len(noisy))     # the GP trained on a noisy CTQ 2
    bad = make_model("gp", n_restarts=0, noise=None).fit(data.train.X, noisy, space=SPACE)
    champ, table = compose_champion({"a": bad, "b": good}, data)
    assert champ.choice[CTQS[2]] == "b"
    P, Pa, Pb = (m.predict(data.test.X) for m in (champ, bad, good))
    for c in CTQS:
        src = Pb if champ.choice[c] == "b" else Pa
        np.testing.assert_array_equal(P[c].to_numpy(), src[c].to_numpy())
    chosen = table[table.chosen]
    assert sorted(chosen.ctq) == sorted(CTQS)
    for _, r in chosen.iterrows():     # the chosen one has the lowest worse-of score
        assert r["worse"] == table[table.ctq == r["ctq"]]["worse"].min()
    # saved and loaded: the same answers; a models directory means its champion
    champ.save(str(tmp_path / "models" / "champion"))
    again = load_model(str(tmp_path / "models" / "champion"))
    pd.testing.assert_frame_equal(again.predict(data.test.X), P)
    from pipelines.tracking.registry import load_surrogate
    via_dir, _ = load_surrogate(str(tmp_path / "models"))
    pd.testing.assert_frame_equal(via_dir.predict(data.test.X), P)


def test_a_choice_the_designs_cannot_make_goes_to_the_preferred_model():
    """Two models with the same answers cannot be told apart by any designs: the one
    listed first in PREFERENCE answers, though the tie rule of equal scores (the first in
    the models' order) would take the other. A model trained on a noisy CTQ is told apart
    and never answers that CTQ."""
    from _surrogate_synth import SPACE
    from pipelines.jobs.training import PREFERENCE, compose_champion
    from surrogate.registry import make_model

    data = analytic_data()
    gp = make_model("gp", n_restarts=0).fit(data.train.X, data.train.Y, space=SPACE)
    first, later = PREFERENCE[0], PREFERENCE[-1]
    champ, table = compose_champion({later: gp, first: gp}, data)
    assert all(champ.choice[c] == first for c in CTQS), champ.choice
    assert set(table[table.lowest].model) == {later}
    noisy = data.train.Y.copy()
    noisy[CTQS[2]] += np.random.default_rng(0).normal(0, 5.0, len(noisy))
    bad = make_model("gp", n_restarts=0, noise=None).fit(data.train.X, noisy, space=SPACE)
    champ, table = compose_champion({first: bad, later: gp}, data)
    assert champ.choice[CTQS[2]] == later
    row = table[table.chosen & (table.ctq == CTQS[2])].iloc[0]
    assert row["lowest"] and row["told_apart"]


# --- the optimiser's confirmation ------------------------------------------------------------
def _result(full, sur, std, constraints=()):
    return {"full_model": {"status": "ok", **full}, "surrogate": sur, "surrogate_std": std,
            "constraints": list(constraints)}


def test_an_optimum_is_confirmed_only_inside_the_interval_and_half_a_psi():
    from pipelines.design.infill import confirmation_verdict as verdict
    c = CTQS
    sur = {c[0]: 25.0, c[1]: 25.0, c[2]: 200.0, c[3]: 2.0}
    std = {c[0]: 0.2, c[1]: 0.2, c[2]: 2.0, c[3]: 0.05}
    ok, why = verdict(_result({c[0]: 25.3, c[1]: 24.8, c[2]: 203.0, c[3]: 2.05}, sur, std))
    assert ok and not why
    # 0.45 psi off: outside the interval of +-1.96 x 0.2 = 0.39 psi
    ok, why = verdict(_result({c[0]: 25.45, c[1]: 25.0, c[2]: 200.0, c[3]: 2.0}, sur, std))
    assert not ok and c[0] in why[0]
    # a wide interval does not excuse more than 0.5 psi on a neutral pressure
    wide = dict(std, **{c[1]: 1.0})
    ok, why = verdict(_result({c[0]: 25.0, c[1]: 25.6, c[2]: 200.0, c[3]: 2.0}, sur, wide))
    assert not ok and "0.5 psi" in why[0]
    # a constraint that fails on the full model
    con = [{"ctq": c[2], "op": ">=", "value": 201.0, "full_model": 200.5,
            "satisfied_full_model": False}]
    ok, why = verdict(_result({c[0]: 25.0, c[1]: 25.0, c[2]: 200.5, c[3]: 2.0}, sur, std, con))
    assert not ok and "constraint" in why[0]
    ok, why = verdict({"full_model": {"status": "failed", "error": "NotSettledError: x"},
                       "surrogate": sur, "surrogate_std": std, "constraints": []})
    assert not ok and "NotSettledError" in why[0]


def test_infill_designs_start_at_the_optimum_and_stay_near_it_in_the_space():
    from pipelines.design.infill import STEP, infill_designs
    space = DesignSpace.default()
    u = np.full(space.d, 0.5)
    u[:3] = [0.0, 1.0, 0.0]                           # an optimum on three bounds
    x0 = space.from_unit(u[None, :])[0]
    design = dict(zip(space.names, x0))
    fixed = {"pump_speed_rpm": design["pump_speed_rpm"]}
    X = infill_designs(space, design, fixed, n=4, seed=1)
    np.testing.assert_array_equal(X[0], x0)
    assert np.all(X[:, 0] == x0[0])                   # the fixed parameter held
    U = space.to_unit(X)
    assert np.all((U >= -1e-12) & (U <= 1 + 1e-12))   # inside the space
    step = np.abs(U[1:, 1:] - U[0, 1:])
    assert 0 < step.mean() < 3 * STEP and len({tuple(r) for r in X}) == 4


def test_a_constraint_binds_on_the_edge_of_the_interval():
    """mean 24.9 +- 0.1 (sd) against <= 25: the mean meets it, the 95 % edge (25.096) not."""
    from pipelines.design.queries import _violation
    Y = np.array([[24.9, 24.0, 210.0, 2.0], [24.7, 24.0, 210.0, 2.0]])
    S = np.full_like(Y, 0.1)
    cons = [(CTQS[0], "<=", 25.0), (CTQS[2], ">=", 200.0)]
    scale = np.ones(4)
    assert np.all(_violation(Y, cons, scale) == 0.0)
    v = _violation(Y, cons, scale, S, 1.959963984540054)
    assert v[0] == pytest.approx(24.9 + 0.196 - 25.0, abs=1e-3) and v[1] == 0.0
