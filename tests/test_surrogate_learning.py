"""The learned models recover known smooth functions; the ensemble knows where it is unsure."""
import numpy as np
import pandas as pd
import pytest

from surrogate.target_transform import TargetTransform
from surrogate.data import CTQS
from surrogate.space import InputSpace, Dim
from surrogate.gp import GaussianProcess
from surrogate.metrics import r2_score
from surrogate.mlp import MLPEnsemble
from surrogate.registry import make_model

from _surrogate_synth import SPACE, analytic, design


@pytest.fixture(scope="module")
def data():
    X, Xt = design(300, seed=0), design(200, seed=1)
    return X, analytic(X), Xt, analytic(Xt)


@pytest.fixture(scope="module")
def mlp(data):
    X, Y, _, _ = data
    return MLPEnsemble(max_epochs=2500, random_state=0, threads=1).fit(X, Y, space=SPACE)


def test_mlp_recovers_a_smooth_function(mlp, data):
    _, _, Xt, Yt = data
    pred = mlp.predict(Xt)
    for c in CTQS:
        assert r2_score(Yt[c], pred[c]) > 0.99, c


def test_mlp_log_transforms_only_the_ctq_that_spans_decades(mlp):
    assert mlp.transform_.log == [False, False, False, True]


def test_gp_recovers_a_smooth_function_with_anisotropic_length_scales(data):
    X, Y, Xt, Yt = data
    gp = GaussianProcess(n_restarts=1).fit(X.iloc[:150], Y.iloc[:150], space=SPACE)
    pred = gp.predict(Xt)
    for c in CTQS:
        assert r2_score(Yt[c], pred[c]) > 0.99, c
    # CTQ 0 does not depend on the third input: its length scale is much longer there
    ls = gp.kernels_[0]["length_scale"]
    assert ls[2] > 5 * max(ls[0], ls[1])


def test_gp_tuned_on_a_subset_is_conditioned_on_every_training_design(data):
    """Hyper-parameters from 60 of 150 designs, then the GP through all 150: with a
    negligible noise level it interpolates the designs outside the subset as well."""
    X, Y, _, _ = data
    gp = GaussianProcess(n_restarts=0, max_hyper=60).fit(X.iloc[:150], Y.iloc[:150],
                                                         space=SPACE)
    assert gp.X_train_.shape[0] == 150
    pred = gp.predict(X.iloc[:150])
    for c in CTQS:
        scale = Y[c].iloc[:150].std()
        assert np.abs(pred[c] - Y[c].iloc[:150]).max() < 0.02 * scale, c


def test_log_transform_follows_the_bulk_of_a_ctq_not_its_extremes():
    """Within a factor 2.3 but three designs near zero (max / min = 350): no log; two
    decades throughout: log."""
    rng = np.random.default_rng(0)
    bulk = np.r_[rng.uniform(15.0, 35.0, 500), 0.1, 0.2, 0.5]
    decades = np.exp(rng.uniform(np.log(0.1), np.log(10.0), 503))
    assert TargetTransform.fit(np.column_stack([bulk, decades])).log == [False, True]


def test_mlp_training_is_reproducible(data):
    X, Y, Xt, _ = data
    a = MLPEnsemble(n_members=2, max_epochs=100, random_state=3).fit(X, Y, space=SPACE)
    b = MLPEnsemble(n_members=2, max_epochs=100, random_state=3).fit(X, Y, space=SPACE)
    pd.testing.assert_frame_equal(a.predict(Xt), b.predict(Xt), check_exact=True)


def test_ensemble_spread_grows_away_from_the_data():
    space = InputSpace((Dim("pump_speed_rpm", 0.0, 1.0), Dim("load_pressure_psi", 0.0, 1.0)))
    rng = np.random.default_rng(0)
    X = pd.DataFrame({"pump_speed_rpm": rng.uniform(0.0, 0.4, 200),
                      "load_pressure_psi": rng.uniform(0.0, 1.0, 200)})
    f = np.sin(3 * X.pump_speed_rpm) + X.load_pressure_psi
    Y = pd.DataFrame({c: f + k for k, c in enumerate(CTQS)})
    m = MLPEnsemble(random_state=0).fit(X, Y, space=space)
    grid = np.linspace(0.05, 0.95, 10)
    near = pd.DataFrame({"pump_speed_rpm": 0.2, "load_pressure_psi": grid})
    far = pd.DataFrame({"pump_speed_rpm": 0.95, "load_pressure_psi": grid})
    s_near = m.predict(near, return_std=True).filter(like="_std").to_numpy().mean()
    s_far = m.predict(far, return_std=True).filter(like="_std").to_numpy().mean()
    assert s_far > 3 * s_near


def test_the_default_mlp_predicts_with_as_many_full_data_members_as_a_calibrating_group(data):
    """The band is calibrated on the out-of-fold residuals of groups of ``n_members``
    networks; the prediction is the mean of as many networks trained on every design."""
    X, Y, Xt, _ = data
    m = MLPEnsemble(max_epochs=20, random_state=0).fit(X, Y, space=SPACE)
    groups, whole = m._outputs(m._inputs(Xt[SPACE.names].to_numpy()))
    assert groups.shape[:2] == (m.cv_folds, m.n_members) and whole.shape[0] == m.n_members
    mean = m.transform_.inverse(whole.mean(axis=0), None)[0]
    np.testing.assert_allclose(m.predict(Xt).to_numpy(), mean)


COVERAGE_RUNS = [("gp", 0, 1), ("mlp", 0, 1),
                 pytest.param("mlp", 1, 2, marks=pytest.mark.slow),
                 *[pytest.param("mlp", seed, threads, marks=pytest.mark.slow)
                   for seed in (2, 3, 4, 5) for threads in (1, 2)]]
"""(model, training seed, torch threads): the MLP's band must hold for any training run,
not for one seed (a run on another processor is another run: torch's kernels differ).
``make test`` runs the first two (the suite's time on two cores); ``make test-slow`` all."""


@pytest.mark.parametrize("name, seed, threads", COVERAGE_RUNS)
def test_the_95_percent_band_covers_about_95_percent_of_new_noisy_designs(name, seed, threads):
    """Labels with a known noise (sd 0.3 on three CTQs): after calibration (the MLP on the
    out-of-fold predictions of its 200 training designs, the GP on its leave-one-out
    residuals) mean +- 1.96 std holds 90-99 % of 400 designs the model never saw.

    The bounds follow from the sample sizes: a band whose true coverage is 0.95 holds a
    share of 400 new designs with sd sqrt(0.95 * 0.05 / 400) = 0.011, and a band fitted
    to 95 % of 200 calibration residuals has a true coverage with sd about
    sqrt(0.95 * 0.05 / 200) = 0.015; together sd 0.019, so 0.90 lies 2.7 sd below the
    target and 0.99 2.1 sd above. (A calibration on 30 validation designs had sd 0.04:
    its band held 0.8875 on one processor.)"""
    from surrogate.metrics import coverage
    rng = np.random.default_rng(5)
    X, Xt = design(200, 1), design(400, 2)
    noisy = lambda X: analytic(X).assign(**{c: analytic(X)[c] + rng.normal(0, 0.3, len(X))  # noqa: E731
                                            for c in CTQS[:3]})
    Y, Yt = noisy(X), noisy(Xt)
    extra = {"threads": threads} if name == "mlp" else {}
    model = make_model(name, random_state=seed, **extra).fit(X, Y, space=SPACE)
    P = model.predict(Xt, return_std=True)
    for c in CTQS[:3]:
        cov = coverage(Yt[c], P[c], P[f"{c}_std"])
        assert 0.90 <= cov <= 0.99, (c, cov)


def test_an_mlp_trained_by_adam_recovers_a_smooth_function(data):
    """Adam with early stopping (the physics MLP's residual network), one member per
    fold, on the same designs reaches the same R^2 floor as the default."""
    X, Y, Xt, Yt = data
    m = MLPEnsemble(solver="adam", hidden=(32, 32), n_members=1, max_epochs=1500,
                    random_state=0).fit(X, Y, space=SPACE)
    assert m.n_full_ == 0
    pred = m.predict(Xt)
    for c in CTQS:
        assert r2_score(Yt[c], pred[c]) > 0.99, c


def test_an_mlp_of_shared_networks_trained_by_lbfgs_recovers_a_smooth_function(data):
    """One network for all four CTQs (scikit-learn's MLPRegressor's layout, solver and
    penalty) on the same designs reaches the same R^2 floor as the default."""
    X, Y, Xt, Yt = data
    m = MLPEnsemble(solver="lbfgs", hidden=(32, 32), n_members=1, per_target=False,
                    max_epochs=400, alpha=1e-4, random_state=0).fit(X, Y, space=SPACE)
    pred = m.predict(Xt)
    for c in CTQS:
        assert r2_score(Yt[c], pred[c]) > 0.99, c
    with pytest.raises(ValueError, match="solver"):
        MLPEnsemble(solver="sgd").fit(X.iloc[:40], Y.iloc[:40], space=SPACE)
