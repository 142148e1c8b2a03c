"""The explorer's production panel: "make it robust" from the design on the page.

The search of ``hst robust --nearest --target P`` (``pipelines.design.robust_study``) runs
in the worker process on the surrogate; the panel shows the same answer as the command
(what moved, from and to; the share of built units outside spec before and after, with its
interval; the price in the other CTQs) and a button that loads the found design onto the
page. The full-model proof of that design is ``hst robust ... --verify 500``.
"""
from __future__ import annotations

import json

DEFAULT_TARGET_PCT = 1.0


def panel(session):
    """The panel's components (disabled without a tolerance file)."""
    from dash import dcc, html
    off = session.tolerances is None
    return html.Div(id="production", style={"margin": "10px 0", "padding": "6px 10px",
                                            "border": "1px solid #ddd"}, children=[
        html.B("production: "),
        html.Span("share of built units outside spec at most "),
        dcc.Input(id="robust-target", type="number", value=DEFAULT_TARGET_PCT, min=0.001,
                  max=99.0, step="any", debounce=True, style={"width": "70px"}),
        html.Span(" % "),
        html.Button("make it robust", id="robust", disabled=off,
                    title=("hst robust --nearest on the surrogate" if not off else
                           "start hst explore --tolerances FILE")),
        html.Button("load the found design", id="robust-load", disabled=True,
                    style={"marginLeft": "8px"}),
        dcc.Store(id="robust-design"),
        html.Div(id="robust-view", style={"fontSize": "13px"})])


def view(run):
    """(the panel's answer, the found design or None) of a finished run."""
    from dash import html
    if run.error:
        return html.Div(f"robust search failed: {run.error}", style={"color": "#b00"}), None
    r = {**run.result["answer"], "lines": run.result["lines"]}
    found = r.get("design") if r.get("design") and r.get("moved") else None
    attrs = {"data-moved": json.dumps(r.get("moved") or {}),
             "data-share": json.dumps(r.get("share") or {}),
             "data-start-share": json.dumps((r.get("start") or {}).get("share") or {})}
    lines = [x for x in r["lines"] if not x.startswith("not proven")]
    lines.append("not yet proven on the full model: hst robust ... --verify 500")
    return html.Div(id="robust-result", **attrs,
                    children=html.Ul([html.Li(x) for x in lines])), found
