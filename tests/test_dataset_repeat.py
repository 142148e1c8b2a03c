"""`hst dataset repeat`: label noise and R^2 ceiling from re-run designs."""
import numpy as np
import pandas as pd
import pytest

from dataset import repeat
from highfid import NEUTRAL_CTQS
from dataset.generate import generate
from pipelines.cli import main as cli

from helpers import Fake

NOISE_PSI = 0.5


class Noisy(Fake):
    """Neutral pressure = a smooth function of the design + N(0, NOISE_PSI) drawn from the
    solver step (a stand-in for a chaotic trajectory); the other CTQs are exact."""

    def __call__(self, changes, base, settings):
        rec = super().__call__(changes, base, settings)
        seed = abs(hash((round(changes["pump_speed_rpm"], 9), settings["dt"]))) % 2**32
        e = np.random.default_rng(seed).normal(0.0, NOISE_PSI, 2)
        smooth = changes["pump_speed_rpm"] / 100.0
        rec["neutral_pressure_fn_psi"] = smooth + e[0]
        rec["neutral_pressure_rn_psi"] = smooth + e[1]
        return rec


@pytest.fixture(scope="module")
def noisy_dataset(tmp_path_factory):
    d = tmp_path_factory.mktemp("repeat") / "ds"
    generate(d, 150, batch_size=50, inline=True, evaluator=Noisy(fail_above_rpm=1e9))
    return d


def test_noise_and_ceiling_recover_the_known_label_noise(noisy_dataset):
    pairs = repeat.relabel(noisy_dataset, n=120, tighten=2.0, inline=True,
                           evaluator=Noisy(fail_above_rpm=1e9))
    frame = pd.read_parquet(sorted(noisy_dataset.glob("batch-*.parquet")))
    rows = {r.ctq: r for r in repeat.summarise(pairs, frame)}
    for c in ("neutral_pressure_fn_psi", "neutral_pressure_rn_psi"):
        r = rows[c]
        assert r.noise_sd == pytest.approx(NOISE_PSI, rel=0.15)
        # the ceiling is 1 - noise var / total var, total var = smooth var + noise var
        smooth_var = (frame["pump_speed_rpm"] / 100.0).var()
        expected = 1.0 - NOISE_PSI ** 2 / (smooth_var + NOISE_PSI ** 2)
        assert r.r2_ceiling == pytest.approx(expected, abs=0.01)
    exact = rows["starting_torque_nm"]
    assert exact.noise_sd == 0.0 and exact.r2_ceiling == 1.0


def test_settings_are_tightened_and_bad_input_exits_2(capsys, noisy_dataset):
    s = repeat.tightened_settings({k: 1.0 for k in repeat.TIGHTENED}, 4.0)
    assert all(v == 0.25 for v in s.values())
    for argv, words in ((["--n", "1"], ["--n = 1", "[2, 150]"]),
                        (["--tighten", "0.5"], ["--tighten = 0.5", ">= 1"])):
        rc = cli.main(["dataset", "repeat", "--dir", str(noisy_dataset), *argv])
        err = capsys.readouterr().err
        assert rc == 2 and all(w in err for w in words) and "Traceback" not in err
    rc = cli.main(["dataset", "repeat", "--dir", str(noisy_dataset.parent / "none")])
    assert rc == 2 and "no data set there" in capsys.readouterr().err


class Recorder(Fake):
    """Exact CTQs from the design; remembers the settings and load of every call."""

    def __call__(self, changes, base, settings):
        rec = super().__call__(changes, base, settings)
        self.calls[-1]["smoothing"] = settings.get("smoothing", 1.0)
        self.calls[-1]["dt"] = settings["dt"]
        self.calls[-1]["formulation"] = settings.get("formulation")
        return rec


def test_every_perturbation_reruns_every_design_and_compares_what_it_should(noisy_dataset):
    rec = Recorder(fail_above_rpm=1e9)
    pairs = repeat.relabel(noisy_dataset, n=10, tighten=2.0, inline=True, evaluator=rec,
                           perturbations=tuple(repeat.PERTURBATIONS))
    n_kinds = len(repeat.PERTURBATIONS)
    assert len(rec.calls) == 10 * n_kinds
    assert list(pairs["perturbation"].value_counts()) == [10] * n_kinds
    kinds = pairs["perturbation"].to_numpy()
    calls = pd.DataFrame(rec.calls)
    m = repeat.store.read_manifest(noisy_dataset)["solver_settings"]
    assert (calls.loc[kinds == "step", "dt"] == m["dt"] / 2).all()
    assert (calls.loc[kinds == "smoothing", "smoothing"] == 0.5).all()
    assert (calls.loc[kinds == "load600", "load_pressure_psi"] == 600.0).all()
    assert (calls.loc[kinds == "load1500", "load_pressure_psi"] == 1500.0).all()
    assert (calls.loc[kinds == "reference", "formulation"] == "reference").all()
    # the other perturbations keep the data set's own formulation
    assert (calls.loc[kinds != "reference", "formulation"] == m.get("formulation")).all()
    load = pairs[kinds == "load600"]
    assert load["torque_ripple_pct_tight"].isna().all()          # the load sets the ripple
    assert load["neutral_pressure_fn_psi_tight"].notna().all()
    frame = pd.read_parquet(sorted(noisy_dataset.glob("batch-*.parquet")))
    rows = repeat.summarise(pairs, frame)
    assert {(r.perturbation, r.ctq) for r in rows if r.perturbation.startswith("load")} == {
        (k, c) for k in ("load600", "load1500") for c in NEUTRAL_CTQS}
    assert "loaded phase at 600 psi" in repeat.format_summary(rows, 2.0)
    with pytest.raises(ValueError, match="not a perturbation"):
        repeat.check_perturbations(["stepp"])


def test_tightening_the_settings_of_a_data_set_pinned_before_a_field_existed():
    """A manifest's solver settings from before ``step_angle`` existed: the fields it has
    are tightened, the missing one keeps its default (it once raised KeyError)."""
    import highfid
    old = {k: v for k, v in highfid.SolverSettings().to_dict().items() if k != "step_angle"}
    s = repeat.tightened_settings(old, 2.0)
    assert "step_angle" not in s and s["dt"] == old["dt"] / 2.0
    highfid.SolverSettings(**s)          # a valid run configuration


def test_a_data_set_pinned_before_the_formulation_existed_keeps_the_reference():
    """Its labels came from the reference formulation: its new batches must too, or one
    data set would mix two formulations."""
    import highfid
    old = {k: v for k, v in highfid.SolverSettings().to_dict().items() if k != "formulation"}
    assert highfid.SolverSettings.from_dict(old).formulation == "reference"
    assert highfid.SolverSettings().formulation == "reference"          # the default
    with pytest.raises(ValueError, match="not a formulation; choices: reference, fast"):
        highfid.SolverSettings(formulation="quick")
