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
