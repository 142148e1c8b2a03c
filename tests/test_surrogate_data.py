"""Data-set loader and the shared held-out split (surrogate.data)."""
import json
import os

import numpy as np
import pytest

from surrogate.data import split_mask
from surrogate.space import InputSpace
from pipelines.jobs.evaluation import read_dataset

from _surrogate_synth import write_dataset


def test_loader_keeps_ok_rows_and_reads_the_manifest_space(tmp_path):
    rows = write_dataset(tmp_path / "ds", n=60, failed=3)
    ds = read_dataset(str(tmp_path / "ds"))
    assert len(ds.X) == 57 and ds.n_failed == 3 and ds.n_rows == 60
    assert list(ds.X.columns) == ["pump_speed_rpm", "load_pressure_psi", "viscosity"]
    assert ds.space.dims[2].scale == "log"
    assert set(ds.sample_id) == set(rows.sample_id[rows.status == "ok"])


def test_loader_names_missing_columns(tmp_path):
    write_dataset(tmp_path / "ds", n=30)
    m = json.loads((tmp_path / "ds" / "_manifest.json").read_text())
    m["space"].append({"name": "line_volume", "lo": 1e-4, "hi": 1e-3})
    (tmp_path / "ds" / "_manifest.json").write_text(json.dumps(m))
    with pytest.raises(ValueError, match="line_volume"):
        read_dataset(str(tmp_path / "ds"))


def test_loader_rejects_a_directory_without_manifest(tmp_path):
    os.makedirs(tmp_path / "empty")
    with pytest.raises(ValueError, match="manifest.json"):
        read_dataset(str(tmp_path / "empty"))


def test_split_is_a_function_of_the_ids_only():
    ids = [f"s{i}" for i in range(500)]
    m = split_mask(ids, 0.2, seed=0)
    assert m.sum() == 100
    shuffled = list(np.random.default_rng(1).permutation(ids))
    m2 = split_mask(shuffled, 0.2, seed=0)
    assert {i for i, t in zip(ids, m) if t} == {i for i, t in zip(shuffled, m2) if t}
    m3 = split_mask(ids, 0.2, seed=1)
    assert (m3 != m).any()


def test_unit_cube_mapping_respects_log_scale():
    space = InputSpace.from_dict({"space": [{"name": "a", "lo": 1.0, "hi": 100.0,
                                              "scale": "log"}]})
    assert space.to_unit(np.array([[10.0]]))[0, 0] == pytest.approx(0.5)
