"""The explorer's page (Dash: Flask and Plotly, one Python process, callbacks in
Python, so every number on the page comes from ``session``).

Layout: the model and its trained box on top; on the left one control per design
parameter (slider and number box, in the friendly unit), the fields outside the space
read-only, the design-file buttons; on the right the four CTQs with their 95 % intervals
and the model that answered each, the full-model check with its list, the
one-at-a-time curves and the two-parameter map with the 30 psi contour.

A value typed into a number box outside the trained range is refused with the range
shown and nothing is sent to the model. Each page element the tests read has an id; the
CTQ cards carry the exact values as JSON in ``data-ctqs`` and the design in
``data-design``.
"""
from __future__ import annotations

import base64
import json
import math
import time

import numpy as np

from highfid.ctq import NEUTRAL_CTQS

from pipelines.explorer import production
from pipelines.explorer.session import SPEC_PSI, Session

CTQ_LABELS = {"neutral_pressure_fn_psi": ("F-to-N neutral pressure", "psi"),
              "neutral_pressure_rn_psi": ("R-to-N neutral pressure", "psi"),
              "starting_torque_nm": ("starting torque", "N m"),
              "torque_ripple_pct": ("torque ripple", "%")}
POLL_MS = 500
"""How often the page asks for the full-model checks' progress."""
MAP_AFTER_MS = 300
"""The map follows the design once it has held still this long [ms]: a drag or a run of
key presses asks for the CTQs and curves of each position (the 200 ms of issue 26), the
map (289 designs and a contour, as long again as a move) only for where it stops."""

_SETTLED = """function (design) {
    // the design the map is drawn for: this one, once no newer one came for %d ms
    window._explorerDesign = design;
    return new Promise(resolve => setTimeout(() => resolve(
        window._explorerDesign === design ? design : window.dash_clientside.no_update), %d));
}""" % (MAP_AFTER_MS, MAP_AFTER_MS)


def _slider_id(name):
    return {"type": "slider", "name": name}


def _box_id(name):
    return {"type": "box", "name": name}


def build_app(session: Session, design: dict | None = None):
    """The Dash app of ``session``, opened at ``design`` (model units; default nominal)."""
    import dash
    from dash import ALL, Input, Output, State, ctx, dcc, html, no_update

    start = dict(session.nominal(), **(design or {}))
    app = dash.Dash(__name__, title="HST design explorer", update_title=None)
    names = [c.name for c in session.controls]
    px, py = session.strongest(start, NEUTRAL_CTQS[0])

    def control_row(c):
        v = c.shown(start[c.name])
        step = (c.hi - c.lo) / 200.0
        return html.Div(className="control", children=[
            html.Label(f"{c.name} [{c.unit}]", htmlFor=f"box-{c.name}"),
            html.Div(style={"display": "flex", "gap": "8px", "alignItems": "center"}, children=[
                html.Div(style={"flex": "1"}, children=dcc.Slider(
                    id=_slider_id(c.name), min=c.lo, max=c.hi, step=step, value=v,
                    marks=None, updatemode="drag",
                    tooltip={"placement": "bottom", "always_visible": False})),
                dcc.Input(id=_box_id(c.name), type="number", value=_round(v), debounce=True,
                          style={"width": "130px"}, name=c.name)]),
            html.Div(f"trained range [{c.lo:.6g}, {c.hi:.6g}] {c.unit}", className="range",
                     style={"fontSize": "11px", "color": "#666"})])

    base = session.base_fields()
    app.layout = html.Div(style={"fontFamily": "sans-serif", "margin": "12px"}, children=[
        html.H2("HST design explorer"),
        html.Div(id="model-label", children=f"model: {session.loaded.label}"),
        html.Div(id="box-flag", style={"color": "#b00", "fontWeight": "bold"}),
        html.Div(id="refused", role="alert", style={"color": "#b00", "minHeight": "1.2em"}),
        dcc.Store(id="design", data=start),
        dcc.Store(id="map-design"),
        html.Div(style={"display": "flex", "gap": "24px"}, children=[
            html.Div(style={"width": "380px", "flex": "none"}, children=[
                html.H3("design parameters"),
                *[control_row(c) for c in session.controls],
                html.Div(style={"marginTop": "12px", "display": "flex", "gap": "8px"}, children=[
                    html.Button("save design", id="save"),
                    dcc.Upload(html.Button("load design"), id="load", accept=".toml"),
                    dcc.Download(id="download")]),
                html.Details([html.Summary(f"{len(base)} fields outside the space "
                                           "(the model's base design, read-only)"),
                              html.Table(id="base-fields", children=[
                                  html.Tr([html.Td(k), html.Td(f"{v:.6g}")]) for k, v in base])]),
            ]),
            html.Div(style={"flex": "1", "minWidth": "0"}, children=[
                html.Div(id="ctqs", style={"display": "flex", "gap": "12px"},
                         children=[_card(c) for c in CTQ_LABELS]),
                html.Div(style={"margin": "10px 0"}, children=[
                    html.Button("check on the full model", id="check"),
                    html.Span(id="check-progress", style={"marginLeft": "10px"}),
                    dcc.Interval(id="poll", interval=POLL_MS, disabled=True)]),
                html.Table(id="checks", style={"borderCollapse": "collapse",
                                               "fontSize": "13px"}),
                html.Div(style={"margin": "10px 0"}, children=[
                    html.Button("tolerance view", id="tolerance",
                                disabled=session.tolerances is None,
                                title=(f"hst tolerance with {session.tolerances}"
                                       if session.tolerances else
                                       "start hst explore --tolerances FILE")),
                    html.Div(id="tolerance-view", style={"fontSize": "13px"})]),
                production.panel(session),
                dcc.Dropdown(id="curves-ctq", options=[{"label": f"curves of {v[0]}",
                                                        "value": k}
                                                       for k, v in CTQ_LABELS.items()],
                             value=NEUTRAL_CTQS[0], clearable=False, style={"width": "360px"}),
                dcc.Graph(id="curves", config={"displayModeBar": False}),
                html.Div(id="curves-key", style={"fontSize": "11px"}, children=[
                    html.Span(c.name, style={"color": PALETTE[n % len(PALETTE)],
                                             "marginRight": "10px", "fontWeight": "bold"})
                    for n, c in enumerate(session.controls)]),
                html.Div(style={"display": "flex", "gap": "8px"}, children=[
                    dcc.Dropdown(id="map-x", options=names, value=px, clearable=False,
                                 style={"width": "240px"}),
                    dcc.Dropdown(id="map-y", options=names, value=py, clearable=False,
                                 style={"width": "240px"}),
                    dcc.Dropdown(id="map-ctq", options=list(CTQ_LABELS), value=NEUTRAL_CTQS[0],
                                 clearable=False, style={"width": "260px"})]),
                dcc.Graph(id="map", config={"displayModeBar": False}),
            ]),
        ]),
    ])

    # --- a move: the design, then its answer (CTQs and curves) in the same response ----
    # the cards stay on the page; a move sets their texts and colour (new components
    # would make the page re-walk its layout)
    card_outputs = [Output(f"ctq-{c}-{part}", prop) for c in CTQ_LABELS
                    for part, prop in CARD_PARTS]
    answer_outputs = [*card_outputs, Output("ctqs", "data-ctqs"),
                      Output("ctqs", "data-design"), Output("curves", "figure"),
                      Output("box-flag", "children")]

    def answer(design, curves_ctq):
        res = session.predict(design)
        cards = [x for c, r in res["ctqs"].items() for x in _card_parts(c, r)]
        flag = (f"outside the trained box: {', '.join(res['outside'])} (extrapolated)"
                if res["outside"] else "")
        exact = {c: r["value"] for c, r in res["ctqs"].items()}
        return [*cards, json.dumps(exact), json.dumps(design),
                _curves_figure(session, design, curves_ctq), flag]

    @app.callback(Output("design", "data"), Output({"type": "slider", "name": ALL}, "value"),
                  Output({"type": "box", "name": ALL}, "value"), Output("refused", "children"),
                  *answer_outputs,
                  Input({"type": "slider", "name": ALL}, "value"),
                  Input({"type": "box", "name": ALL}, "value"),
                  State("design", "data"), State("curves-ctq", "value"))
    def move(sliders, boxes, design, curves_ctq):
        trig = ctx.triggered_id
        n = len(names)
        if trig is None:                   # the page opens: the answer of the start design
            return [no_update, [no_update] * n, [no_update] * n, ""] + answer(design,
                                                                              curves_ctq)
        i = names.index(trig["name"])
        typed = (sliders if trig["type"] == "slider" else boxes)[i]
        try:
            value = session.checked(trig["name"], typed)
        except ValueError as exc:          # refused: the model is not asked, the box
            boxes = [no_update] * n        # shows the design's value again
            boxes[i] = _round(session.controls[i].shown(design[trig["name"]]))
            return [no_update, [no_update] * n, boxes, f"refused: {exc}"] + \
                [no_update] * len(answer_outputs)
        design = dict(design, **{trig["name"]: value})
        c = session.controls[i]
        new_sliders, new_boxes = [no_update] * n, [no_update] * n
        if trig["type"] == "slider":
            new_boxes[i] = _round(c.shown(value))
        else:
            new_sliders[i] = c.shown(value)
        return [design, new_sliders, new_boxes, ""] + answer(design, curves_ctq)

    @app.callback(Output("curves", "figure", allow_duplicate=True),
                  Input("curves-ctq", "value"), State("design", "data"),
                  prevent_initial_call=True)
    def curves_of(ctq_name, design):
        return _curves_figure(session, design, ctq_name)

    # the map follows the answer once the design holds still (MAP_AFTER_MS)
    app.clientside_callback(_SETTLED, Output("map-design", "data"),
                            Input("ctqs", "data-design"))

    @app.callback(Output("map", "figure"), Input("map-design", "data"),
                  Input("map-x", "value"), Input("map-y", "value"), Input("map-ctq", "value"))
    def draw_map(design_json, px, py, ctq_name):
        design = json.loads(design_json) if design_json else start
        return _map_figure(session, design, px, py, ctq_name)

    # --- full-model checks ---------------------------------------------------------------
    @app.callback(Output("poll", "disabled"), Output("check-progress", "children",
                                                     allow_duplicate=True),
                  Input("check", "n_clicks"), State("design", "data"),
                  prevent_initial_call=True)
    def check(_, design):
        chk = session.start_check(design)
        return False, f"full model running on design {chk.id + 1} ..."

    @app.callback(Output("poll", "disabled", allow_duplicate=True),
                  Output("tolerance-view", "children", allow_duplicate=True),
                  Input("tolerance", "n_clicks"), State("design", "data"),
                  prevent_initial_call=True)
    def tolerance(_, design):
        session.start_tolerance(design)
        return False, "tolerance analysis running (hst tolerance on the surrogate) ..."

    @app.callback(Output("poll", "disabled", allow_duplicate=True),
                  Output("robust-view", "children", allow_duplicate=True),
                  Input("robust", "n_clicks"), State("design", "data"),
                  State("robust-target", "value"), prevent_initial_call=True)
    def robust(_, design, target_pct):
        try:
            session.start_robust(design, float(target_pct) / 100.0)
        except (TypeError, ValueError) as exc:
            return no_update, html.Div(f"refused: {exc}", style={"color": "#b00"})
        return False, "robust search running (hst robust --nearest on the surrogate) ..."

    @app.callback(Output("checks", "children"), Output("check-progress", "children"),
                  Output("tolerance-view", "children"), Output("robust-view", "children"),
                  Output("robust-design", "data"), Output("robust-load", "disabled"),
                  Output("poll", "disabled", allow_duplicate=True), Input("poll", "n_intervals"),
                  prevent_initial_call=True)
    def progress(_):
        session.poll()
        checks, tol, rob = session.checks, session.tolerance_runs, session.robust_runs
        running = [c for c in checks if c.status == "running"]
        text = (f"full model running ({time.time() - running[0].started:.0f} s) ..."
                if running else (f"full model done: design {checks[-1].id + 1}"
                                 if checks else ""))
        view = no_update
        if tol and tol[-1].status != "running":
            view = _tolerance_view(tol[-1])
        rview, found, no_load = no_update, no_update, no_update
        if rob and rob[-1].status != "running":
            rview, found = production.view(rob[-1])
            no_load = found is None
        busy = running or any(r and r[-1].status == "running" for r in (tol, rob))
        return _checks_table(checks), text, view, rview, found, no_load, not busy

    # --- design files ----------------------------------------------------------------
    @app.callback(Output("download", "data"), Input("save", "n_clicks"),
                  State("design", "data"), prevent_initial_call=True)
    def save(_, design):
        return dict(content=session.design_file(design), filename="design.toml")

    def moved_design_outputs():
        """What a design that replaces the page's sets: the design, sliders, boxes, the
        refusal line and every answer (a loaded file, the found robust design)."""
        return [Output("design", "data", allow_duplicate=True),
                Output({"type": "slider", "name": ALL}, "value", allow_duplicate=True),
                Output({"type": "box", "name": ALL}, "value", allow_duplicate=True),
                Output("refused", "children", allow_duplicate=True),
                *[Output(o.component_id, o.component_property, allow_duplicate=True)
                  for o in answer_outputs]]

    @app.callback(*moved_design_outputs(),
                  Input("load", "contents"), State("load", "filename"),
                  State("curves-ctq", "value"), prevent_initial_call=True)
    def load(contents, filename, curves_ctq):
        return _loaded(*_read_upload(contents, filename), curves_ctq)

    def _read_upload(contents, filename):
        try:
            text = base64.b64decode(contents.split(",", 1)[1]).decode()
            return session.read_design_file(text, filename), None
        except ValueError as exc:
            return None, f"refused {filename}: {exc}"

    def _loaded(design, refused, curves_ctq):
        if design is None:
            return [no_update] * 3 + [refused] + [no_update] * len(answer_outputs)
        shown = [c.shown(design[c.name]) for c in session.controls]
        return [design, shown, [_round(v) for v in shown], ""] + answer(design, curves_ctq)

    @app.callback(*moved_design_outputs(),
                  Input("robust-load", "n_clicks"), State("robust-design", "data"),
                  State("curves-ctq", "value"), prevent_initial_call=True)
    def load_robust(_, found, curves_ctq):
        """"load the found design": the page moves to the robust design."""
        return _loaded(dict(found), None, curves_ctq) if found else \
            _loaded(None, "no robust design to load", curves_ctq)

    return app


# --- pieces of the page ---------------------------------------------------------------
def _round(v: float) -> float:
    return float(f"{v:.6g}")


CARD_PARTS = (("box", "style"), ("value", "children"), ("band", "children"),
              ("model", "children"))
"""The parts of a CTQ card a move sets (``_card_parts``), as (id suffix, property)."""
_CARD_STYLE = {"border": "1px solid #ccc", "borderRadius": "6px", "padding": "8px",
               "minWidth": "170px", "background": "#f7f7f7"}


def _card(ctq_name: str):
    """The card of one CTQ, empty until the first answer (``_card_parts``)."""
    from dash import html
    label, _ = CTQ_LABELS[ctq_name]
    return html.Div(id=f"ctq-{ctq_name}-box", className="ctq", style=_CARD_STYLE, children=[
        html.Div(label, style={"fontSize": "12px", "color": "#555"}),
        html.Div(id=f"ctq-{ctq_name}-value", className="value",
                 style={"fontSize": "22px", "fontWeight": "bold"}),
        html.Div(id=f"ctq-{ctq_name}-band", style={"fontSize": "12px"}),
        html.Div(id=f"ctq-{ctq_name}-model", style={"fontSize": "12px"})])


def _card_parts(ctq_name: str, r: dict) -> list:
    """The card's colour (red above the 30 psi spec), value, 95 % interval and the
    model that answered, in CARD_PARTS order."""
    _, unit = CTQ_LABELS[ctq_name]
    band = (f"95 %: [{r['lo']:.4g}, {r['hi']:.4g}]" if r["lo"] is not None else "no interval")
    over = ctq_name in NEUTRAL_CTQS and r["value"] > SPEC_PSI
    style = dict(_CARD_STYLE, background="#fde8e8" if over else "#f7f7f7")
    answered = f"answered by {r['model']}" + (f"; above the {SPEC_PSI:g} psi spec"
                                              if over else "")
    return [style, f"{r['value']:.4g} {unit}", band, answered]


def _curves_figure(session: Session, design: dict, ctq_name: str) -> dict:
    """One-at-a-time curves of ``ctq_name`` on one chart (a spider plot): each parameter
    moved over its trained range (x: 0 at its lower bound, 1 at its upper bound; on a log
    scale for log parameters), the others held at the design; the band of the 95 %
    interval, the design's position on each curve marked, the 30 psi spec on a neutral
    pressure. A plain Plotly figure dict on one pair of axes: the browser redraws it in
    tens of ms (one panel per parameter took about 350 ms)."""
    from surrogate.metrics import Z95
    curves = session.curves(design, ctq_name)
    label, unit = CTQ_LABELS[ctq_name]
    lines, band_x, band_y, mark_x, mark_y, mark_c = [], [], [], [], [], []
    for n, c in enumerate(session.controls):
        color = PALETTE[n % len(PALETTE)]
        xv, y, std = curves[c.name]
        u = _position(xv, c)
        if std is not None:                # every band in one trace (polygons split by None)
            s = Z95 * std
            band_x += list(u) + list(u[::-1]) + [None]
            band_y += (y + s).tolist() + (y - s)[::-1].tolist() + [None]
        lines.append({"type": "scatter", "x": u.tolist(), "y": y.tolist(), "mode": "lines",
                      "line": {"color": color, "width": 1.5}, "name": c.name,
                      "customdata": (xv / c.factor).tolist(),
                      "hovertemplate": f"{c.name} = %{{customdata:.4g}} {c.unit}<br>"
                      f"{label} %{{y:.4g}} {unit}<extra></extra>"})
        x0 = design[c.name]
        mark_x.append(float(_position(np.array([x0]), c)[0]))
        mark_y.append(float(np.interp(x0, xv, y)))
        mark_c.append(color)
    traces = []
    if band_x:
        traces.append({"type": "scatter", "x": band_x, "y": band_y, "fill": "toself",
                       "line": {"width": 0}, "fillcolor": "rgba(31,119,180,0.12)",
                       "hoverinfo": "skip", "name": "95 % intervals"})
    traces += lines
    traces.append({"type": "scatter", "x": mark_x, "y": mark_y, "mode": "markers",
                   "marker": {"color": mark_c, "size": 8, "line": {"color": "black",
                                                                   "width": 1}},
                   "name": "the design", "hoverinfo": "skip"})
    if ctq_name in NEUTRAL_CTQS:
        traces.append({"type": "scatter", "x": [0, 1], "y": [SPEC_PSI, SPEC_PSI],
                       "mode": "lines", "name": f"{SPEC_PSI:g} psi spec",
                       "line": {"color": "#b00", "dash": "dash", "width": 1.5}})
    layout = {"height": 430, "margin": {"l": 60, "r": 10, "t": 30, "b": 45},
              "plot_bgcolor": "white",
              "title": {"text": f"{label}, one parameter at a time (markers: the design)",
                        "font": {"size": 13}},
              "xaxis": {"title": "position in the trained range (0: lower bound, 1: upper)",
                        "range": [-0.02, 1.02], "gridcolor": "#eee"},
              "yaxis": {"title": f"{label} [{unit}]", "gridcolor": "#eee"},
              "showlegend": False}
    return {"data": traces, "layout": layout}


def _position(x: np.ndarray, c) -> np.ndarray:
    """Where model-unit values ``x`` lie in control ``c``'s range: 0 at the lower bound, 1
    at the upper (log parameters on a log scale)."""
    lo, hi = c.model(c.lo), c.model(c.hi)
    if c.log:
        return (np.log(x) - math.log(lo)) / (math.log(hi) - math.log(lo))
    return (x - lo) / (hi - lo)


PALETTE = ("rgb(31,119,180)", "rgb(255,127,14)", "rgb(44,160,44)", "rgb(214,39,40)",
           "rgb(148,103,189)", "rgb(140,86,75)", "rgb(227,119,194)", "rgb(127,127,127)",
           "rgb(188,189,34)", "rgb(23,190,207)", "rgb(0,0,0)", "rgb(174,199,232)")


def _map_figure(session: Session, design: dict, px: str, py: str, ctq_name: str):
    """The CTQ over two parameters, the others at the design; on a neutral CTQ the
    30 psi contour (the region under it meets the spec)."""
    import plotly.graph_objects as go
    if px == py:
        return go.Figure(layout={"title": "choose two different parameters"})
    cx = next(c for c in session.controls if c.name == px)
    cy = next(c for c in session.controls if c.name == py)
    xs, ys, z = session.grid_map(design, px, py, ctq_name)
    fig = go.Figure(go.Heatmap(x=xs / cx.factor, y=ys / cy.factor, z=z, colorscale="Viridis",
                               colorbar={"title": CTQ_LABELS[ctq_name][1]}))
    if ctq_name in NEUTRAL_CTQS and z.min() < SPEC_PSI < z.max():
        fig.add_trace(go.Contour(x=xs / cx.factor, y=ys / cy.factor, z=z, showscale=False,
                                 contours={"start": SPEC_PSI, "end": SPEC_PSI, "size": 1,
                                           "coloring": "none", "showlabels": True},
                                 line={"color": "white", "width": 2}, name="30 psi"))
    fig.add_trace(go.Scatter(x=[cx.shown(design[px])], y=[cy.shown(design[py])],
                             mode="markers", marker={"color": "red", "size": 10},
                             name="design"))
    fig.update_layout(height=420, margin={"l": 60, "r": 10, "t": 30, "b": 50},
                      legend={"x": 0.01, "y": 0.99, "bgcolor": "rgba(255,255,255,0.7)"},
                      title=f"{CTQ_LABELS[ctq_name][0]} over {px} x {py}",
                      xaxis_title=f"{px} [{cx.unit}]", yaxis_title=f"{py} [{cy.unit}]",
                      xaxis_type="log" if cx.log else "linear",
                      yaxis_type="log" if cy.log else "linear")
    return fig


def _tolerance_view(run):
    """The tolerance view: per spec'd CTQ the share of built units outside spec and the
    tolerance to tighten first (``hst tolerance``'s headline), for the design it ran on."""
    from dash import html
    if run.error:
        return html.Div(f"tolerance analysis failed: {run.error}", style={"color": "#b00"})
    r = run.result
    return html.Div(id="tolerance-result", **{"data-headline": json.dumps(r["headline"])},
                    children=[html.Div(f"{r['n_units']} built units on the surrogate:"),
                              html.Ul([html.Li(line) for line in r["headline"]])])


def _checks_table(checks):
    """The checked designs: per CTQ the full model beside the prediction."""
    from dash import html
    if not checks:
        return []
    head = html.Tr([html.Th("design"), html.Th("status"),
                    *[html.Th(CTQ_LABELS[c][0]) for c in CTQ_LABELS]])
    rows = [head]
    for chk in checks:
        cells = []
        for c in CTQ_LABELS:
            p = chk.predicted["ctqs"][c]["value"]
            f = (chk.result or {}).get(c)
            ok = f is not None and isinstance(f, float) and math.isfinite(f)
            cells.append(html.Td(f"full {f:.4g} / surrogate {p:.4g}" if ok else
                                 f"surrogate {p:.4g}", className=f"check-{c}",
                                 **({"data-full": repr(f)} if ok else {})))
        rows.append(html.Tr(id=f"check-{chk.id}", children=[
            html.Td(str(chk.id + 1)), html.Td(chk.status if not chk.error else
                                              f"failed: {chk.error}"), *cells]))
    return rows
