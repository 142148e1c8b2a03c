"""`hst dataset generate|status|show`: bad input, status report, summary and pair plot."""
import json
from pathlib import Path

import pandas as pd
import pytest

from pipelines.cli import main as cli
from dataset.generate import generate
from dataset.space import DesignSpace

from helpers import Fake

ROOT = Path(__file__).resolve().parents[1]


def run(capsys, *argv):
    rc = cli.main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture()
def small_dataset(tmp_path):
    d = tmp_path / "ds"
    generate(d, 9, batch_size=4, inline=True, evaluator=Fake(fail_above_rpm=1600.0))
    return d


@pytest.mark.parametrize("argv, words", [
    (["--n", "0"], ["--n = 0", "[1, 1000000]"]),
    (["--n", "3", "--batch-size", "-2"], ["--batch-size = -2", "[1, 100000]"]),
    (["--n", "3", "--workers", "0"], ["--workers = 0", "[1, 4096]"]),
    (["--n", "3", "--seed", "-1"], ["--seed = -1"]),
    (["--n", "3", "--scheduler", "localhost"], ["--scheduler = 'localhost'", "tcp://HOST:PORT"]),
])
def test_bad_generate_input_exits_2_with_the_parameter_value_and_range(
        capsys, tmp_path, argv, words):
    rc, out, err = run(capsys, "dataset", "generate", "--dir", str(tmp_path / "x"), *argv)
    assert rc == 2
    assert err.startswith("hst: error: ")
    assert "Traceback" not in err + out
    for w in words:
        assert w in err, (w, err)
    assert not (tmp_path / "x" / "_manifest.json").exists()


def test_bad_space_file_names_the_entry(capsys, tmp_path):
    src = tmp_path / "my_space.toml"
    src.write_text((ROOT / "dataset" / "space.toml").read_text()
                   .replace("hi = 1800.0", "hi = 9000.0"))
    rc, out, err = run(capsys, "dataset", "generate", "--dir", str(tmp_path / "x"),
                       "--space", str(src))
    assert rc == 2 and "Traceback" not in err
    for w in ("my_space.toml", "pump_speed_rpm", "hi = 9000", "[300, 3600]"):
        assert w in err, (w, err)


def test_status_reports_counts_failures_batches_and_coverage(capsys, small_dataset):
    df = pd.concat([pd.read_parquet(p) for p in sorted(small_dataset.glob("batch-*.parquet"))])
    n_failed = int((df["status"] == "failed").sum())
    assert 0 < n_failed < 9
    rc, out, err = run(capsys, "dataset", "status", "--dir", str(small_dataset))
    assert rc == 0
    assert (f"designs: 9 in all in 3 batches: 9 training and held-out ({9 - n_failed} ok, "
            f"{n_failed} failed), 0 boundary test") in out
    assert f"{n_failed:5d}  NotSettledError: torque_ripple_pct has not settled: #" in out
    assert "lock: free" in out
    for name in DesignSpace.default().names:
        assert name in out
    rc, out, _ = run(capsys, "dataset", "status", "--dir", str(small_dataset), "--json")
    s = json.loads(out)
    assert (s["n_designs"], s["n_failed"], s["duplicates"]) == (9, n_failed, 0)
    assert len(s["coverage"]) == DesignSpace.default().d
    for c in s["coverage"]:
        assert c["lo"] <= c["min"] <= c["max"] <= c["hi"]
        assert 1 <= c["bins_filled"] <= 9


def test_show_prints_a_summary_and_writes_a_pair_plot(capsys, small_dataset, tmp_path):
    png = tmp_path / "pairs.png"
    rc, out, err = run(capsys, "dataset", "show", "--dir", str(small_dataset), "--plot",
                       str(png), "--params", "pump_speed_rpm,viscosity,line_volume",
                       "--color", "torque_ripple_pct")
    assert rc == 0, err
    assert "starting_torque_nm" in out and "mean" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rc, _, err = run(capsys, "dataset", "show", "--dir", str(small_dataset), "--plot",
                     str(png), "--force", "--color", "mass")
    assert rc == 2 and "--color = 'mass'" in err
    rc, _, err = run(capsys, "dataset", "show", "--dir", str(small_dataset), "--plot",
                     str(png), "--force", "--params", "pump_speed_rpm,bogus")
    assert rc == 2 and "bogus" in err


def test_status_of_a_directory_that_is_not_a_data_set(capsys, tmp_path):
    rc, _, err = run(capsys, "dataset", "status", "--dir", str(tmp_path))
    assert rc == 2 and "not a data set" in err and "Traceback" not in err


def test_every_option_has_help():
    parser = cli.build_parser()
    checked = 0
    for top in parser._subparsers._group_actions[0].choices.values():
        if top.prog.split()[-1] not in ("dataset", "pipeline"):
            continue
        for sub in top._subparsers._group_actions[0].choices.values():
            for action in sub._actions:
                if action.dest != "help":
                    assert action.help, (sub.prog, action.dest)
                    checked += 1
    assert checked >= 15
