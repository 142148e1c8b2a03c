"""The report answers first (issue 16): its opening is the summary, which names per CTQ
the model with the best held-out R^2, that model's numbers, the target, the labels'
repeatability ceiling and a verdict that follows from them."""
import math

import pandas as pd
import pytest

from helpers import markdown_table
from pipelines.reports.summary import TARGET_R2, CtqSummary, verdict

from helpers import run_hst

TITLE = "Summary: which model to trust for which CTQ"


def report_md(job) -> str:
    return (job["report"] / "report.md").read_text()


def test_report_opens_with_the_summary(job):
    md = report_md(job)
    headings = [ln for ln in md.splitlines() if ln.startswith("## ")]
    assert headings[0] == f"## {TITLE}"
    first = md.split("## ")[0]
    assert "CTQs meet the held-out target" in first, "the headline stands above everything"
    html = (job["report"] / "report.html").read_text()
    assert html.index(TITLE) < html.index("What it was made from") < html.index(
        "Held-out accuracy")


def test_recommended_model_is_the_champions_choice_best_on_the_worse_of_both_sets(job):
    """The champion chooses on every design that can judge it (issue 37: the training
    designs out of fold and the calibration halves), not on the held-out test tables: the
    recommended model is its choice, the lowest worse-of-both-sets NRMSE on those designs
    or a model the rule prefers (``PREFERENCE``) that they cannot tell apart from it; the
    summary's R^2 are that model's in the held-out tables."""
    from pipelines.jobs.training import PREFERENCE
    from surrogate.registry import load_model
    md = report_md(job)
    sh, srows = markdown_table(md, TITLE)
    mh, mrows = markdown_table(md, "Held-out accuracy: models x CTQs")
    bh, brows = markdown_table(md, "Boundary accuracy: the faces, edges and corners")
    held = pd.DataFrame(mrows, columns=mh).astype({"R^2": float, "RMSE/sd": float})
    edge = pd.DataFrame(brows, columns=bh).astype({"R^2": float, "RMSE/sd": float})
    assert len(srows) == 4 and len(edge) == len(held)
    both = held.merge(edge, on=["model", "CTQ"], suffixes=("", " boundary"))
    champ = load_model(str(job["models"] / "champion"))
    judged = pd.DataFrame(champ.scores_)
    for row in srows:
        s = dict(zip(sh, row))
        assert s["recommended"] == champ.choice[s["CTQ"]], s
        t = judged[judged.ctq == s["CTQ"]].set_index("model")
        lowest = t["worse"].astype(float).idxmin()
        chosen = s["recommended"]
        assert chosen == lowest or (PREFERENCE.index(chosen) < PREFERENCE.index(lowest)
                                    and t.loc[chosen, "worse"] >= t.loc[lowest, "worse"]), s
        r = both[(both.CTQ == s["CTQ"]) & (both.model == chosen)].iloc[0]
        assert float(s["interior R^2"]) == pytest.approx(r["R^2"], abs=5e-5)
        assert float(s["boundary R^2"]) == pytest.approx(r["R^2 boundary"], abs=5e-5)
        meets = float(s["interior R^2"]) >= TARGET_R2
        assert s["verdict"].startswith(f"use {s['recommended']}:" if meets else
                                       f"{s['recommended']} is the best, but check it")


def _summary(**kw):
    base = dict(ctq="neutral_pressure_fn_psi", model="gp", r2=0.999, max_error=1.0,
                spot_r2=0.998, spot_max_error=1.5, ceiling=math.nan,
                table4_model_pct=0.5, table4_full_pct=0.6, verdict="")
    base.update(kw)
    return CtqSummary(**base)


def test_verdict_says_below_target_at_the_limit_and_a_missed_spot_check():
    assert "BELOW the R^2 >= 0.995 target" in verdict(_summary(r2=0.99))
    assert "meets" in verdict(_summary(r2=0.9951))
    # 1 - R^2 = 2e-4 against the labels' 1.5e-4: the label noise is nearly all of it
    assert "at the repeatability limit" in verdict(_summary(r2=0.9998, ceiling=0.99985))
    far = verdict(_summary(r2=0.999, ceiling=0.9999))
    assert "10 x the label noise's" in far
    assert "SPOT CHECK MISSES" in verdict(_summary(spot_max_error=2.5))
    assert "spot check agrees" in verdict(_summary(spot_max_error=2.0))


@pytest.mark.slow   # 20 s; hst evaluate's ceiling (test_surrogate_cli) stays in make test
def test_report_with_measured_label_noise_shows_the_ceiling(job, tmp_path):
    from dataset import repeat
    pairs = repeat.relabel(job["dataset"], n=2, tighten=2.0, inline=True)
    csv = tmp_path / "pairs.csv"
    pairs.to_csv(csv, index=False)
    out = tmp_path / "report"
    rc, stdout, err = run_hst(["report", "--dataset", str(job["dataset"]), "--models",
                               str(job["models"]), "--repeat", str(csv), "--out", str(out),
                               "--spot-check", "0", "--no-tracking"])
    assert rc == 0, err
    sh, srows = markdown_table((out / "report.md").read_text(), TITLE)
    for row in srows:
        ceiling = dict(zip(sh, row))["R^2 ceiling (repeat)"]
        assert 0.0 <= float(ceiling) <= 1.0, row


def test_the_bands_are_k_of_n_judged_by_their_interval(job):
    """Issue 35: the first screen gives each band as "k of n (CP interval)" on the designs
    that calibrated it and on the test designs, k and n those of the main table, and calls a
    band too narrow only where its interval lies below 95 %."""
    import re

    from surrogate.share import Share, clopper_pearson
    md = report_md(job)
    sh, srows = markdown_table(md, TITLE)
    mh, mrows = markdown_table(md, "Held-out accuracy: models x CTQs")
    held = {(r[0], r[1]): dict(zip(mh, r)) for r in mrows}
    pool_col = next(h for h in sh if h.startswith("95% band on its calibration designs"))
    for row in srows:
        s = dict(zip(sh, row))
        main = held[(s["recommended"], s["CTQ"])].get("inside the 95% band (95% CP interval)",
                                                      "-")
        if main != "-":
            assert f"interior {main}" in s["95% band on the test designs"]
        shares = re.findall(r"(\d+) of (\d+) \(([\d.]+)-([\d.]+) %\): ([a-z ]+)",
                            s[pool_col] + "; " + s["95% band on the test designs"])
        for k, n, lo, hi, said in shares:
            clo, chi = clopper_pearson(int(k), int(n))
            assert Share(int(k), int(n)).text.endswith(f"({lo}-{hi} %)")
            assert abs(100 * clo - float(lo)) < 1 and abs(100 * chi - float(hi)) < 1
            assert (said.strip() == "too narrow") == (chi < 0.95)
            if chi >= 0.95 and clo <= 0.95 and max(0.95 - clo, chi - 0.95) > 0.05:
                assert said.strip() == "too few designs to judge"


def test_a_band_is_failed_only_where_its_interval_lies_below_95_percent():
    """3 of 7 inside (9.9-82 %) misses 95 % even on seven designs; 6 of 7 (42-100 %) cannot
    be told from it; 290 of 300 (94-98 %) holds. The verdict and the table say so."""
    from pipelines.reports.summary import summary_rows, test_band_text
    from surrogate.share import Share
    few, miss, many = (_summary(band_test=Share(k, n)) for k, n in ((6, 7), (3, 7), (290, 300)))
    assert test_band_text(few) == "interior 6 of 7 (42-100 %): too few designs to judge"
    assert test_band_text(miss) == "interior 3 of 7 (9.9-82 %): too narrow"
    assert test_band_text(many) == "interior 290 of 300 (94-98 %): holds"
    assert "TOO NARROW" in verdict(miss) and "TOO NARROW" not in verdict(few) + verdict(many)
    headers, rows = summary_rows([few])
    assert dict(zip(headers, rows[0]))["95% band on the test designs"] == test_band_text(few)
