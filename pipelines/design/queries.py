"""Design-space queries on a surrogate: a point, a grid, an optimum, a sensitivity ranking.

For notebooks::

    from pipelines.design import queries
    m = queries.load("champion")                       # or a saved model directory
    queries.point(m, pump_speed_rpm=1500, load_pressure_psi=1200)
    queries.grid(m, pd.read_csv("designs.csv"))
    queries.optimize(m, "torque_ripple_pct", constraints=["starting_torque_nm >= 150"],
                     fixed={"pump_speed_rpm": 1525})   # then checked by the full model
    queries.sensitivity(m, n=512, plot="sobol.png")    # Sobol indices (SALib)

``load`` takes the registry (``champion``, ``@ALIAS``, a version, ``models:/...``) or a
directory written by ``hst train``. Design parameters left out take the space's nominal
value. Values outside the trained design space are refused with the parameter, its value
and the allowed range (``extrapolate=True`` predicts anyway and flags the rows).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from highfid.specs import number_in_range

CONSTRAINT_RE = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=|<|>)\s*([-+0-9.eE]+)\s*$")


@dataclass
class Loaded:
    """A surrogate and where it came from (registry version, run, data-set manifest)."""

    model: object
    info: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        i = self.info
        if i.get("version"):
            return f"{self.model.name} (hst-surrogate version {i['version']}, {i.get('ref')})"
        return f"{self.model.name} ({i.get('dir', i.get('ref'))})"


def load(ref: str = "champion", tracking_uri: str | None = None) -> Loaded:
    """The model ``ref`` names: a saved model directory or a registry reference."""
    from pipelines.tracking import registry as model_registry
    from pipelines.tracking import store as tracking
    import os
    if not os.path.isdir(ref) and model_registry.model_uri_for(ref) is None:
        raise ValueError(f"model {ref!r} is neither a saved model directory nor a registry "
                         "reference (champion, @ALIAS, VERSION, models:/..., runs:/...)")
    tracker = None if os.path.isdir(ref) else tracking.setup(tracking_uri, create=False)
    model, info = model_registry.load_surrogate(ref, tracker)
    return Loaded(model, info)


def _as_loaded(m) -> Loaded:
    if isinstance(m, Loaded):
        return m
    if isinstance(m, str):
        return load(m)
    return Loaded(m, {"ref": getattr(m, "name", "model")})


def _ctqs():
    from surrogate.data import CTQS
    return CTQS


# --- designs -----------------------------------------------------------------------------------
def nominal_design(space) -> dict[str, float]:
    """The space's nominal design (each parameter's nominal, else the middle of its range)."""
    out = {}
    for d in space.dims:
        if d.nominal is not None:
            out[d.name] = float(d.nominal)
        elif d.scale == "log":
            out[d.name] = math.sqrt(d.lo * d.hi)
        else:
            out[d.name] = 0.5 * (d.lo + d.hi)
    return out


def check_design_value(space, name: str, value, extrapolate: bool = False) -> float:
    """``value`` of design parameter ``name`` as a float, inside the trained range."""
    dims = {d.name: d for d in space.dims}
    if name not in dims:
        raise ValueError(f"unknown design parameter {name!r}; the model takes "
                         f"{', '.join(dims)}")
    d = dims[name]
    if extrapolate:
        return number_in_range(name, value, -math.inf, math.inf, d.unit)
    return number_in_range(name, value, d.lo, d.hi, d.unit,
                           slack=1e-9 * max(d.hi - d.lo, abs(d.hi)),
                           where=" (the allowed range is the design space the model was "
                           "trained on)")


def model_base(model) -> dict[str, float]:
    """The base design a model was trained around: its data set's pinned ``base_params``
    (the calibrated nominal for a model whose manifest is not known)."""
    from pipelines.jobs.evaluation import base_params
    return base_params(_as_loaded(model).info.get("manifest") or {})


def values_of_design(model, prm) -> dict[str, float]:
    """The model's design-parameter values of a whole design (a ``highfid.Params``, from a
    design file), after checking that every field the model does not take as an input
    equals the base design it was trained around: a surrogate only knows designs drawn
    around that base, so another unit is refused with the fields that differ."""
    lm = _as_loaded(model)
    space = lm.model.space_
    inputs = set(space.names) | {r["name"] for r in getattr(space, "derived", ())}
    base = model_base(lm)
    differ = [(k, float(getattr(prm, k)), float(v)) for k, v in base.items()
              if k not in inputs and not math.isclose(getattr(prm, k), v, rel_tol=1e-12,
                                                      abs_tol=1e-300)]
    if differ:
        shown = "; ".join(f"{k} = {a:g} (the model's base: {b:g})" for k, a, b in differ[:5])
        more = f" and {len(differ) - 5} more" if len(differ) > 5 else ""
        raise ValueError(
            f"this design is not of the base design {lm.label} was trained around: "
            f"{len(differ)} field(s) that are not its design parameters differ: {shown}{more}. "
            "Generate a data set around this design (a space file with base = \"FILE\") "
            "and train on it")
    return {n: float(getattr(prm, n)) for n in space.names}


def design_center(model, design=None, values: dict | None = None) -> dict[str, float]:
    """The design a study starts from: the model's nominal, the design parameters of a
    whole design (``values_of_design``), then single values on top (checked).

    Parameters
    ----------
    model : Loaded or str
        The surrogate (its design space and base design).
    design : highfid.Params, optional
        A whole design (a design file's); every field that is not a design parameter of
        the model must be its base design's.
    values : dict, optional
        Design-parameter values (numbers, or text read as numbers) on top.

    Returns
    -------
    dict
        Every design parameter of the model's space, in its units.

    Raises
    ------
    ValueError
        An unknown parameter, a value outside the trained range, a design of another base.
    """
    lm = _as_loaded(model)
    space = lm.model.space_
    center = nominal_design(space)
    if design is not None:
        center.update(values_of_design(lm, design))
    for k, v in (values or {}).items():
        center[k] = check_design_value(space, k, v)
    return center


def design_frame(space, values: dict | None = None, extrapolate: bool = False) -> pd.DataFrame:
    """One design as a one-row frame: ``values`` (checked) over the nominal design."""
    d = nominal_design(space)
    for k, v in (values or {}).items():
        d[k] = check_design_value(space, k, v, extrapolate)
    return pd.DataFrame([d], columns=space.names)


# --- point and grid ------------------------------------------------------------------------------
def point(model, values: dict | None = None, extrapolate: bool = False, **kw) -> dict:
    """CTQs (with ``std`` where the model gives uncertainty) of one design.

    Returns ``{"model", "design", "set", "ctqs": {ctq: {"value", "std"}}}``."""
    lm = _as_loaded(model)
    m = lm.model
    values = {**(values or {}), **kw}
    X = design_frame(m.space_, values, extrapolate)
    P = m.predict(X, return_std=m.supports_std, extrapolate=extrapolate)
    out = {}
    for c in _ctqs():
        std = float(P[f"{c}_std"].iloc[0]) if f"{c}_std" in P else None
        out[c] = {"value": float(P[c].iloc[0]), "std": std}
    res = {"model": lm.label, "version": lm.info.get("version"),
           "design": {k: float(v) for k, v in X.iloc[0].items()},
           "set": sorted(values), "ctqs": out}
    if extrapolate:
        res["extrapolated"] = bool(P["extrapolated"].iloc[0])
    return res


def _check_grid_columns(columns, space) -> None:
    """A grid column that is not a design parameter passes through, unless it looks like
    a mistake: a CTQ column (it would be overwritten), a Params field this model does not
    take, or a near-miss of a parameter's name (it would silently stay nominal)."""
    import difflib

    from highfid.params import Params
    names = list(space.names)
    out_cols = {*_ctqs(), *(f"{c}_std" for c in _ctqs()), "extrapolated"}
    clash = [c for c in columns if c in out_cols]
    if clash:
        raise ValueError(f"the grid has the output columns {clash}; give design parameters "
                         "(and any id columns) only")
    fields = set(Params.nominal().to_dict())
    for c in columns:
        if c in names:
            continue
        if c in fields:
            raise ValueError(f"column {c!r} is a parameter this model was not trained on "
                             f"(it takes {', '.join(names)})")
        near = difflib.get_close_matches(str(c), names, n=1, cutoff=0.85)
        if near:
            raise ValueError(f"column {c!r} is not a design parameter; did you mean "
                             f"{near[0]!r}? (the model takes {', '.join(names)})")


def grid(model, designs: pd.DataFrame, extrapolate: bool = False) -> pd.DataFrame:
    """CTQs of many designs: the columns of ``designs`` that are design parameters (the
    others are kept and passed through), missing parameters at their nominal value."""
    lm = _as_loaded(model)
    m = lm.model
    space = m.space_
    if len(designs) == 0:
        raise ValueError("the grid has no rows")
    names = set(space.names)
    _check_grid_columns(designs.columns, space)
    X = pd.DataFrame({n: np.full(len(designs), v) for n, v in nominal_design(space).items()})
    for c in designs.columns:
        if c in names:
            col = pd.to_numeric(designs[c], errors="coerce").to_numpy(float)
            bad = np.flatnonzero(~np.isfinite(col))
            if len(bad):
                raise ValueError(f"grid row {int(bad[0])}: {c} = {designs[c].iloc[bad[0]]} "
                                 "is not a number")
            X[c] = col
    for j, d in enumerate(space.dims):
        if extrapolate:
            break
        out = np.flatnonzero(space.outside(X[space.names].to_numpy())[:, j])
        if len(out):
            i = int(out[0])
            raise ValueError(f"grid row {i}: {d.name} = {X[d.name].iloc[i]:g} is out of range: "
                             f"allowed [{d.lo:g}, {d.hi:g}]{' ' + d.unit if d.unit else ''} "
                             f"({len(out)} row(s) outside)")
    P = m.predict(X, return_std=m.supports_std, extrapolate=extrapolate)
    keep = designs.reset_index(drop=True).drop(columns=[c for c in designs.columns
                                                        if c in names])
    return pd.concat([keep, X.reset_index(drop=True), P.reset_index(drop=True)], axis=1)


# --- optimisation ---------------------------------------------------------------------------------
def parse_constraint(text: str) -> tuple[str, str, float]:
    """``"CTQ<=VALUE"`` (or >=, <, >) to ``(ctq, op, value)``."""
    m = CONSTRAINT_RE.match(text or "")
    if not m:
        raise ValueError(f"constraint {text!r} must read CTQ<=VALUE or CTQ>=VALUE, with CTQ "
                         f"one of {', '.join(_ctqs())}")
    c, op, v = m.group(1), m.group(2), float(m.group(3))
    if c not in _ctqs():
        raise ValueError(f"constraint {text!r}: {c!r} is not a CTQ; choose from "
                         f"{', '.join(_ctqs())}")
    if op in ("<", ">"):
        raise ValueError(f"constraint {text!r}: a strict {op!r} cannot be told from "
                         f"{op}= on a continuous CTQ; write {c}{op}={m.group(3)}")
    if not math.isfinite(v):
        raise ValueError(f"constraint {text!r}: the value {v} is not finite")
    return c, op, v


def _violation(Y: np.ndarray, cons, scale: np.ndarray, S: np.ndarray | None = None,
               margin: float = 0.0) -> np.ndarray:
    """Sum of the constraints' violations, each over its CTQ's spread; with standard
    deviations ``S``, a constraint binds ``margin`` of them inside its value (the edge of
    the interval meets it, so the full model meets it too with that confidence)."""
    C = list(_ctqs())
    v = np.zeros(len(Y))
    for c, op, val in cons:
        k = C.index(c)
        pad = 0.0 if S is None else margin * S[:, k]
        g = (Y[:, k] + pad - val) if op == "<=" else (val - Y[:, k] + pad)
        v += np.maximum(g, 0.0) / scale[k]
    return v


def optimize(model, objective: str, maximize: bool = False, constraints=(), fixed=None,
             verify: bool = True, seed: int = 0, maxiter: int = 150, popsize: int = 20,
             workers: int | None = None, margin: float | None = None) -> dict:
    """Minimise (or maximise) CTQ ``objective`` on the surrogate over the design space,
    subject to ``constraints`` (``"CTQ<=VALUE"`` strings or ``(ctq, op, value)``) with the
    parameters of ``fixed`` held; then run the full model at the optimum (``verify``) and
    report both.

    Differential evolution on the free parameters (unit cube of the trained space), the
    constraints as a penalty scaled by each CTQ's spread, a final local polish. A model
    with calibrated intervals meets each constraint with its interval's edge (``margin``
    standard deviations inside, default 1.96: the 95 % interval), so that the optimum
    also meets it on the full model; ``margin=0`` constrains the mean.
    """
    from surrogate.metrics import Z95
    margin = Z95 if margin is None else float(margin)
    from scipy.optimize import differential_evolution
    from pipelines.jobs.evaluation import uniform_designs
    lm = _as_loaded(model)
    m = lm.model
    space = m.space_
    C = list(_ctqs())
    if objective not in C:
        raise ValueError(f"objective {objective!r} is not a CTQ; choose from {', '.join(C)}")
    cons = [parse_constraint(c) if isinstance(c, str) else tuple(c) for c in constraints]
    fixed = {k: check_design_value(space, k, v) for k, v in (fixed or {}).items()}
    free = [j for j, n in enumerate(space.names) if n not in fixed]
    if not free:
        raise ValueError("every design parameter is fixed: nothing to optimise")
    k_obj = C.index(objective)
    sign = -1.0 if maximize else 1.0
    # the spread of each CTQ over the space, to scale the objective and the penalty
    sample = m.predict_array(uniform_designs(space, 512, seed)[space.names].to_numpy())
    scale = np.maximum(sample.std(axis=0), 1e-12)
    base_u = space.to_unit(np.array([[fixed.get(n, 0.5 * (d.lo + d.hi))
                                      for n, d in zip(space.names, space.dims)]]))[0]
    counter = {"n": 0}

    def designs_of(Uf: np.ndarray) -> np.ndarray:
        U = np.tile(base_u, (Uf.shape[0], 1))
        U[:, free] = Uf
        X = space.from_unit(U)
        for j, n in enumerate(space.names):
            if n in fixed:
                X[:, j] = fixed[n]
        return X

    robust = bool(cons) and m.supports_std and margin > 0

    def g(Uf):  # (S, n_free) -> (S,)
        if robust:   # each constraint on the edge of the interval, not on the mean
            Y, S = m._predict_calibrated(designs_of(Uf), True)
        else:
            Y, S = m.predict_array(designs_of(Uf)), None
        counter["n"] += len(Y)
        return sign * Y[:, k_obj] / scale[k_obj] + 1e3 * _violation(Y, cons, scale,
                                                                    S, margin)

    def f(u):  # vectorised DE passes (n_free, S); the polish passes (n_free,)
        return float(g(u[None, :])[0]) if u.ndim == 1 else g(u.T)

    res = differential_evolution(f, [(0.0, 1.0)] * len(free), seed=seed,
                                 maxiter=maxiter, popsize=popsize, tol=1e-7, polish=True,
                                 vectorized=True, updating="deferred")
    Xopt = designs_of(np.atleast_2d(res.x))
    design = dict(zip(space.names, (float(v) for v in Xopt[0])))
    Xdf = pd.DataFrame([design], columns=space.names)
    P = m.predict(Xdf, return_std=m.supports_std)
    sur = {c: float(P[c].iloc[0]) for c in C}
    sur_std = {c: float(P[f"{c}_std"].iloc[0]) for c in C} if m.supports_std else None
    out = {"model": lm.label, "version": lm.info.get("version"), "objective": objective,
           "sense": "max" if maximize else "min", "fixed": fixed, "design": design,
           "surrogate": sur, "surrogate_std": sur_std, "evaluations": counter["n"],
           "constraint_margin_sd": margin if robust else 0.0,
           "converged": bool(res.success)}
    out["constraints"] = [{"ctq": c, "op": op, "value": v, "surrogate": sur[c],
                           "satisfied_surrogate": _holds(sur[c], op, v)} for c, op, v in cons]
    if robust:
        for con in out["constraints"]:
            edge = sur_std[con["ctq"]] * margin
            con["interval_edge"] = sur[con["ctq"]] + (edge if con["op"] == "<=" else -edge)
    out["feasible_surrogate"] = all(c["satisfied_surrogate"] for c in out["constraints"])
    if not out["feasible_surrogate"]:
        why = "; ".join(f"{c['ctq']} {c['op']} {c['value']:g} (the best design found gives "
                        f"{c['surrogate']:.4g})"
                        for c in out["constraints"] if not c["satisfied_surrogate"])
        raise ValueError(f"infeasible: no design of the trained space meets the constraints "
                         f"on the surrogate: {why}")
    if verify:
        full = full_model_at(design, lm, workers=workers)
        out["full_model"] = full
        if full.get("status") == "ok":
            out["difference"] = {c: full[c] - sur[c] for c in C}
            for con in out["constraints"]:
                con["full_model"] = full[con["ctq"]]
                con["satisfied_full_model"] = _holds(full[con["ctq"]], con["op"], con["value"])
            out["feasible_full_model"] = all(c["satisfied_full_model"]
                                             for c in out["constraints"])
    return out


def _holds(x: float, op: str, v: float) -> bool:
    return x <= v if op == "<=" else x >= v


def full_model_at(design: dict, model, workers: int | None = None) -> dict:
    """The full model's CTQs at one design of the model's space, on the data set's base
    design and solver settings (from the model's manifest; the nominal design otherwise).
    Returns the record of ``dataset.label.evaluate_design``."""
    from dataset.label import evaluate_design
    from dataset.space import DesignSpace

    from pipelines.jobs.evaluation import base_params
    lm = _as_loaded(model)
    manifest = lm.info.get("manifest")
    if manifest and "space" in manifest:
        changes = DesignSpace.from_manifest(manifest).changes_for(design)
        base, settings = base_params(manifest), manifest.get("solver_settings")
    else:
        import highfid
        changes = lm.model.space_.changes_for(design)
        base, settings = highfid.Params.nominal().to_dict(), None
    rec = evaluate_design(changes, base, settings)
    rec.pop("worker", None)
    return rec


# --- sensitivity ---------------------------------------------------------------------------------
def sensitivity(model, n: int = 512, seed: int = 0, ctqs=None, plot: str | None = None,
                num_resamples: int = 100) -> pd.DataFrame:
    """First-order and total Sobol indices of every design parameter for each CTQ, on the
    surrogate (SALib: Saltelli/Sobol' sampling of ``n * (d + 2)`` designs over the trained
    space, uniform on each parameter's scale). Rows: ctq, parameter, S1, S1_conf, ST,
    ST_conf, sorted by ST within each CTQ. ``plot`` writes a bar chart."""
    from SALib.analyze import sobol as sobol_analyze
    from SALib.sample import sobol as sobol_sample
    lm = _as_loaded(model)
    m = lm.model
    space = m.space_
    C = list(_ctqs())
    ctqs = list(ctqs or C)
    bad = [c for c in ctqs if c not in C]
    if bad:
        raise ValueError(f"{bad} are not CTQs; choose from {', '.join(C)}")
    if n < 8 or n & (n - 1):
        raise ValueError(f"n = {n} must be a power of two >= 8 (Sobol' sequence)")
    problem = {"num_vars": len(space.names), "names": list(space.names),
               "bounds": [[0.0, 1.0]] * len(space.names)}
    U = sobol_sample.sample(problem, n, calc_second_order=False, seed=seed)
    Y = m.predict_array(space.from_unit(U))
    rows = []
    for c in ctqs:
        S = sobol_analyze.analyze(problem, Y[:, C.index(c)], calc_second_order=False,
                                  num_resamples=num_resamples, seed=seed)
        for j, name in enumerate(space.names):
            rows.append({"ctq": c, "parameter": name, "S1": float(S["S1"][j]),
                         "S1_conf": float(S["S1_conf"][j]), "ST": float(S["ST"][j]),
                         "ST_conf": float(S["ST_conf"][j])})
    table = pd.DataFrame(rows).sort_values(["ctq", "ST"], ascending=[True, False])
    table = table.reset_index(drop=True)
    table.attrs.update(model=lm.label, n_designs=int(len(U)))
    if plot:
        sensitivity_plot(table, plot, title=f"Sobol indices on {lm.label}")
    return table


def sensitivity_plot(table: pd.DataFrame, path: str, title: str = "Sobol indices") -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ctqs = list(dict.fromkeys(table.ctq))
    fig, axes = plt.subplots(1, len(ctqs), figsize=(4.6 * len(ctqs), 0.35 * table.parameter
                                                     .nunique() + 1.6), squeeze=False)
    for ax, c in zip(axes[0], ctqs):
        t = table[table.ctq == c].sort_values("ST")
        y = np.arange(len(t))
        ax.barh(y + 0.2, t.ST, 0.4, xerr=t.ST_conf, label="total (ST)")
        ax.barh(y - 0.2, t.S1, 0.4, xerr=t.S1_conf, label="first order (S1)")
        ax.set_yticks(y, t.parameter, fontsize=8)
        ax.set_title(c, fontsize=9)
        ax.set_xlim(left=min(0.0, float(t.S1.min())))
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
