"""What the design explorer computes, without the page: one surrogate and its design space
in friendly units, the CTQs of a design with their intervals, one-at-a-time curves, a
two-parameter map, design files, and full-model checks run in a separate process.

Every surrogate answer goes through ``pipelines.design.queries`` (the same checks and the
same numbers as ``hst query``); every full-model answer through
``queries.full_model_at`` (the data set's base design and solver settings).
"""
from __future__ import annotations

import os
import re
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from highfid.design_file import units_of
from highfid.specs import number_in_range
from highfid.plots import NEUTRAL_LIMIT_PSI
from surrogate.metrics import Z95

from pipelines.design import queries as Q

CURVE_POINTS = 11
"""Points of each one-at-a-time curve (the CTQs of 11 designs per parameter)."""
MAP_POINTS = 17
"""Points per axis of the two-parameter map."""
SPEC_PSI = NEUTRAL_LIMIT_PSI
"""The neutral-pressure spec line [psi] (paper section 1)."""


@dataclass(frozen=True)
class Control:
    """One design parameter as the page shows it: its range and value in ``unit``, the
    unit's factor to the model's unit (value_model = value_shown * factor)."""

    name: str
    unit: str
    factor: float
    lo: float
    hi: float
    nominal: float
    log: bool

    def shown(self, model_value: float) -> float:
        return model_value / self.factor

    def model(self, shown_value: float) -> float:
        return shown_value * self.factor


def friendly_unit(name: str, unit: str, value: float) -> tuple[str, float]:
    """(unit, factor to the model unit) a designer reads ``value`` in: the field's own
    unit when its name carries it (``pump_speed_rpm``) or no other fits, else the first
    unit of ``highfid.design_file.UNIT_CONVERSIONS`` that shows the value between 1 and 1000
    (``viscosity`` in mPa s, ``line_volume`` in cm^3, ``notch_length`` in deg)."""
    own = re.search(r"_(rpm|psi|pct|nm|bar)$", name)
    if own or value == 0.0:
        alts = [(u, f) for u, f in units_of(unit).items() if u != unit]
        if value == 0.0 and unit == "rad" and alts:     # an angle about zero: degrees
            return alts[0]
        return unit, 1.0
    for u, f in units_of(unit).items():
        if u != unit and 1.0 <= abs(value / f) < 1000.0:
            return u, f
    return unit, 1.0


def _tidy(x: float) -> float:
    """``x`` without the last bits of a unit conversion (55.00000000000001 -> 55.0)."""
    return float(f"{x:.12g}")


@dataclass
class Check:
    """A run in the worker process: a full-model check of one design (``predicted``: the
    surrogate's answer there) or a tolerance view (``predicted`` empty)."""

    id: int
    design: dict
    predicted: dict
    started: float
    future: object = None
    result: dict | None = None
    error: str | None = None

    @property
    def status(self) -> str:
        if self.result is not None:
            return "ok" if self.error is None else "failed"
        return "running"


@dataclass
class Session:
    """The explorer's state on the server: the model, its controls, the checks."""

    loaded: Q.Loaded
    controls: list[Control] = field(default_factory=list)
    checks: list[Check] = field(default_factory=list)
    ref: str = "champion"
    tracking_uri: str | None = None
    tolerances: str | None = None
    """A tolerance file (``hst tolerance`` format) for the tolerance view, or None."""
    tolerance_runs: list = field(default_factory=list)
    robust_runs: list = field(default_factory=list)
    _pool: ProcessPoolExecutor | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock)

    @classmethod
    def open(cls, ref: str, tracking_uri: str | None = None,
             tolerances: str | None = None) -> "Session":
        loaded = Q.load(ref, tracking_uri)
        if tolerances is not None:             # a bad file is refused before the page
            from pipelines.design import tolerance_file
            tolerance_file.check_against_space(tolerance_file.read(tolerances),
                                               loaded.model.space_,
                                               Q.nominal_design(loaded.model.space_))
        space = loaded.model.space_
        nominal = Q.nominal_design(space)
        controls = []
        for d in space.dims:
            unit, f = friendly_unit(d.name, d.unit or "", nominal[d.name])
            controls.append(Control(d.name, unit, f, _tidy(d.lo / f), _tidy(d.hi / f),
                                    _tidy(nominal[d.name] / f), d.scale == "log"))
        return cls(loaded, controls, ref=ref, tracking_uri=tracking_uri,
                   tolerances=tolerances)

    # --- the design ------------------------------------------------------------------
    @property
    def space(self):
        return self.loaded.model.space_

    def nominal(self) -> dict[str, float]:
        """The space's nominal design [model units]."""
        return Q.nominal_design(self.space)

    def base_fields(self) -> list[tuple[str, float]]:
        """The fields outside the space, at the base design the model was trained around
        (derived ones included: they follow their source)."""
        names = set(self.space.names)
        return [(k, float(v)) for k, v in Q.model_base(self.loaded).items() if k not in names]

    def checked(self, name: str, shown_value) -> float:
        """A value typed for control ``name`` [its unit], in model units; ValueError with
        the range in the control's unit when it is not a number or outside the box."""
        c = next(c for c in self.controls if c.name == name)
        return c.model(number_in_range(name, shown_value, c.lo, c.hi, c.unit,
                                       slack=1e-9 * max(c.hi - c.lo, abs(c.hi)),
                                       where=" (the model's trained range)"))

    def outside(self, design: dict) -> list[str]:
        """The parameters of ``design`` [model units] outside the trained box."""
        mask = self.space.outside([[design[n] for n in self.space.names]])[0]
        return [n for n, o in zip(self.space.names, mask) if o]

    # --- the surrogate ---------------------------------------------------------------
    def predict(self, design: dict) -> dict:
        """``queries.point`` of the design (the CTQs with their std; extrapolated when
        the design lies outside the box), each CTQ with its 95 % interval and the model
        that answered it."""
        out = self.outside(design)
        res = Q.point(self.loaded, design, extrapolate=bool(out))
        choice = getattr(self.loaded.model, "choice", None) or {}
        for c, r in res["ctqs"].items():
            s = r["std"]
            r["lo"], r["hi"] = ((r["value"] - Z95 * s, r["value"] + Z95 * s)
                                if s is not None else (None, None))
            r["model"] = choice.get(c, self.loaded.model.name)
        res["outside"] = out
        return res

    def curves(self, design: dict, ctq: str,
               points: int = CURVE_POINTS) -> dict[str, tuple]:
        """One-at-a-time curves of ``ctq`` around ``design``: each parameter over its
        range, the others held. ``{name: (x [model unit], value, std or None)}``, arrays
        of ``points``, all from one prediction (numpy rows: the frame and its filtering
        per parameter in pandas took half a move's server time)."""
        names = self.space.names
        base = np.array([design[n] for n in names], float)
        X = np.tile(base, (len(names) * points, 1))
        axes = []
        for j, d in enumerate(self.space.dims):
            xs = (np.geomspace(d.lo, d.hi, points) if d.scale == "log"
                  else np.linspace(d.lo, d.hi, points))
            X[j * points:(j + 1) * points, j] = xs
            axes.append(xs)
        P = self._predict_frame(pd.DataFrame(X, columns=names), ctq)
        y = P[ctq].to_numpy()
        s = P[f"{ctq}_std"].to_numpy() if f"{ctq}_std" in P else None
        return {n: (axes[j], y[j * points:(j + 1) * points],
                    None if s is None else s[j * points:(j + 1) * points])
                for j, n in enumerate(names)}

    def strongest(self, design: dict, ctq: str) -> tuple[str, str]:
        """The two parameters that move ``ctq`` most over their ranges around ``design``
        (the span of its one-at-a-time curve): the map's default axes."""
        span = {n: float(np.ptp(y)) for n, (_, y, _) in self.curves(design, ctq).items()}
        a, b = sorted(span, key=span.get, reverse=True)[:2]
        return a, b

    def grid_map(self, design: dict, px: str, py: str, ctq: str,
                 points: int = MAP_POINTS):
        """(xs, ys, z) of ``ctq`` over parameters ``px`` x ``py`` (the others held at
        ``design``): z an array (len(ys), len(xs))."""
        dims = {d.name: d for d in self.space.dims}
        axes = []
        for n in (px, py):
            d = dims[n]
            axes.append(np.geomspace(d.lo, d.hi, points) if d.scale == "log"
                        else np.linspace(d.lo, d.hi, points))
        xs, ys = axes
        gx, gy = np.meshgrid(xs, ys)
        frame = pd.DataFrame([design] * gx.size)[self.space.names]
        frame[px], frame[py] = gx.ravel(), gy.ravel()
        P = self._predict_frame(frame, ctq)
        return xs, ys, P[ctq].to_numpy().reshape(gx.shape)

    def _predict_frame(self, X: pd.DataFrame, ctq: str | None = None) -> pd.DataFrame:
        """The model's CTQs of ``X`` (only ``ctq``'s when given: the reduced model then
        computes only its group, a third of the work on a neutral pressure)."""
        m = self.loaded.model
        return m.predict(X, return_std=m.supports_std,
                         ctqs=None if ctq is None else [ctq])

    # --- design files ----------------------------------------------------------------
    def params_of(self, design: dict):
        """The whole design (``highfid.Params``): the model's base design with the
        design's parameters and the fields derived from them."""
        import highfid
        fields = highfid.Params.nominal().to_dict()
        base = {k: v for k, v in Q.model_base(self.loaded).items() if k in fields}
        return highfid.Params(**{**base, **self.space.changes_for(design)})

    def design_file(self, design: dict, name: str = "explorer design") -> str:
        """The design as a design file (``hst params write`` format)."""
        from highfid.design_file import dumps
        return dumps(self.params_of(design), name)

    def read_design_file(self, text: str, name: str = "<design file>") -> dict:
        """The design parameters of a design file's text, checked against the model's
        base design (``queries.values_of_design``; ValueError naming what differs)."""
        import highfid
        return Q.values_of_design(self.loaded, highfid.Params.from_toml_text(text, name))

    # --- full-model checks -----------------------------------------------------------
    def _workers(self) -> ProcessPoolExecutor:
        if self._pool is None:
            import multiprocessing as mp
            self._pool = ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"),
                                             initializer=_exit_with_parent,
                                             initargs=(os.getpid(),))
        return self._pool

    def start_tolerance(self, design: dict) -> Check:
        """The tolerance view of ``design`` in the worker process: ``hst tolerance``'s
        study (``pipelines.design.tolerance.study.tolerance_study``, its default units and
        seed, without the full model, report or run) of the session's tolerance file; the
        result holds its ``headline`` and ``ctqs``."""
        if self.tolerances is None:
            raise ValueError("no tolerance file: start `hst explore --tolerances FILE`")
        with self._lock:
            run = Check(len(self.tolerance_runs), dict(design), {}, time.time())
            run.future = self._workers().submit(_tolerance_view, self.ref, self.tracking_uri,
                                                self.tolerances, dict(design))
            self.tolerance_runs.append(run)
        return run

    def start_robust(self, design: dict, target: float) -> Check:
        """"make it robust": ``hst robust --nearest --target``'s search from ``design`` on
        the surrogate, in the worker process (``robust_study.robust_study`` without the
        full-model proof, report or run: ``hst robust --verify K`` proves it); the result
        is the ``RobustResult`` as JSON."""
        from pipelines.jobs.options import share_option
        if self.tolerances is None:
            raise ValueError("no tolerance file: start `hst explore --tolerances FILE`")
        target = share_option("target", target)       # as robust_study checks it
        with self._lock:
            run = Check(len(self.robust_runs), dict(design), {}, time.time())
            run.future = self._workers().submit(_robust_view, self.ref, self.tracking_uri,
                                                self.tolerances, dict(design), target)
            self.robust_runs.append(run)
        return run

    def start_check(self, design: dict) -> Check:
        """Run the full model at ``design`` in a worker process (``queries.full_model_at``);
        the page keeps answering meanwhile."""
        with self._lock:
            chk = Check(len(self.checks), dict(design), self.predict(design), time.time())
            chk.future = self._workers().submit(_full_model, dict(design), self.space,
                                           self.loaded.info.get("manifest"))
            self.checks.append(chk)
        return chk

    def poll(self) -> list[Check]:
        """The checks, finished ones with their result (the tolerance runs too)."""
        for c in self.checks + self.tolerance_runs + self.robust_runs:
            if c.result is None and c.future is not None and c.future.done():
                try:
                    c.result = c.future.result()
                    if c.result.get("status", "ok") != "ok":
                        c.error = c.result.get("error") or "failed"
                except Exception as exc:  # noqa: BLE001 - shown on the page
                    c.result, c.error = {}, f"{type(exc).__name__}: {exc}"
        return self.checks

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)   # a run in flight ends
            # with this process (the worker watches it, _exit_with_parent)


def _exit_with_parent(ppid: int) -> None:
    """The worker ends when the explorer does, however it ends (a killed ``hst explore``
    runs no clean-up; its worker would run on)."""
    def watch():
        while os.getppid() == ppid:
            time.sleep(1.0)
        os._exit(0)
    threading.Thread(target=watch, daemon=True).start()


def _tolerance_view(ref: str, tracking_uri: str | None, path: str, design: dict) -> dict:
    """``hst tolerance``'s answer for ``design`` (in the worker process)."""
    from pipelines.design.tolerance.study import ToleranceOptions, tolerance_study
    a = tolerance_study(ToleranceOptions(path, ref, tracking_uri, values=design, out=None,
                                         tracking=False)).analysis
    return {"headline": a.headline(), "n_units": len(a.X),
            "ctqs": a.summary.replace({np.nan: None}).to_dict("records")}


def _robust_view(ref: str, tracking_uri: str | None, path: str, design: dict,
                 target: float) -> dict:
    """``hst robust --nearest``'s search from ``design`` (in the worker process)."""
    from pipelines.design.robust_study import RobustOptions, robust_study
    r = robust_study(RobustOptions(path, ref, tracking_uri, values=design, nearest=True,
                                   target=target, verify=0, rounds=1, out=None,
                                   tracking=False), refuse_infeasible=False)
    return {"answer": r.to_dict(), "lines": r.lines()}      # no "status": that is a check's


def _full_model(design: dict, space, manifest: dict | None) -> dict:
    """The full-model record at ``design`` (in the worker process): on the manifest's base
    design and solver settings, else on the nominal with ``space``'s derived rules."""
    return Q.full_model_at(design, Q.Loaded(_SpaceOnly(space), {"manifest": manifest}))


@dataclass
class _SpaceOnly:
    """What ``queries.full_model_at`` reads of a model: its space."""

    space_: object
