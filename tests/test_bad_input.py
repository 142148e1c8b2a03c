"""Bad input, systematically (issue 13, item 4): every `hst` command and the public Python
entry points, each with a table of inputs a user gets wrong.

A command must exit 2 with one ``hst: error:`` line that names what is wrong (the
parameter, its value, where), print no traceback and leave no output behind. An API call
must raise a named exception (ValueError, TypeError, KeyError, FileNotFoundError or the
package's own) whose message names the culprit. The number of cases per command is
printed at the end of the session (``pytest -s`` or the terminal summary).
"""
from __future__ import annotations

import collections
import contextlib
import io
import os
import shutil

import numpy as np
import pandas as pd
import pytest

import highfid
from highfid import Params, scenarios as S
from pipelines.cli.main import main
from surrogate.space import InputSpace, Dim
from surrogate.registry import load_model, make_model

from _surrogate_synth import SPACE, analytic, design, write_dataset
from helpers import ROOT, synthetic_rom

COUNT: collections.Counter = collections.Counter()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A synthetic data set, a ROM trained on it, damaged copies and odd paths."""
    base = tmp_path_factory.mktemp("bad_input")
    ds, models = synthetic_rom(base, 40)
    corrupt = base / "corrupt_models"
    shutil.copytree(models, corrupt)
    for f in (corrupt / "rom").iterdir():
        if f.is_file():
            f.write_bytes(f.read_bytes()[: max(len(f.read_bytes()) // 3, 1)])
    a_file = base / "a_file.txt"
    a_file.write_text("not a directory\n")
    empty = base / "empty"
    empty.mkdir()
    one = base / "one_row"
    write_dataset(one, n=1, failed=0)
    bad_toml = {
        "lo_above_hi": '[[parameter]]\nname = "pump_speed_rpm"\nunit = "rpm"\nlo = 1800.0\n'
                       'hi = 700.0\n',
        "duplicate": '[[parameter]]\nname = "pump_speed_rpm"\nunit = "rpm"\nlo = 700.0\n'
                     'hi = 1800.0\n[[parameter]]\nname = "pump_speed_rpm"\nunit = "rpm"\n'
                     'lo = 800.0\nhi = 1700.0\n',
        "unknown": '[[parameter]]\nname = "pump_sped_rpm"\nunit = "rpm"\nlo = 700.0\n'
                   'hi = 1800.0\n',
        "wrong_unit": '[[parameter]]\nname = "pump_speed_rpm"\nunit = "rad/s"\nlo = 700.0\n'
                      'hi = 1800.0\n',
        "not_toml": "this is [not toml\n",
        "other_space": '[[parameter]]\nname = "pump_speed_rpm"\nunit = "rpm"\nlo = 800.0\n'
                       'hi = 1700.0\n',
    }
    tomls = {}
    for k, text in bad_toml.items():
        tomls[k] = base / f"{k}.toml"
        tomls[k].write_text(text)
    grid_nan = base / "grid_nan.csv"
    pd.DataFrame({"pump_speed_rpm": [1000.0, float("nan")],
                  "load_pressure_psi": [1000.0, 1000.0], "viscosity": [0.025, 0.025]}
                 ).to_csv(grid_nan, index=False)
    grid_unknown = base / "grid_unknown.csv"
    pd.DataFrame({"pump_sped_rpm": [1000.0]}).to_csv(grid_unknown, index=False)
    header_only = base / "header_only.csv"
    header_only.write_text("case,pump_speed_rpm,load_pressure_psi,test_avg_psi,"
                           "paper_model_f_to_n_psi,paper_model_r_to_n_psi\n")
    grid_ok = base / "grid_ok.csv"
    pd.DataFrame({"pump_speed_rpm": [1000.0], "load_pressure_psi": [1000.0]}
                 ).to_csv(grid_ok, index=False)
    sds = base / "store_ds"                 # a data set of the store (manifest and all)
    from dataset.generate import generate
    from helpers import Fake
    generate(sds, 6, batch_size=3, inline=True, evaluator=Fake())
    # issue 38: manifests of the wrong shape or version, damaged and mixed model
    # directories, outputs that exist, a tolerance file without spec limits
    import json as _json
    man = _json.loads((sds / "_manifest.json").read_text())
    bad_ds = {}
    for k, text in {"list": "[1, 2]", "nospace": _json.dumps({x: v for x, v in man.items()
                                                              if x != "space"}),
                    "v99": _json.dumps({**man, "format_version": 99}),
                    "emptyspace": _json.dumps({**man, "space": []}),
                    "seedtext": _json.dumps({**man, "seed": "zero"})}.items():
        d = base / f"ds_{k}"
        shutil.copytree(sds, d)
        (d / "_manifest.json").write_text(text)
        bad_ds[k] = d
    d = base / "ds_binary"
    shutil.copytree(sds, d)
    (d / "_manifest.json").write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    bad_ds["binary"] = d
    binary_model = base / "binary_models"          # a model directory of its own
    shutil.copytree(models / "rom", binary_model / "rom")
    (binary_model / "rom" / "model.json").write_bytes(b"\xff\xfe\x00\x81 not text")
    mixed = base / "mixed_models"
    shutil.copytree(models, mixed)
    sp = _json.loads((mixed / "split.json").read_text())
    sp["test_ids"] = sp["test_ids"][:-1]
    (mixed / "split.json").write_text(_json.dumps(sp))
    nomanifest = base / "nomanifest_models"
    shutil.copytree(models, nomanifest)
    (nomanifest / "models.json").unlink()
    exists = {ext: base / f"exists.{ext}" for ext in ("png", "parquet", "json", "csv", "toml")}
    for f in exists.values():
        f.write_text("an earlier result\n")
    binary = base / "binary.toml"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    binary_csv = base / "binary.csv"
    binary_csv.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    binary_split = base / "binary_split_models"
    shutil.copytree(models, binary_split)
    (binary_split / "split.json").write_bytes(b"\xff\xfe\x00")
    tol = (ROOT / "pipelines" / "example_tolerances.toml").read_text()
    nospec = base / "nospec.toml"
    nospec.write_text(tol[:tol.index("[spec]")])
    # tests may run as root, for whom no mode bit makes a directory read-only: /proc is
    # (nothing can be created in it)
    yield dict(base=base, ds=ds, sds=sds, models=models, corrupt=corrupt, file=a_file,
               bad_ds=bad_ds, binary_models=binary_model, mixed=mixed,
               nomanifest=nomanifest, exists=exists, nospec=nospec, binary=binary,
               binary_csv=binary_csv, binary_split=binary_split,
               tol=ROOT / "pipelines" / "example_tolerances.toml",
               empty=empty, one=one, toml=tomls, grid_nan=grid_nan, grid_unknown=grid_unknown,
               grid_ok=grid_ok, header_only=header_only, readonly="/proc/hst-not-writable",
               missing=base / "does_not_exist")


def run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as exc:                     # argparse's own usage errors
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


# (command, argv with {placeholders}, words the message must hold, output path that must
# not appear)
CLI_CASES = [
    # --- hst ctq / sim / sweep: the simulator's parameters
    ("ctq", ["ctq", "--set", "pump_sped_rpm=710"], ["pump_sped_rpm"], None),
    ("ctq", ["ctq", "--set", "pump_speed_rpm=fast"], ["pump_speed_rpm", "fast"], None),
    ("ctq", ["ctq", "--set", "pump_speed_rpm=nan"], ["pump_speed_rpm"], None),
    ("ctq", ["ctq", "--set", "pump_speed_rpm=inf"], ["pump_speed_rpm"], None),
    ("ctq", ["ctq", "--set", "pump_speed_rpm=-5"], ["pump_speed_rpm", "-5"], None),
    ("ctq", ["ctq", "--set", "pump_speed_rpm"], ["NAME=VALUE"], None),
    ("ctq", ["ctq", "--set", "load_pressure_psi=1e9"], ["load_pressure_psi"], None),
    ("sim", ["sim", "start", "--set", "viscosity=0"], ["viscosity"], None),
    ("sim", ["sim", "no_such_scenario"], ["no_such_scenario"], None),
    ("sim", ["sim", "start", "--dt", "1"], ["--dt", "1"], None),
    ("sim", ["sim", "start", "--dt", "-1e-5"], ["--dt"], None),
    ("sim", ["sim", "start", "--out", "{file}/x.parquet"], ["x.parquet"], "{file}/x.parquet"),
    ("sim", ["sim", "start", "--out", "{readonly}/x.parquet"], ["x.parquet"], None),
    ("sweep", ["sweep", "--param", "pump_sped_rpm"], ["pump_sped_rpm"], None),
    ("sweep", ["sweep", "--param", "pump_speed_rpm", "--points", "1"], ["--points", "1"], None),
    ("sweep", ["sweep", "--param", "pump_speed_rpm", "--lo", "1800", "--hi", "700"],
     ["--lo", "--hi"], None),
    ("sweep", ["sweep", "--param", "pump_speed_rpm", "--lo", "nan"], ["--lo"], None),
    ("sweep", ["sweep", "--param", "pump_speed_rpm", "--space", "{toml[lo_above_hi]}"],
     ["lo_above_hi.toml"], None),
    ("sweep", ["sweep", "--param", "pump_speed_rpm", "--workers", "0"], ["--workers"], None),
    # --- hst calibrate
    # (--out: a case that wrongly succeeded would otherwise rewrite the package's record)
    ("calibrate", ["calibrate", "--tests", "{missing}.csv", "--out", "{base}/c1.json"],
     ["does_not_exist.csv"], "{base}/c1.json"),
    ("calibrate", ["calibrate", "--tests", "{file}", "--out", "{base}/c2.json"],
     ["a_file.txt"], "{base}/c2.json"),
    ("calibrate", ["calibrate", "--tests", "{empty}", "--out", "{base}/c3.json"],
     ["empty"], "{base}/c3.json"),
    ("calibrate", ["calibrate", "--tests", "{header_only}", "--out", "{base}/c4.json"],
     ["header_only.csv", "no test cases"], "{base}/c4.json"),
    # --- hst dataset
    ("dataset generate", ["dataset", "generate", "--dir", "{base}/g1", "--n", "0"],
     ["--n = 0"], "{base}/g1/_manifest.json"),
    ("dataset generate", ["dataset", "generate", "--dir", "{base}/g2", "--n", "-3"],
     ["--n = -3"], "{base}/g2/_manifest.json"),
    ("dataset generate", ["dataset", "generate", "--dir", "{base}/g3", "--n", "3",
                          "--batch-size", "0"], ["--batch-size = 0"], "{base}/g3/_manifest.json"),
    ("dataset generate", ["dataset", "generate", "--dir", "{base}/g4", "--n", "3",
                          "--space", "{toml[lo_above_hi]}"], ["lo_above_hi.toml"],
     "{base}/g4/_manifest.json"),
    ("dataset generate", ["dataset", "generate", "--dir", "{base}/g5", "--n", "3",
                          "--space", "{toml[duplicate]}"], ["pump_speed_rpm"],
     "{base}/g5/_manifest.json"),
    ("dataset generate", ["dataset", "generate", "--dir", "{base}/g6", "--n", "3",
                          "--space", "{toml[unknown]}"], ["pump_sped_rpm"],
     "{base}/g6/_manifest.json"),
    ("dataset generate", ["dataset", "generate", "--dir", "{base}/g7", "--n", "3",
                          "--space", "{toml[wrong_unit]}"], ["rad/s"],
     "{base}/g7/_manifest.json"),
    ("dataset generate", ["dataset", "generate", "--dir", "{base}/g8", "--n", "3",
                          "--space", "{toml[not_toml]}"], ["not_toml.toml"],
     "{base}/g8/_manifest.json"),
    ("dataset generate", ["dataset", "generate", "--dir", "{base}/g9", "--n", "3",
                          "--space", "{missing}.toml"], ["does_not_exist.toml"],
     "{base}/g9/_manifest.json"),
    ("dataset generate", ["dataset", "generate", "--dir", "{file}", "--n", "3"],
     ["a_file.txt"], None),
    ("dataset generate", ["dataset", "generate", "--dir", "{base}/g10", "--n", "3",
                          "--design-timeout", "-1"], ["--design-timeout"],
     "{base}/g10/_manifest.json"),
    ("dataset generate", ["dataset", "generate", "--dir", "{base}/g11", "--n", "3",
                          "--scheduler", "localhost:8786"], ["--scheduler"],
     "{base}/g11/_manifest.json"),
    ("dataset generate", ["dataset", "generate", "--dir", "{base}/g12", "--n", "3",
                          "--boundary-share", "1"], ["--boundary-share", "1"],
     "{base}/g12/_manifest.json"),
    ("dataset generate", ["dataset", "generate", "--dir", "{base}/g13", "--n", "3",
                          "--boundary-test", "-0.1"], ["--boundary-test", "-0.1"],
     "{base}/g13/_manifest.json"),
    ("dataset status", ["dataset", "status", "--dir", "{empty}"], ["empty"], None),
    ("dataset status", ["dataset", "status", "--dir", "{missing}"], ["does_not_exist"], None),
    ("dataset show", ["dataset", "show", "--dir", "{missing}"], ["does_not_exist"], None),
    ("dataset show", ["dataset", "show", "--dir", "{sds}", "--color", "no_ctq"], ["no_ctq"],
     None),
    ("dataset show", ["dataset", "show", "--dir", "{sds}", "--params", "pump_sped_rpm"],
     ["pump_sped_rpm"], None),
    ("dataset repair", ["dataset", "repair", "--dir", "{empty}"], ["empty"], None),
    ("dataset repeat", ["dataset", "repeat", "--dir", "{empty}"], ["empty"], None),
    ("dataset repeat", ["dataset", "repeat", "--dir", "{sds}", "--tighten", "0.5"],
     ["--tighten"], None),
    ("dataset repeat", ["dataset", "repeat", "--dir", "{sds}", "--n", "2", "--perturb",
                        "wobble"], ["wobble"], None),
    ("dataset repeat", ["dataset", "repeat", "--dir", "{sds}", "--n", "2", "--out",
                        "{readonly}/p.csv"], ["p.csv"], None),
    ("dataset repeat", ["dataset", "repeat", "--dir", "{sds}", "--n", "0"], ["--n"], None),
    # --- hst train / evaluate / report
    ("train", ["train", "--dataset", "{missing}", "--out", "{base}/t1", "--no-tracking"],
     ["does_not_exist"], "{base}/t1"),
    ("train", ["train", "--dataset", "{empty}", "--out", "{base}/t2", "--no-tracking"],
     ["empty"], "{base}/t2"),
    ("train", ["train", "--dataset", "{one}", "--out", "{base}/t3", "--no-tracking"],
     ["one_row"], "{base}/t3"),
    ("train", ["train", "--dataset", "{file}", "--out", "{base}/t4", "--no-tracking"],
     ["a_file.txt"], "{base}/t4"),
    ("train", ["train", "--dataset", "{ds}", "--out", "{base}/t5", "--test-fraction", "1.5",
               "--no-tracking"], ["1.5"], "{base}/t5"),
    ("train", ["train", "--dataset", "{ds}", "--out", "{file}", "--model", "rom",
               "--no-tracking"], ["a_file.txt"], None),
    ("train", ["train", "--dataset", "{ds}", "--out", "{readonly}/m", "--model", "rom",
               "--no-tracking"], ["hst-not-writable"], None),
    ("train", ["train", "--dataset", "{ds}", "--model", "forest", "--no-tracking"], ["forest"],
     None),
    ("evaluate", ["evaluate", "--dataset", "{ds}", "--models", "{missing}", "--no-tracking"],
     ["does_not_exist"], None),
    ("evaluate", ["evaluate", "--dataset", "{ds}", "--models", "{corrupt}", "--no-tracking"],
     ["corrupt_models"], None),
    ("evaluate", ["evaluate", "--dataset", "{missing}", "--models", "{models}",
                  "--no-tracking"], ["does_not_exist"], None),
    ("evaluate", ["evaluate", "--dataset", "{sds}", "--models", "{models}", "--no-tracking"],
     ["store_ds"], None),
    ("report", ["report", "--dataset", "{sds}", "--models", "{models}", "--out", "{base}/r3",
                "--spot-check", "0", "--no-tracking"], ["store_ds"], "{base}/r3"),
    ("dataset generate", ["dataset", "generate", "--dir", "{sds}", "--n", "9", "--space",
                          "{toml[other_space]}", "--workers", "1"], ["other_space.toml"],
     "{sds}/batch-00002.parquet"),
    ("evaluate", ["evaluate", "--dataset", "{ds}", "--models", "{models}", "--repeat",
                  "{missing}.csv", "--no-tracking"], ["does_not_exist.csv"], None),
    ("evaluate", ["evaluate", "--dataset", "{ds}", "--models", "{models}", "--csv",
                  "{readonly}/t.csv", "--no-tracking"], ["t.csv"], None),
    ("report", ["report", "--dataset", "{ds}", "--models", "{missing}", "--out", "{base}/r1",
                "--spot-check", "0", "--no-tracking"], ["does_not_exist"], "{base}/r1"),
    ("report", ["report", "--dataset", "{ds}", "--models", "{models}", "--out", "{base}/r2",
                "--spot-check", "-1", "--no-tracking"], ["--spot-check"], "{base}/r2"),
    ("report", ["report", "--dataset", "{ds}", "--models", "{models}", "--out", "{file}",
                "--spot-check", "0", "--no-tracking"], ["a_file.txt"], None),
    # --- hst query / optimize / sensitivity (on a model directory)
    ("query", ["query", "--model", "{models}/rom", "--set", "pump_sped_rpm=1000"],
     ["pump_sped_rpm"], None),
    ("query", ["query", "--model", "{models}/rom", "--set", "pump_speed_rpm=nan"],
     ["pump_speed_rpm"], None),
    ("query", ["query", "--model", "{models}/rom", "--set", "pump_speed_rpm=5000"],
     ["pump_speed_rpm", "5000"], None),
    ("query", ["query", "--model", "{models}/rom", "--set", "pump_speed_rpm=abc"],
     ["pump_speed_rpm", "abc"], None),
    ("query", ["query", "--model", "{models}/rom", "--grid", "{missing}.csv"],
     ["does_not_exist.csv"], None),
    ("query", ["query", "--model", "{models}/rom", "--grid", "{grid_nan}"], ["grid_nan.csv"],
     None),
    ("query", ["query", "--model", "{models}/rom", "--grid", "{grid_unknown}"],
     ["pump_sped_rpm"], None),
    ("query", ["query", "--model", "{models}/rom", "--grid", "{ds}/batch-00000.parquet"],
     ["batch-00000.parquet", "output columns"], "{ds}/batch-00000_results.parquet"),
    ("query", ["query", "--model", "{models}/rom", "--grid", "{grid_ok}", "--out",
               "{readonly}/q.parquet"], ["q.parquet"], None),
    ("query", ["query", "--model", "{models}/rom", "--grid", "{grid_ok}", "--set",
               "pump_speed_rpm=1000"], ["--grid", "--set"], None),
    ("query", ["query", "--model", "{corrupt}/rom", "--set", "pump_speed_rpm=1000"],
     ["corrupt_models"], None),
    ("query", ["query", "--model", "{missing}", "--set", "pump_speed_rpm=1000"],
     ["does_not_exist"], None),
    ("optimize", ["optimize", "--model", "{models}/rom", "--minimize", "no_ctq",
                  "--no-verify"], ["no_ctq"], None),
    ("optimize", ["optimize", "--model", "{models}/rom", "--minimize", "torque_ripple_pct",
                  "--constraint", "no_ctq<=5", "--no-verify"], ["no_ctq"], None),
    ("optimize", ["optimize", "--model", "{models}/rom", "--minimize", "torque_ripple_pct",
                  "--constraint", "starting_torque_nm=5", "--no-verify"],
     ["starting_torque_nm=5"], None),
    ("optimize", ["optimize", "--model", "{models}/rom", "--minimize", "torque_ripple_pct",
                  "--fix", "pump_speed_rpm=9000", "--no-verify"], ["pump_speed_rpm"], None),
    ("optimize", ["optimize", "--model", "{models}/rom", "--minimize", "torque_ripple_pct",
                  "--maxiter", "0", "--no-verify"], ["--maxiter"], None),
    ("optimize", ["optimize", "--model", "{models}/rom", "--minimize", "torque_ripple_pct",
                  "--rounds", "0"], ["--rounds", "0"], None),
    ("optimize", ["optimize", "--model", "{models}/rom", "--minimize", "torque_ripple_pct",
                  "--rounds", "3"], ["--rounds", "models directory"], None),
    ("sensitivity", ["sensitivity", "--model", "{models}/rom", "--n", "100"], ["--n", "100"],
     None),
    ("sensitivity", ["sensitivity", "--model", "{models}/rom", "--ctq", "no_ctq"], ["no_ctq"],
     None),
    ("sensitivity", ["sensitivity", "--model", "{models}/rom", "--n", "64", "--plot",
                     "{readonly}/s.png"], ["s.png"], None),
    # --- hst run (checked before any work)
    ("run", ["run", "--root", "{base}/job", "--hyper", "[1, 2]"], ["--hyper", "model names"],
     None),
    ("run", ["run", "--root", "{base}/job", "--hyper", '{{"svm": {{}}}}'], ["--hyper svm"], None),
    ("run", ["run", "--root", "{base}/job", "--hyper", "{{gp"], ["--hyper", "not valid JSON"],
     None),
    ("run", ["run", "--root", "{base}/job", "--models", "rom,svm"], ["svm"], None),
    # --- hst params, serve, dataset generate --adaptive
    ("params write", ["params", "write", "{base}/d.txt"], ["d.txt", ".toml"], None),
    ("params show", ["params", "show", "--design", "{missing}.toml"], ["cannot read it"],
     None),
    ("serve", ["serve", "--port", "0"], ["--port = 0"], None),
    ("dataset generate", ["dataset", "generate", "--dir", "{sds}", "--n", "40", "--adaptive",
                          "{models}/rom"], ["gives no uncertainty"], None),
    ("dataset generate", ["dataset", "generate", "--dir", "{sds}", "--n", "40", "--adaptive",
                          "{models}/gp", "--space", "{toml[other_space]}"],
     ["leave out --space"], None),
    # --- hst pipeline
    ("pipeline run", ["pipeline", "run", "{missing}.toml"], ["does_not_exist.toml"], None),
    ("pipeline run", ["pipeline", "run", "{toml[not_toml]}"], ["not_toml.toml"], None),
]

# --- issue 38: every command, each input checked where it enters -----------------------------
_R = ["robust", "--tolerances", "{tol}", "--model", "{models}", "--no-tracking",
      "--out", "{base}/robust"]
CLI_CASES += [
    ("robust", [*_R, "--nearest", "--target", "1.5"], ["--target", "1.5", "(0, 1)"], None),
    ("robust", [*_R, "--nearest", "--target", "0"], ["--target", "0"], None),
    ("robust", [*_R, "--nearest"], ["--nearest needs --target"], None),
    ("robust", [*_R, "--minimize-share", "--target", "0.01"], ["--target goes with"], None),
    ("robust", [*_R, "--pareto", "no_ctq"], ["--pareto", "no_ctq"], None),
    ("robust", [*_R, "--nearest", "--target", "0.01", "--rounds", "0"], ["--rounds", "0"],
     None),
    ("robust", [*_R, "--nearest", "--target", "0.01", "--rounds", "11"], ["--rounds", "11"],
     None),
    ("robust", [*_R, "--nearest", "--target", "0.01", "--verify", "-1"], ["--verify", "-1"],
     None),
    ("robust", [*_R, "--pareto", "torque_ripple_pct", "--verify", "50"], ["--verify", "50"],
     None),
    ("robust", [*_R, "--nearest", "--target", "0.01", "--design-out", "{base}/d.txt"],
     ["--design-out", ".toml"], None),
    ("robust", [*_R, "--nearest", "--target", "0.01", "--design-out", "{exists[toml]}"],
     ["exists.toml", "--force"], None),
    ("robust", [*_R, "--nearest", "--target", "0.01", "--workers", "0"], ["--workers", "0"],
     None),
    ("robust", [*_R, "--nearest", "--target", "0.01", "--scheduler", "localhost:8786"],
     ["--scheduler"], None),
    ("robust", ["robust", "--tolerances", "{missing}.toml", "--model", "{models}",
                "--nearest", "--target", "0.01", "--no-tracking"], ["does_not_exist"], None),
    ("robust", ["robust", "--tolerances", "{nospec}", "--model", "{models}", "--nearest",
                "--target", "0.01", "--no-tracking"], ["nospec.toml", "[spec]"], None),
    ("robust", [*_R, "--nearest", "--target", "0.01", "--seed", "-1"], ["--seed", "-1"], None),
    ("robust", ["robust", "--tolerances", "{tol}", "--model", "{missing}", "--nearest",
                "--target", "0.01", "--no-tracking"], ["does_not_exist"], None),
    ("optimize", ["optimize", "--model", "{models}/rom", "--minimize", "torque_ripple_pct",
                  "--constraint", "starting_torque_nm<150", "--no-verify"],
     ["strict", "starting_torque_nm<=150"], None),
    ("optimize", ["optimize", "--model", "{models}/rom", "--minimize", "torque_ripple_pct",
                  "--constraint", "starting_torque_nm>150", "--no-verify"], ["strict"], None),
    ("optimize", ["optimize", "--model", "{models}/rom", "--minimize", "torque_ripple_pct",
                  "--constraint", "torque_ripple_pct<=-1000", "--no-verify", "--maxiter", "3"],
     ["infeasible", "torque_ripple_pct <= -1000"], None),
    ("optimize", ["optimize", "--model", "{models}/rom", "--minimize", "torque_ripple_pct",
                  "--constraint", "torque_ripple_pct<=nan", "--no-verify"], ["nan"], None),
    ("optimize", ["optimize", "--model", "{models}/rom", "--minimize", "torque_ripple_pct",
                  "--seed", "-1", "--no-verify"], ["--seed", "-1"], None),
    ("sim", ["sim", "start", "--out", "{exists[parquet]}"], ["exists.parquet", "--force"],
     None),
    ("sim", ["sim", "start", "--plot", "{exists[png]}"], ["exists.png", "--force"], None),
    ("sweep", ["sweep", "--param", "pump_speed_rpm", "--plot", "{exists[png]}"],
     ["exists.png", "--force"], None),
    ("calibrate", ["calibrate", "--out", "{exists[json]}"], ["exists.json", "--force"], None),
    ("query", ["query", "--model", "{models}/rom", "--grid", "{grid_ok}", "--out",
               "{exists[parquet]}"], ["exists.parquet", "--force"], None),
    ("sensitivity", ["sensitivity", "--model", "{models}/rom", "--plot", "{exists[png]}"],
     ["exists.png", "--force"], None),
    ("evaluate", ["evaluate", "--dataset", "{ds}", "--models", "{models}", "--csv",
                  "{exists[csv]}", "--no-tracking"], ["exists.csv", "--force"], None),
    ("dataset repeat", ["dataset", "repeat", "--dir", "{sds}", "--n", "2", "--out",
                        "{exists[csv]}"], ["exists.csv", "--force"], None),
    ("dataset show", ["dataset", "show", "--dir", "{sds}", "--plot", "{exists[png]}"],
     ["exists.png", "--force"], None),
    ("tolerance", ["tolerance", "--tolerances", "{tol}", "--model", "{models}",
                   "--samples-out", "{exists[parquet]}", "--no-tracking"],
     ["exists.parquet", "--force"], None),
    ("run", ["run", "--root", "{base}/job", "--workers", "0"], ["--workers", "0"], None),
    ("report", ["report", "--dataset", "{ds}", "--models", "{models}", "--workers", "0"],
     ["--workers", "0"], None),
    ("dataset generate", ["dataset", "generate", "--dir", "{base}/g99", "--n", "3",
                          "--workers", "0"], ["--workers", "0"], "{base}/g99"),
    ("dataset repair", ["dataset", "repair", "--dir", "{sds}", "--workers", "-2"],
     ["--workers", "-2"], None),
    ("tolerance", ["tolerance", "--tolerances", "{tol}", "--model", "{models}", "--workers",
                   "0", "--no-tracking"], ["--workers", "0"], None),
    ("tolerance", ["tolerance", "--tolerances", "{tol}", "--model", "{models}", "--seed",
                   "-3", "--no-tracking"], ["--seed", "-3"], None),
    ("sweep", ["sweep", "--param", "pump_speed_rpm", "--workers", "-1"],
     ["--workers", "-1"], None),
    ("dataset status", ["dataset", "status", "--dir", "{bad_ds[list]}"],
     ["ds_list", "JSON list"], None),
    ("dataset status", ["dataset", "status", "--dir", "{bad_ds[nospace]}"],
     ["ds_nospace", "'space'"], None),
    ("dataset status", ["dataset", "status", "--dir", "{bad_ds[v99]}"],
     ["ds_v99", "format_version = 99"], None),
    ("dataset status", ["dataset", "status", "--dir", "{bad_ds[binary]}"],
     ["ds_binary", "not text"], None),
    ("dataset status", ["dataset", "status", "--dir", "{bad_ds[emptyspace]}"],
     ["ds_emptyspace", "empty design space"], None),
    ("dataset status", ["dataset", "status", "--dir", "{bad_ds[seedtext]}"],
     ["ds_seedtext", "'seed'"], None),
    ("dataset show", ["dataset", "show", "--dir", "{bad_ds[list]}"], ["ds_list"], None),
    ("dataset generate", ["dataset", "generate", "--dir", "{bad_ds[v99]}", "--n", "9"],
     ["ds_v99", "format_version"], None),
    ("train", ["train", "--dataset", "{bad_ds[nospace]}", "--out", "{base}/m38",
               "--no-tracking"], ["ds_nospace"], "{base}/m38"),
    ("evaluate", ["evaluate", "--dataset", "{bad_ds[binary]}", "--models", "{models}",
                  "--no-tracking"], ["ds_binary"], None),
    ("query", ["query", "--model", "{binary_models}/rom", "--set", "pump_speed_rpm=1000"],
     ["binary_models", "not text"], None),
    ("query", ["query", "--model", "{mixed}", "--set", "pump_speed_rpm=1000"],
     ["mixed_models", "mixes trainings"], None),
    ("query", ["query", "--model", "{nomanifest}/rom", "--set", "pump_speed_rpm=1000"],
     ["nomanifest_models", "incomplete"], None),
    ("evaluate", ["evaluate", "--dataset", "{ds}", "--models", "{mixed}", "--no-tracking"],
     ["mixes trainings"], None),
    ("evaluate", ["evaluate", "--dataset", "{ds}", "--models", "{nomanifest}",
                  "--no-tracking"], ["incomplete", "models.json"], None),
    ("report", ["report", "--dataset", "{ds}", "--models", "{mixed}", "--out",
                "{base}/rep38", "--no-tracking"], ["mixes trainings"], "{base}/rep38"),
    ("tolerance", ["tolerance", "--tolerances", "{tol}", "--model", "{nomanifest}",
                   "--no-tracking"], ["incomplete"], None),
    ("query", ["query", "--model", "champion", "--tracking-uri",
               "sqlite:///{base}/none/mlruns.db", "--set", "pump_speed_rpm=1000"],
     ["no MLflow store"], "{base}/none"),
    ("sensitivity", ["sensitivity", "--model", "champion", "--tracking-uri",
                     "sqlite:///{base}/none2/mlruns.db"], ["no MLflow store"],
     "{base}/none2"),
    ("serve", ["serve", "--host", "no.such.host.invalid", "--port", "5999"],
     ["--host", "does not resolve"], None),
    ("explore", ["explore", "--model", "{models}", "--port", "80"], ["--port", "80"], None),
    ("dataset generate", ["dataset", "generate", "--dir", "{base}/gbin", "--n", "2",
                          "--space", "{binary}"], ["binary.toml", "not a text file"],
     "{base}/gbin"),
    ("pipeline run", ["pipeline", "run", "{binary}"], ["binary.toml", "not a text file"],
     None),
    ("tolerance", ["tolerance", "--tolerances", "{binary}", "--model", "{models}",
                   "--no-tracking"], ["binary.toml", "not a text file"], None),
    ("ctq", ["ctq", "--design", "{binary}"], ["binary.toml", "not a text file"], None),
    ("query", ["query", "--model", "{models}/rom", "--grid", "{binary_csv}"],
     ["binary.csv", "not a table"], None),
    ("calibrate", ["calibrate", "--tests", "{binary_csv}", "--out", "{base}/cbin.json"],
     ["binary.csv"], "{base}/cbin.json"),
    ("evaluate", ["evaluate", "--dataset", "{ds}", "--models", "{binary_split}",
                  "--no-tracking"], ["split.json"], None),
]


CLI_COMMANDS = {c.split()[0] for c, *_ in CLI_CASES}


def fill(arg: str, f: dict) -> str:
    return arg.format(**f) if "{" in arg else arg


@pytest.mark.parametrize("command, argv, words, output", CLI_CASES,
                         ids=[f"{c}-{i}" for i, (c, *_r) in enumerate(CLI_CASES)])
def test_cli_bad_input_exits_2_names_the_culprit_and_leaves_nothing(files, command, argv,
                                                                  words, output):
    args = [fill(a, files) for a in argv]
    rc, out, err = run(args)
    assert rc == 2, f"exit {rc}\nstdout: {out}\nstderr: {err}"
    assert "Traceback" not in out + err
    assert err.startswith("hst: error: ") or err.startswith("usage: "), err
    for w in words:
        assert fill(w, files) in err, (w, err)
    if output:
        assert not os.path.exists(fill(output, files)), f"{output} was left behind"
    COUNT[command] += 1


# --- the Python entry points ---------------------------------------------------------------
def _params(**kw):
    return Params.nominal().replace(**kw)


API_CASES = [
    ("Params", lambda: Params.nominal().replace(pump_sped_rpm=1000.0), ValueError,
     "pump_sped_rpm"),
    ("Params", lambda: _params(pump_speed_rpm=float("nan")), ValueError, "pump_speed_rpm"),
    ("Params", lambda: _params(pump_speed_rpm=float("inf")), ValueError, "pump_speed_rpm"),
    ("Params", lambda: _params(pump_speed_rpm=-1.0), ValueError, "pump_speed_rpm"),
    ("Params", lambda: _params(pump_speed_rpm="fast"), (TypeError, ValueError),
     "pump_speed_rpm"),
    ("Params", lambda: _params(viscosity=0.0), ValueError, "viscosity"),
    ("Params", lambda: _params(motor_coulomb_torque=5.0, motor_breakaway_torque=1.0),
     ValueError, "motor_coulomb_torque"),
    ("Params", lambda: Params({"pump_speed_rpm": 1000.0, "bogus": 1.0}), ValueError, "bogus"),
    ("simulate", lambda: highfid.simulate("nominal", S.start_from_rest(Params.nominal())),
     TypeError, "Params"),
    ("simulate", lambda: highfid.simulate(Params.nominal(), "start"), TypeError, "scenario"),
    ("simulate", lambda: highfid.simulate(Params.nominal(), S.start_from_rest(Params.nominal()),
                                          highfid.SolverSettings(dt=-1.0)), ValueError, "dt"),
    ("evaluate_ctqs", lambda: highfid.evaluate_ctqs({"pump_speed_rpm": 1000}), TypeError,
     "Params"),
    ("scenarios", lambda: S.to_neutral(Params.nominal(), 2), ValueError, "direction"),
    ("scenarios", lambda: S.to_neutral(Params.nominal(), 1, window_s=float("nan")), ValueError,
     "window_s"),
    ("InputSpace", lambda: InputSpace((Dim("pump_speed_rpm", 1800.0, 700.0),)), ValueError,
     "pump_speed_rpm"),
    ("InputSpace", lambda: InputSpace((Dim("pump_speed_rpm", 700.0, 1800.0),
                                        Dim("pump_speed_rpm", 800.0, 1700.0))), ValueError,
     "pump_speed_rpm"),
    ("InputSpace", lambda: InputSpace((Dim("viscosity", 0.0, 0.03, scale="log"),)),
     ValueError, "viscosity"),
    ("InputSpace", lambda: InputSpace((Dim("pump_speed_rpm", float("nan"), 1800.0),)),
     ValueError, "pump_speed_rpm"),
    ("Surrogate.fit", lambda: make_model("mlp").fit(design(0), analytic(design(0)),
                                                    space=SPACE), ValueError, "design"),
    ("Surrogate.fit", lambda: make_model("gp").fit(design(1), analytic(design(1)),
                                                   space=SPACE), ValueError, "design"),
    ("Surrogate.fit", lambda: make_model("rom").fit(design(20), analytic(design(10)),
                                                    space=SPACE), ValueError, "rows"),
    ("Surrogate.fit", lambda: make_model("mlp").fit(
        design(20).assign(pump_speed_rpm=np.nan), analytic(design(20)), space=SPACE),
     ValueError, "pump_speed_rpm"),
    ("Surrogate.fit", lambda: make_model("gp").fit(
        design(20), analytic(design(20)).assign(torque_ripple_pct=np.inf), space=SPACE),
     ValueError, "torque_ripple_pct"),
    ("Surrogate.fit", lambda: make_model("forest"), (KeyError, ValueError), "forest"),
]


@pytest.mark.parametrize("entry, call, exc, word", API_CASES,
                         ids=[f"{e}-{i}" for i, (e, *_r) in enumerate(API_CASES)])
def test_api_bad_input_raises_a_named_error(entry, call, exc, word):
    with pytest.raises(exc) as info:
        call()
    assert word in str(info.value), str(info.value)
    COUNT[entry] += 1


@pytest.fixture(scope="module")
def fitted(files):
    return load_model(str(files["models"] / "rom"))


PREDICT_CASES = [
    ("Surrogate.predict", lambda X: X.drop(columns=["viscosity"]), "viscosity"),
    ("Surrogate.predict", lambda X: X.assign(bogus=1.0), "bogus"),
    ("Surrogate.predict", lambda X: X.assign(pump_speed_rpm=np.nan), "pump_speed_rpm"),
    ("Surrogate.predict", lambda X: X.assign(pump_speed_rpm=5000.0), "pump_speed_rpm"),
    ("Surrogate.predict", lambda X: X.assign(load_pressure_psi="high"), "load_pressure_psi"),
    ("Surrogate.predict", lambda X: X.iloc[:0], "no designs"),
]


@pytest.mark.parametrize("entry, change, word", PREDICT_CASES,
                         ids=[f"{e}-{i}" for i, (e, *_r) in enumerate(PREDICT_CASES)])
def test_predict_bad_input_raises_a_named_error(fitted, entry, change, word):
    X = design(5)
    with pytest.raises((ValueError, TypeError, KeyError)) as info:
        fitted.predict(change(X))
    assert word in str(info.value), str(info.value)
    COUNT[entry] += 1


LOAD_CASES = [
    ("Surrogate.load", "missing", "does_not_exist"),
    ("Surrogate.load", "corrupt", "corrupt_models"),
    ("Surrogate.load", "file", "a_file.txt"),
    ("Surrogate.load", "empty", "empty"),
]


@pytest.mark.parametrize("entry, which, word", LOAD_CASES,
                         ids=[f"{e}-{i}" for i, (e, *_r) in enumerate(LOAD_CASES)])
def test_load_of_a_bad_model_path_raises_a_named_error(files, entry, which, word):
    path = files[which] / "rom" if which == "corrupt" else files[which]
    with pytest.raises((ValueError, FileNotFoundError)) as info:
        load_model(str(path))
    assert word in str(info.value), str(info.value)
    COUNT[entry] += 1


def test_zz_count_of_the_bad_input_cases():
    """Runs last in this module: the count by command / entry point (issue 13: >= 80)."""
    total = sum(COUNT.values())
    print("\nbad-input cases by command / entry point:")
    for k, v in sorted(COUNT.items()):
        print(f"  {k:<20} {v}")
    print(f"  {'total':<20} {total}")
    if total:           # when the whole module ran
        assert total >= 80
    cli = sum(v for k, v in COUNT.items() if k.split()[0] in CLI_COMMANDS)
    if cli >= len(CLI_CASES):          # every CLI case ran: issue 38's >= 150
        assert len(CLI_CASES) >= 150
