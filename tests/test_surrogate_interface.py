"""The one model interface (surrogate.base): validation, extrapolation, persistence."""
import json

import numpy as np
import pandas as pd
import pytest
import torch

from surrogate.base import ExtrapolationError, NotFittedError
from surrogate.data import CTQS
from surrogate.registry import MODEL_NAMES, load_model, make_model

from _surrogate_synth import SPACE, analytic, design

FAST = {"mlp": dict(n_members=3, max_epochs=60, hidden=(16, 16)),
        "gp": dict(n_restarts=0),
        "hybrid": dict(gp_params=dict(n_restarts=0)),
        "rom": dict(fit_coefficients=False),
        "mlp_physics": dict(mlp_params=dict(n_members=3, max_epochs=60, hidden=(16, 16)),
                            rom_params=dict(fit_coefficients=False))}


@pytest.fixture(scope="module")
def fitted():
    X = design(40, seed=3)
    Y = analytic(X)
    return {n: make_model(n, **FAST[n]).fit(X, Y, space=SPACE) for n in MODEL_NAMES}


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_predict_names_missing_and_unknown_columns(fitted, name):
    X = design(5, seed=4)
    with pytest.raises(ValueError, match="missing columns \\['viscosity'\\]"):
        fitted[name].predict(X.drop(columns="viscosity"))
    with pytest.raises(ValueError, match="unknown columns \\['colour'\\]"):
        fitted[name].predict(X.assign(colour=1.0))


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_out_of_range_input_is_rejected_or_flagged(fitted, name):
    X = design(4, seed=5)
    X.loc[2, "pump_speed_rpm"] = 2500.0
    with pytest.raises(ExtrapolationError, match="pump_speed_rpm = 2500"):
        fitted[name].predict(X)
    out = fitted[name].predict(X, extrapolate=True)
    assert out["extrapolated"].tolist() == [False, False, True, False]
    assert list(out.columns[:4]) == list(CTQS)


def test_non_finite_and_non_frame_inputs_fail_clearly(fitted):
    X = design(3, seed=6)
    X.loc[1, "viscosity"] = np.nan
    with pytest.raises(ValueError, match="non-finite.*viscosity"):
        fitted["mlp"].predict(X)
    with pytest.raises(TypeError, match="DataFrame"):
        fitted["mlp"].predict(X.to_numpy())


def test_unfitted_model_says_so():
    with pytest.raises(NotFittedError, match="not fitted"):
        make_model("mlp").predict(design(2))


def test_std_only_from_models_that_have_it(fitted):
    X = design(3, seed=7)
    out = fitted["gp"].predict(X, return_std=True)
    assert all(f"{c}_std" in out for c in CTQS) and (out.filter(like="_std") >= 0).all().all()
    with pytest.raises(ValueError, match="no uncertainty"):
        fitted["rom"].predict(X, return_std=True)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_save_load_round_trip_reproduces_predictions_exactly(fitted, name, tmp_path):
    model = fitted[name]
    model.save(str(tmp_path / name))
    doc = json.loads((tmp_path / name / "model.json").read_text())
    assert doc["version"] and [d["name"] for d in doc["space"]["space"]] == SPACE.names
    back = load_model(str(tmp_path / name))
    X = design(25, seed=8)
    kw = {"return_std": True} if model.supports_std else {}
    pd.testing.assert_frame_equal(model.predict(X, **kw), back.predict(X, **kw), check_exact=True)


def test_mlp_weights_load_without_pickle(fitted, tmp_path):
    fitted["mlp"].save(str(tmp_path / "m"))
    tensors = torch.load(tmp_path / "m" / "weights.pt", weights_only=True)
    assert all(isinstance(t, torch.Tensor) for t in tensors.values())


def test_an_mlp_saved_before_lbfgs_was_the_default_loads_as_the_adam_model_it_is(tmp_path):
    """A ``model.json`` from before ``solver``, ``alpha`` and ``full_members`` were saved
    (Adam, no full-data members) loads as that model, not with today's L-BFGS defaults
    (``MLPEnsemble.params_before``), and predicts what it predicted; a refit of its
    ``params`` (``saved_params``, what ``hst infill``'s retraining reads) is Adam too."""
    from surrogate.mlp import MLPEnsemble
    X = design(40, seed=3)
    old = make_model("mlp", solver="adam", alpha=1e-4, full_members=0, n_members=2,
                     max_epochs=60, hidden=(16, 16)).fit(X, analytic(X), space=SPACE)
    old.save(str(tmp_path / "m"))
    path = tmp_path / "m" / "model.json"
    doc = json.loads(path.read_text())
    for key in ("solver", "alpha", "full_members"):
        del doc["params"][key]
    path.write_text(json.dumps(doc))
    back = load_model(str(tmp_path / "m"))
    assert back.get_params() == old.get_params() | {"hidden": [16, 16]}
    assert MLPEnsemble.saved_params(doc["params"])["solver"] == "adam"
    Xn = design(25, seed=8)
    pd.testing.assert_frame_equal(old.predict(Xn, return_std=True),
                                  back.predict(Xn, return_std=True), check_exact=True)


def test_an_alpha_per_ctq_needs_a_network_per_ctq():
    X = design(40, seed=3)
    with pytest.raises(ValueError, match="per_target"):
        make_model("mlp", per_target=False, max_epochs=5).fit(X, analytic(X), space=SPACE)
    with pytest.raises(ValueError, match="alpha"):
        make_model("mlp", alpha=[0.1, 0.1], max_epochs=5).fit(X, analytic(X), space=SPACE)


def test_loading_with_another_version_warns(fitted, tmp_path):
    fitted["rom"].save(str(tmp_path / "r"))
    path = tmp_path / "r" / "model.json"
    doc = json.loads(path.read_text())
    doc["version"] = "0.0.0-old"
    path.write_text(json.dumps(doc))
    with pytest.warns(UserWarning, match="0.0.0-old"):
        load_model(str(tmp_path / "r"))


def test_hybrid_with_an_mlp_learner_round_trips_and_a_bad_learner_is_named(tmp_path):
    X = design(40, seed=3)
    Y = analytic(X)
    model = make_model("hybrid", learner="mlp",
                       mlp_params=dict(n_members=2, max_epochs=40, hidden=(8,))).fit(X, Y, space=SPACE)
    model.save(str(tmp_path / "h"))
    back = load_model(str(tmp_path / "h"))
    assert back.learner == "mlp" and (tmp_path / "h" / "mlp" / "model.json").is_file()
    Xn = design(10, seed=9)
    pd.testing.assert_frame_equal(model.predict(Xn, return_std=True),
                                  back.predict(Xn, return_std=True), check_exact=True)
    with pytest.raises(ValueError, match="hybrid learner 'svm'"):
        make_model("hybrid", learner="svm")


def _champion_of(fitted):
    from surrogate.champion import PerCTQChampion
    choice = dict(zip(CTQS, ("hybrid", "gp", "rom", "hybrid")))
    return PerCTQChampion.of(choice, {n: fitted[n] for n in set(choice.values())})


@pytest.mark.parametrize("name", [*MODEL_NAMES, "champion"])
def test_asking_for_some_ctqs_gives_the_numbers_of_all_four(fitted, name):
    """``predict(ctqs=[...])`` (the explorer's curves: a reduced model then computes only
    that CTQ's group) returns those columns, equal to the full prediction's."""
    m = _champion_of(fitted) if name == "champion" else fitted[name]
    X = design(7, seed=8)
    full = m.predict(X, return_std=m.supports_std)
    for wanted in ([CTQS[0]], [CTQS[3]], [CTQS[1], CTQS[2]]):
        part = m.predict(X, return_std=m.supports_std, ctqs=wanted)
        cols = wanted + ([f"{c}_std" for c in wanted] if m.supports_std else [])
        assert list(part.columns) == cols
        pd.testing.assert_frame_equal(part, full[cols], check_exact=True)
    with pytest.raises(ValueError, match="ctqs = \\['colour'\\]: choose one or more of"):
        m.predict(X, ctqs=["colour"])


def test_a_champion_asking_the_hybrid_for_a_neutral_pressure_runs_no_ripple(fitted,
                                                                           monkeypatch):
    """The hybrid's neutral pressures' learner reads the design alone, so a champion that
    takes only a neutral pressure from the hybrid (``hst robust``, ``hst tolerance``)
    needs the reduced model's neutral balance and not its ripple, the costliest of its
    solves (before, every prediction paid for it: ``hst robust``'s search 5 times over)."""
    import surrogate.rom as rom_module
    champion = _champion_of(fitted)
    X = design(7, seed=8)
    full = champion.predict(X)

    def no_ripple(*args, **kwargs):
        raise AssertionError("the ROM's ripple was solved for a neutral pressure")
    monkeypatch.setattr(rom_module, "torque_ripple", no_ripple)
    part = champion.predict(X, ctqs=[CTQS[0]])
    pd.testing.assert_frame_equal(part, full[[CTQS[0]]], check_exact=True)
    with pytest.raises(AssertionError, match="ripple was solved"):
        champion.predict(X, ctqs=[CTQS[3]])
