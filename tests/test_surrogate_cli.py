"""``hst train`` / ``hst evaluate`` on a data-set directory in the contract format."""
import json

import pytest

from pipelines.cli import main

from _surrogate_synth import write_dataset


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    write_dataset(root / "ds", n=50, failed=2)
    rc = main(["train", "--dataset", str(root / "ds"), "--model", "rom", "--out",
               str(root / "models")])
    assert rc == 0
    rc = main(["train", "--dataset", str(root / "ds"), "--model", "gp", "--out",
               str(root / "models")])
    assert rc == 0
    return root


def test_train_writes_models_and_the_shared_split(trained):
    split = json.loads((trained / "models" / "split.json").read_text())
    assert split["n_train"] + split["n_test"] == 48 and split["n_test"] == 10
    for name in ("rom", "gp"):
        doc = json.loads((trained / "models" / name / "model.json").read_text())
        assert doc["name"] == name and doc["version"]


def test_evaluate_prints_one_row_per_model_and_ctq(trained, capsys):
    rc = main(["evaluate", "--dataset", str(trained / "ds"), "--models",
               str(trained / "models"), "--csv", str(trained / "t.csv")])
    out = capsys.readouterr().out
    assert rc == 0 and "held-out designs: 10" in out
    rows = [ln for ln in out.splitlines() if ln.startswith(("rom ", "gp "))]
    assert len(rows) == 8
    assert (trained / "t.csv").read_text().count("\n") == 9


def test_bad_dataset_is_a_usage_error(tmp_path, capsys):
    assert main(["train", "--dataset", str(tmp_path / "nope"), "--out", str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_evaluate_without_training_says_what_to_do(trained, tmp_path, capsys):
    assert main(["evaluate", "--dataset", str(trained / "ds"), "--models",
                 str(tmp_path)]) == 2
    assert "run `hst train" in capsys.readouterr().err
