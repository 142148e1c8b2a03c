"""Table cells and tables of the report and the summary: numbers formatted once, the
CTQ units (``highfid.ctq.CTQ_UNITS``), Markdown and HTML tables."""
from __future__ import annotations

import html

import numpy as np

MAIN_COLUMNS = ["model", "ctq", "unit", "n", "r2", "rmse", "mae", "max_error", "nrmse"]


def fmt(v, kind: str = "g") -> str:
    """A table cell: R^2 with 4 decimals, other numbers with 4 significant digits."""
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "n/a"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if kind == "r2":
        return f"{float(v):.4f}"
    if kind == "r2fine":     # R^2 beside a ceiling close to 1: enough digits to differ
        return f"{float(v):.6f}"
    if kind == "pct":
        return f"{float(v):+.2f}"
    return f"{float(v):.4g}"


def _md_cell(s: str) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def _md_table(headers: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(map(_md_cell, headers)) + " |",
           "|" + "|".join("---" for _ in headers) + "|"]
    out += ["| " + " | ".join(map(_md_cell, r)) + " |" for r in rows]
    return "\n".join(out)


def _html_table(headers: list[str], rows: list[list[str]], cls: str = "") -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>"
                   for r in rows)
    return f'<table class="{cls}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'
