"""The report of ``hst tolerance``: the answer on the first screen, then the histograms with
the spec lines, the tolerance ranking and (with ``--verify``) the full model beside the
surrogate. HTML (plots embedded) and Markdown (plots beside it), plus ``tolerance.json``."""
from __future__ import annotations

import base64
import html
from pathlib import Path

import numpy as np

from highfid.ctq import CTQ_UNITS
from surrogate.jsonable import write_json
from surrogate.share import Share


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def histograms(a, path: Path) -> Path:
    """One panel per CTQ: the surrogate's units (and the full model's, verified), the
    spec limits as red lines, the share outside in the title."""
    from surrogate.data import CTQS
    plt = _plt()
    fig, axes = plt.subplots(1, len(CTQS), figsize=(4.2 * len(CTQS), 3.3))
    F = (a.verify or {}).get("frame")
    for ax, c in zip(axes, CTQS):
        y = a.P[c].to_numpy(float)
        lo, hi = np.percentile(y, [0.05, 99.95])
        lim = a.tf.specs.get(c) or {}
        edges = [v for v in lim.values()]
        span = [min([lo] + edges), max([hi] + edges)]
        pad = 0.05 * (span[1] - span[0] or abs(span[0]) or 1.0)
        bins = np.linspace(span[0] - pad, span[1] + pad, 60)
        ax.hist(y, bins=bins, density=True, color="#4c72b0", alpha=0.75,
                label=f"surrogate, {len(y):,} units")
        if F is not None:
            f = F[c][F.status == "ok"].to_numpy(float)
            ax.hist(f, bins=bins, density=True, histtype="step", color="black", lw=1.4,
                    label=f"full model, {len(f)} units")
        for k, v in lim.items():
            ax.axvline(v, color="#c44e52", lw=2)
            ax.text(v, ax.get_ylim()[1] * 0.95, f" {k} {v:g}", color="#c44e52", fontsize=8,
                    va="top", ha="left" if k == "max" else "right")
        row = a.summary.set_index("ctq").loc[c]
        title = c
        if lim:
            title += f"\n{100 * row['share']:.2f} % outside ({100 * row['share_lo']:.2f}-" \
                     f"{100 * row['share_hi']:.2f} %)"
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(CTQ_UNITS.get(c, ""), fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7, loc="upper left")
    return _save(plt, fig, path)


def verify_plot(a, path: Path) -> Path | None:
    """Per CTQ, each verified unit's error (full model minus surrogate) against the
    surrogate's 95 % interval (units sorted by the interval's half-width)."""
    v = a.verify
    if not v or "frame" not in v or "pred" not in v:
        return None
    from surrogate.data import CTQS
    from surrogate.metrics import Z95
    F, P = v["frame"], v["pred"]
    ok = (F.status == "ok").to_numpy()
    plt = _plt()
    fig, axes = plt.subplots(1, len(CTQS), figsize=(4.2 * len(CTQS), 3.0))
    for ax, c in zip(axes, CTQS):
        e = (F[c] - P[c]).to_numpy(float)[ok]
        h = Z95 * P[f"{c}_std"].to_numpy(float)[ok] if f"{c}_std" in P else np.zeros(len(e))
        o = np.argsort(h)
        x = np.arange(len(e))
        ax.fill_between(x, -h[o], h[o], color="#4c72b0", alpha=0.25, label="95 % interval")
        inside = np.abs(e[o]) <= h[o]
        ax.plot(x[inside], e[o][inside], ".", ms=3, color="#4c72b0", label="error inside")
        ax.plot(x[~inside], e[o][~inside], ".", ms=4, color="#c44e52", label="error outside")
        ax.axhline(0.0, color="black", lw=0.6)
        ax.set_title(f"{c}: {100 * inside.mean():.0f} % inside", fontsize=9)
        ax.set_xlabel("verified units, by interval width", fontsize=8)
        ax.set_ylabel(f"full - surrogate [{CTQ_UNITS.get(c, '')}]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6, loc="upper left")
    return _save(plt, fig, path)


def ranking_plot(a, path: Path) -> Path | None:
    """Total and first-order Sobol indices of each tolerance, per spec'd CTQ (every CTQ
    when none has a spec)."""
    t = a.sobol
    if not len(t):
        return None
    ctqs = [c for c in a.tf.specs if c in set(t.ctq)] or list(dict.fromkeys(t.ctq))
    plt = _plt()
    fig, axes = plt.subplots(1, len(ctqs), figsize=(4.6 * len(ctqs), 0.45 * t.field.nunique()
                                                     + 1.6), squeeze=False)
    for ax, c in zip(axes[0], ctqs):
        s = t[t.ctq == c].sort_values("ST")
        y = np.arange(len(s))
        ax.barh(y + 0.2, s.ST, 0.4, xerr=s.ST_conf, label="total (ST)", color="#4c72b0")
        ax.barh(y - 0.2, s.S1, 0.4, xerr=s.S1_conf, label="first order (S1)", color="#dd8452")
        ax.set_yticks(y, s.field, fontsize=8)
        ax.set_title(f"{c}: tighten the top one first", fontsize=9)
        ax.set_xlim(left=0.0)
        ax.legend(fontsize=7, loc="lower right")
    return _save(plt, fig, path)


def _fmt(v, nd=4) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return ""
    if isinstance(v, float):
        return f"{v:.{nd}g}"
    return str(v)


def tolerance_summary_rows(a) -> tuple[list[str], list[list[str]]]:
    head = ["CTQ", "mean", "sd", "p1", "p50", "p99", "model std", "spec", "share outside",
            "95 % interval (model error incl.)", "Cpk"]
    rows = []
    for _, r in a.summary.iterrows():
        spec = ", ".join(f"{k} {v:g}" for k, v in (r["spec"] or {}).items())
        rows.append([f"{r['ctq']}", _fmt(r["mean"]), _fmt(r["sd"], 3), _fmt(r["p1"]),
                     _fmt(r["p50"]), _fmt(r["p99"]), _fmt(r["model_std"], 2), spec,
                     "" if not r["spec"] else f"{100 * r['share']:.2f} %",
                     "" if not r["spec"] else
                     f"{100 * r['share_lo']:.2f} - {100 * r['share_hi']:.2f} %",
                     "" if not r["spec"] or r["cpk"] is None else f"{r['cpk']:.2f}"])
    return head, rows


def tolerance_rows(a) -> tuple[list[str], list[list[str]]]:
    head = ["field", "design value", "distribution"]
    spec_ctqs = list(a.tf.specs) or []
    head += [f"ST {c}" for c in spec_ctqs]
    rows = []
    for t in a.tf.tolerances:
        r = [t.field, f"{a.center[t.field]:.5g}", t.describe(a.center[t.field])]
        for c in spec_ctqs:
            s = a.sobol[(a.sobol.ctq == c) & (a.sobol.field == t.field)]
            r.append("" if not len(s) else f"{float(s.ST.iloc[0]):.3f}")
        rows.append(r)
    return head, rows


def full_share(r: dict) -> Share:
    """The full model's units outside spec of one CTQ of ``compare_full`` as a ``Share``."""
    return Share(int(r["full_outside"]), int(r["full_n"]))


def inside95(r: dict, n: int) -> int:
    """Units inside the surrogate's 95 % interval of one CTQ of ``compare_full``."""
    return int(r["inside95"]) if "inside95" in r else int(round(r["coverage95"] * n))


def verify_rows(a) -> tuple[list[str], list[list[str]]]:
    v = a.verify
    head = ["CTQ", "KS distance (means / predictive law)", "full mean / sd", "surrogate mean / sd", "RMSE", "max error",
            "inside the 95 % interval (95 % CP)", "full model outside spec (95 % CP)",
            "surrogate share (all units)"]
    rows = []
    summ = a.summary.set_index("ctq")
    for c, r in v["ctqs"].items():
        fs = "" if "full_share" not in r else full_share(r).text
        ss = "" if "full_share" not in r else f"{100 * summ.loc[c, 'share']:.2f} %"
        ksp = "" if "ks_predictive" not in r else f" / {r['ks_predictive']:.3f}"
        rows.append([c, f"{r['ks']:.3f}{ksp}", f"{r['full_mean']:.4g} / {r['full_sd']:.3g}",
                     f"{r['surrogate_mean']:.4g} / {r['surrogate_sd']:.3g}",
                     f"{r['rmse']:.3g}", f"{r['max_error']:.3g}",
                     "" if "coverage95" not in r else
                     Share(inside95(r, v["n_ok"]), v["n_ok"]).text, fs, ss])
    return head, rows


def oat_rows(a) -> tuple[list[str], list[list[str]]]:
    ctqs = list(a.tf.specs) or list(dict.fromkeys(a.oat.ctq))
    head = ["field"] + [f"full-model variance share {c}" for c in ctqs]
    rows = []
    for f in dict.fromkeys(a.oat.field):
        r = [f]
        for c in ctqs:
            s = a.oat[(a.oat.field == f) & (a.oat.ctq == c)]["share"]
            r.append("" if not len(s) or not np.isfinite(s.iloc[0]) else f"{s.iloc[0]:.3f}")
        rows.append(r)
    return head, rows


def _html_table(head, rows) -> str:
    h = "".join(f"<th>{html.escape(x)}</th>" for x in head)
    b = "".join("<tr>" + "".join(f"<td>{html.escape(str(x))}</td>" for x in r) + "</tr>"
                for r in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{b}</tbody></table>"


def _md_table(head, rows) -> str:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(str(x) for x in r) + " |" for r in rows]
    return "\n".join(out)


def _sections(a) -> list[tuple[str, tuple]]:
    s = [("Per CTQ over the built units", tolerance_summary_rows(a)),
         ("Tolerances and their total Sobol index (tighten the largest first)",
          tolerance_rows(a))]
    if a.verify:
        s.append((f"Full model on {a.verify['n_ok']} of the units (of {a.verify['n']})",
                  verify_rows(a)))
    if a.oat is not None:
        s.append(("Full model, one tolerance at a time (+-1 sd)", oat_rows(a)))
    return s


def _allocation_lines(a) -> list[str]:
    al = a.allocation
    if not al:
        return []
    if not al["feasible"]:
        return [f"Allocation of {al['field']}: not possible: {al['why']}"]
    t = al["tolerance"]
    lines = [f"Allocation: the widest tolerance of {al['field']} that keeps "
             f"{', '.join(al['ctqs'])} outside spec at or below {100 * al['target']:g} % "
             f"({al['criterion']}): {t.describe(a.center[t.field])} "
             f"(x{al['factor']:.3g} the file's); surrogate share {100 * al['share']:.2f} % "
             f"({100 * al['share_lo']:.2f}-{100 * al['share_hi']:.2f} %)"]
    chk = al.get("check")
    if chk:
        for c, r in chk["ctqs"].items():
            if "full_share" in r:
                lines.append(f"  full-model check: {c} outside spec on "
                             f"{full_share(r).text} units")
    return lines


def write(a, out_dir) -> dict:
    """Write ``tolerance.html``, ``tolerance.md``, ``tolerance.json`` and the plots into
    ``out_dir``; returns their paths."""
    out = Path(out_dir)
    (out / "plots").mkdir(parents=True, exist_ok=True)
    figs = [histograms(a, out / "plots" / "histograms.png"),
            ranking_plot(a, out / "plots" / "tolerance_ranking.png"),
            verify_plot(a, out / "plots" / "verify_errors.png")]
    figs = [f for f in figs if f is not None]
    head = a.headline() + _allocation_lines(a)
    if a.verify and a.verify.get("off"):
        head.append("The full model contradicts the surrogate on the verified units: "
                    + "; ".join(a.verify["off"]))
    if a.n_extrapolated:
        head.append(f"{a.n_extrapolated} of {len(a.X)} units lie outside the trained space: "
                    "their CTQs are extrapolated")
    title = f"Production variation: {a.tf.meta.get('name') or Path(a.tf.path).name}"
    sub = (f"{len(a.X):,} units (scrambled Sobol', seed {a.seed}) on {a.model_label}; design: "
           + ", ".join(f"{k} = {v:.5g}" for k, v in a.center.items()))
    srf = a.info.get("surface")
    if srf:
        worst = max(srf["check"].values(), key=lambda r: r["ratio"])
        sub += (f". Units predicted {'on a cubic response surface of the model' if srf['used'] else 'on the model itself (its cubic response surface failed its check)'} "
                f"({srf['model_evaluations']} model evaluations; largest error on the check "
                f"units {worst['ratio']:.2g} of the model's median std)")
    sections = _sections(a)
    imgs = "".join(
        f'<img alt="{f.stem}" src="data:image/png;base64,'
        f'{base64.b64encode(f.read_bytes()).decode()}" style="max-width:100%">' for f in figs)
    page = ["<!doctype html><html><head><meta charset='utf-8'><title>"
            f"{html.escape(title)}</title><style>body{{font-family:sans-serif;margin:1.2em;"
            "max-width:1400px}} table{border-collapse:collapse;font-size:13px;margin:.5em 0}"
            " td,th{border:1px solid #ccc;padding:3px 7px;text-align:right}"
            " td:first-child,th:first-child{text-align:left}"
            " .answer{font-size:17px;background:#f3f6fb;border-left:5px solid #4c72b0;"
            "padding:.6em 1em} .sub{color:#555;font-size:12px}</style></head><body>",
            f"<h1>{html.escape(title)}</h1>",
            "<div class='answer'>" + "".join(f"<p>{html.escape(x)}</p>" for x in head)
            + "</div>", f"<p class='sub'>{html.escape(sub)}</p>", imgs]
    for t, (h, rows) in sections:
        page += [f"<h2>{html.escape(t)}</h2>", _html_table(h, rows)]
    page.append("</body></html>")
    (out / "tolerance.html").write_text("\n".join(page))
    md = [f"# {title}", ""] + [f"**{x}**  " for x in head] + ["", sub, ""]
    md += [f"![{f.stem}](plots/{f.name})" for f in figs] + [""]
    for t, (h, rows) in sections:
        md += [f"## {t}", "", _md_table(h, rows), ""]
    (out / "tolerance.md").write_text("\n".join(md))
    write_json(out / "tolerance.json", as_json(a))
    return {"html": out / "tolerance.html", "md": out / "tolerance.md",
            "json": out / "tolerance.json", "plots": figs}


"""The ``json.dumps`` hook of ``hst tolerance --json`` (``pipelines.cli.tolerance``)."""


def as_json(a) -> dict:
    d = {"model": a.model_label, "design": a.center, "n_units": len(a.X), "seed": a.seed,
         "tolerance_file": a.tf.path,
         "tolerances": [{"field": t.field, "distribution": t.describe(a.center[t.field]),
                         "sd": t.sd(a.center[t.field])} for t in a.tf.tolerances],
         "correlation": {f"{k[0]},{k[1]}": v for k, v in a.tf.correlation.items()},
         "specs": a.tf.specs, "n_extrapolated": a.n_extrapolated,
         "response_surface": a.info.get("surface"),
         "headline": a.headline(),
         "ctqs": a.summary.replace({np.nan: None}).to_dict("records"),
         "sobol": a.sobol.to_dict("records")}
    if a.verify:
        d["verify"] = {k: v for k, v in a.verify.items() if k not in ("frame", "pred")}
    if a.oat is not None:
        d["one_at_a_time"] = a.oat.replace({np.nan: None}).to_dict("records")
    if a.small:
        d["small_shares"] = a.small
    if a.near_limit:
        d["near_limit"] = a.near_limit
    if a.allocation:
        al = {k: v for k, v in a.allocation.items() if k not in ("tf",)}
        if al.get("tolerance") is not None:
            t = al["tolerance"]
            al["tolerance"] = {"field": t.field, "distribution": t.describe(a.center[t.field]),
                               "sd": t.sd(a.center[t.field])}
        d["allocation"] = al
    return d
