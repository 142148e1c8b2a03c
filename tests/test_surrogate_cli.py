"""``hst train`` / ``hst evaluate`` on a data-set directory in the contract format."""
import json

import pytest

from pipelines.cli.main import main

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
    assert rc == 0 and "interior test designs (held out): 10" in out
    rows = [ln for ln in out.splitlines() if ln.startswith(("rom ", "gp "))]
    assert len(rows) == 8
    champ = [ln for ln in out.splitlines() if ln.startswith("champion ")]
    assert len(champ) == 4          # the per-CTQ champion hst train composed, scored too
    peer = [ln for ln in out.splitlines() if ln.startswith("peer_sklearn_gp ")]
    assert len(peer) == 4           # scikit-learn's GP scored beside them, not saved
    assert not (trained / "models" / "peer_sklearn_gp").exists()
    assert (trained / "t.csv").read_text().count("\n") == 1 + 4 * 4


def test_evaluate_adds_the_r2_ceiling_of_the_label_noise(trained, capsys, tmp_path):
    """Pairs whose first neutral pressure differs by +-d (rms d): noise d / sqrt 2, so the
    ceiling is 1 - d^2 / (2 var) of the held-out labels; identical pairs give 1."""
    import numpy as np
    import pandas as pd
    from surrogate.data import CTQS
    from pipelines.jobs.evaluation import load_split_data
    Y = load_split_data(str(trained / "ds"), str(trained / "models")).test.Y
    d = 0.5
    pairs = pd.DataFrame({c: np.ones(20) for c in CTQS})
    for c in CTQS:
        pairs[f"{c}_tight"] = pairs[c]
    pairs[f"{CTQS[0]}_tight"] += d * np.where(np.arange(20) % 2, 1.0, -1.0)
    pairs.to_csv(tmp_path / "pairs.csv", index=False)
    rc = main(["evaluate", "--dataset", str(trained / "ds"), "--models",
               str(trained / "models"), "--repeat", str(tmp_path / "pairs.csv"),
               "--csv", str(tmp_path / "t.csv"), "--no-tracking"])
    out = capsys.readouterr().out
    assert rc == 0 and "R^2 ceiling" in out
    t = pd.read_csv(tmp_path / "t.csv").drop_duplicates("ctq").set_index("ctq")
    expected = 1.0 - d ** 2 / 2.0 / Y[CTQS[0]].var()
    assert t.loc[CTQS[0], "r2_ceiling"] == pytest.approx(expected, rel=1e-9)
    assert (t.loc[list(CTQS[1:]), "r2_ceiling"] == 1.0).all()
    assert main(["evaluate", "--dataset", str(trained / "ds"), "--models",
                 str(trained / "models"), "--repeat", str(tmp_path / "none.csv")]) == 2
    assert "--repeat" in capsys.readouterr().err


def test_bad_dataset_is_a_usage_error(tmp_path, capsys):
    assert main(["train", "--dataset", str(tmp_path / "nope"), "--out", str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_evaluate_without_training_says_what_to_do(trained, tmp_path, capsys):
    assert main(["evaluate", "--dataset", str(trained / "ds"), "--models",
                 str(tmp_path)]) == 2
    assert "run `hst train" in capsys.readouterr().err


def test_a_second_train_into_the_same_model_directory_refuses(tmp_path):
    """One writer per model directory (no mix of two runs' files): while another process
    trains into it (here: holds its lock), `hst train --out` exits 75 and writes nothing."""
    import contextlib
    import io
    import subprocess
    import sys
    import time
    from pathlib import Path

    from _surrogate_synth import write_dataset
    from pipelines.cli.main import main
    write_dataset(tmp_path / "ds", n=40)
    out = tmp_path / "models"
    hold = ("import sys, time; from dataset import store\n"
            "from pipelines.tracking.model_dir import lock_path\n"
            "with store.lock(sys.argv[1], what='another hst train', kind='model directory',\n"
            "                file=lock_path(sys.argv[1])):\n"
            "    print('held', flush=True); time.sleep(60)\n")
    root = Path(__file__).resolve().parents[1]
    holder = subprocess.Popen([sys.executable, "-c", hold, str(out)], cwd=root,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        err = io.StringIO()
        t0 = time.time()
        with contextlib.redirect_stderr(err):
            rc = main(["train", "--dataset", str(tmp_path / "ds"), "--model", "rom",
                       "--out", str(out), "--no-tracking"])
        assert rc == 75 and time.time() - t0 < 30
        assert "model directory" in err.getvalue() and "another hst train" in err.getvalue()
        assert not out.exists()          # its lock lies beside it, nothing inside
    finally:
        holder.kill()
        holder.wait()
