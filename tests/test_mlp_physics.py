"""The physics-informed MLP: the reduced model plus an MLP on [design, ROM CTQs]."""
import numpy as np
import pytest

from helpers import load_local


@pytest.fixture(scope="module")
def rom_world(job):
    """The job's designs labelled by its reduced model: a world the ROM gets exactly."""
    from pipelines.jobs.evaluation import load_split_data
    data = load_split_data(str(job["dataset"]), str(job["models"]))
    rom = load_local(job, "rom")
    return data, rom


def test_where_the_reduced_model_is_exact_the_physics_mlp_is_the_reduced_model(rom_world,
                                                                                tmp_path):
    """Labels that are the ROM's own answers leave a zero residual: the network learns
    (nearly) nothing, so the physics MLP predicts the ROM on designs it never saw, and a
    saved and loaded copy predicts bit for bit the same."""
    from surrogate.data import CTQS
    from surrogate.mlp_physics import PhysicsMLP
    from surrogate.registry import load_model
    from surrogate.rom import MeanValueROM
    data, _ = rom_world
    X = data.train.X
    rom = MeanValueROM().fit(X, data.train.Y, space=data.ds.space)
    Y = rom.predict(X)[list(CTQS)]
    m = PhysicsMLP(mlp_params={"max_epochs": 300, "n_members": 1},
                   rom_params={}).fit(X, Y, space=data.ds.space)
    Xt = data.test.X
    P, R = m.predict(Xt, return_std=True), rom.predict(Xt)
    for c in CTQS:
        assert np.max(np.abs(P[c] - R[c])) <= 0.02 * Y[c].std(), c
    m.save(str(tmp_path / "m"))
    Q = load_model(str(tmp_path / "m")).predict(Xt, return_std=True)
    np.testing.assert_array_equal(Q.to_numpy(), P.to_numpy())


def test_a_physics_mlp_saved_before_its_input_scaling_loads_as_the_model_it_is(rom_world,
                                                                               tmp_path):
    """A ``model.json`` from before ``design_inputs`` and ``rom_input_scale`` were saved
    (the design on [-1, 1], the ROM's answers unscaled) loads as that model
    (``PhysicsMLP.params_before``) and predicts what it predicted; a bad scale is named."""
    import json

    import pandas as pd

    from surrogate.mlp_physics import PhysicsMLP
    from surrogate.registry import load_model
    data, _ = rom_world
    tr = data.train
    old = PhysicsMLP(mlp_params={"max_epochs": 60, "n_members": 1, "hidden": (8,)},
                     design_inputs="pm1", rom_input_scale=1.0).fit(tr.X, tr.Y,
                                                                   space=data.ds.space)
    old.save(str(tmp_path / "m"))
    path = tmp_path / "m" / "model.json"
    doc = json.loads(path.read_text())
    for key in ("design_inputs", "rom_input_scale"):
        del doc["params"][key]
    path.write_text(json.dumps(doc))
    back = load_model(str(tmp_path / "m"))
    assert (back.design_inputs, back.rom_input_scale) == ("pm1", 1.0)
    pd.testing.assert_frame_equal(old.predict(data.test.X, return_std=True),
                                  back.predict(data.test.X, return_std=True), check_exact=True)
    with pytest.raises(ValueError, match="rom_input_scale must be a number > 0, got -1"):
        PhysicsMLP(rom_input_scale=-1).fit(tr.X, tr.Y, space=data.ds.space)
