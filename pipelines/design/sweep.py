"""One-at-a-time sweeps of the full model: the four CTQs over one parameter's range.

The designer's first look at a parameter, and the check of MODEL.md 6 that every CTQ is
a continuous function of each design parameter except at a named physical threshold.
``sweep`` runs ``highfid.evaluate_ctqs`` at evenly spaced values of one ``Params`` field
(every other field at the base design) in worker processes; ``jumps`` flags the steps
between neighbouring points that stand out from their neighbours' steps.
``sweep_study(SweepOptions(...))`` is the whole sweep as ``hst sweep`` runs it: the range,
the points, the CTQs and the jumps, as one ``SweepResult``.
"""
from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from highfid import CTQ_NAMES, Params
from highfid.params import spec

from pipelines.jobs.options import OptionError

JUMP_FACTOR = 3.0
"""A step between neighbouring points is a jump when it exceeds this many times the
larger of its two neighbouring steps (issue 7)."""

JUMP_FLOOR = {"neutral_pressure_fn_psi": 0.05, "neutral_pressure_rn_psi": 0.05}
"""Steps at most this large [CTQ unit] are never jumps (the repeatability of the neutral
pressures, ``hst dataset repeat``); the other CTQs use JUMP_FLOOR_REL of their median."""
JUMP_FLOOR_REL = 1e-3

DEFAULT_SPAN = 0.2
"""Half-width of a sweep around the base value (fraction of it) for a parameter that the
design space does not bound."""


def sweep_range(name: str, base: Params, space=None, lo: float | None = None,
                hi: float | None = None) -> tuple[float, float]:
    """[lo, hi] of a sweep: the given bounds, else the design space's, else the base value
    +-DEFAULT_SPAN, always inside the model's allowed range (a clear error otherwise)."""
    s = spec(name)
    if lo is None or hi is None:
        if space is not None and name in space.names:
            p = space.parameter(name)
            lo, hi = (p.lo if lo is None else lo), (p.hi if hi is None else hi)
        else:
            v = getattr(base, name)
            if v == 0.0:
                raise OptionError(f"{{param}} {name}: its base value is 0 and the design "
                                  f"space does not bound it; give {{lo}} and {{hi}} (allowed "
                                  f"[{s.lo:g}, {s.hi:g}] {s.unit})", "param", "lo", "hi")
            d = abs(v) * DEFAULT_SPAN
            lo = max(v - d, s.lo) if lo is None else lo
            hi = min(v + d, s.hi) if hi is None else hi
    for what, v in (("lo", lo), ("hi", hi)):
        if not (math.isfinite(v) and s.lo <= v <= s.hi):
            raise OptionError(f"{{{what}}} = {v:g} {s.unit} for {name} is out of its allowed "
                              f"range [{s.lo:g}, {s.hi:g}] {s.unit}", what)
    if not lo < hi:
        raise OptionError(f"sweep of {name}: {{lo}} = {lo:g} must be below {{hi}} = {hi:g} "
                          f"{s.unit}", "lo", "hi")
    return float(lo), float(hi)


def _point(args) -> dict:
    """CTQs of one point of a sweep (runs in a worker process)."""
    import highfid
    name, value, base_values, derived = args
    row = {name: value}
    try:
        changes = {name: value}
        for d in derived:                       # keep ordered pairs ordered (space rules)
            if d.source == name:
                changes[d.name] = d.factor * value
        prm = highfid.Params(base_values).replace(**changes)
        r = highfid.evaluate_ctqs(prm, strict=False)
        row.update({k: r[k] for k in CTQ_NAMES})
        row.update({f"{k}_settled": bool(r[f"{k}_settled"]) for k in CTQ_NAMES})
        row["wall_s"] = r["wall_s"]
        row["error"] = ""
    except Exception as exc:  # noqa: BLE001 - a failed point is a result of the sweep
        row.update({k: math.nan for k in CTQ_NAMES})
        row["error"] = f"{type(exc).__name__}: {exc}"
    return row


def sweep(name: str, values, base: Params, derived=(), workers: int | None = None,
          progress=None) -> pd.DataFrame:
    """CTQs of ``base`` with ``name`` at each of ``values`` (and the ``derived`` rules of a
    design space applied), one row per value in order. ``progress(1)`` after each point."""
    values = [float(v) for v in values]
    jobs = [(name, v, base.to_dict(), tuple(derived)) for v in values]
    workers = max(1, min(workers or os.cpu_count() or 1, len(jobs)))
    rows = [None] * len(jobs)
    if workers == 1:
        for i, j in enumerate(jobs):
            rows[i] = _point(j)
            if progress:
                progress(1)
    else:
        with ProcessPoolExecutor(workers) as ex:
            futures = {ex.submit(_point, j): i for i, j in enumerate(jobs)}
            from concurrent.futures import as_completed
            for fut in as_completed(futures):
                rows[futures[fut]] = fut.result()
                if progress:
                    progress(1)
    return pd.DataFrame(rows)


def jumps(frame: pd.DataFrame, name: str) -> list[dict]:
    """Steps between neighbouring points larger than JUMP_FACTOR times the larger of their
    neighbouring steps (and above the CTQ's floor): where a curve is not continuous."""
    out = []
    x = frame[name].to_numpy(float)
    for c in CTQ_NAMES:
        y = frame[c].to_numpy(float)
        step = np.abs(np.diff(y))
        floor = JUMP_FLOOR.get(c, JUMP_FLOOR_REL * float(np.nanmedian(np.abs(y))))
        for i in range(step.size):
            nb = [step[k] for k in (i - 1, i + 1) if 0 <= k < step.size]
            if not nb or not np.isfinite(step[i]):
                continue
            if step[i] > floor and step[i] > JUMP_FACTOR * max(nb):
                out.append(dict(ctq=c, between=(float(x[i]), float(x[i + 1])),
                                step=float(step[i]), neighbour_step=float(max(nb))))
    return out


def plot_sweep(frame: pd.DataFrame, name: str, unit: str, path: str,
               found: list[dict] | None = None, title: str = "") -> None:
    """Four panels, one per CTQ, against the swept parameter; unsettled points hollow,
    flagged jumps shaded."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    labels = {"neutral_pressure_fn_psi": "neutral F-to-N [psi]",
              "neutral_pressure_rn_psi": "neutral R-to-N [psi]",
              "starting_torque_nm": "starting torque [N m]",
              "torque_ripple_pct": "torque ripple [%]"}
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    x = frame[name].to_numpy(float)
    for ax, c in zip(axes.flat, CTQ_NAMES):
        y = frame[c].to_numpy(float)
        ok = frame.get(f"{c}_settled", pd.Series(True, index=frame.index)).fillna(False)
        ok = ok.to_numpy(bool)
        ax.plot(x, y, "-", color="tab:blue", lw=1)
        ax.plot(x[ok], y[ok], "o", color="tab:blue", ms=4)
        if (~ok).any():
            ax.plot(x[~ok], y[~ok], "o", mfc="none", color="tab:red", ms=6,
                    label="not settled")
            ax.legend(loc="best", fontsize=8)
        for j in found or []:
            if j["ctq"] == c:
                ax.axvspan(*j["between"], color="tab:orange", alpha=0.3)
        ax.set_ylabel(labels[c])
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel(f"{name} [{unit}]")
    fig.suptitle(title or f"one-at-a-time sweep of {name} (full model)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


POINTS = (3, 201)
"""The allowed number of points of a sweep."""


@dataclass
class SweepOptions:
    """What a sweep asks (``hst sweep``'s flags, in the library's words).

    Parameters
    ----------
    param : str
        The ``Params`` field swept.
    points : int
        Evenly spaced values (3 to 201).
    lo, hi : float, optional
        The range's ends in the field's unit (default the design space's bounds, else
        the base value +-``DEFAULT_SPAN``).
    space : str, optional
        A design-space TOML whose bounds and derived rules apply (default the shipped one).
    base : highfid.Params, optional
        The design every other field keeps (default the calibrated nominal).
    workers : int, optional
        Worker processes (default one per core).
    """

    param: str
    points: int = 21
    lo: float | None = None
    hi: float | None = None
    space: str | None = None
    base: Params | None = None
    workers: int | None = None

    def check(self) -> None:
        """The options' ranges (the parameter's own range: ``sweep_range``).

        Raises
        ------
        OptionError
        """
        from pipelines.jobs.options import count_in_range
        if not POINTS[0] <= self.points <= POINTS[1]:
            raise OptionError(f"{{points}} = {self.points} is out of range [{POINTS[0]}, "
                              f"{POINTS[1]}]", "points")
        if self.workers is not None:
            count_in_range("workers", self.workers, 1, None, "")


@dataclass
class SweepResult:
    """A sweep's answer: the parameter, its unit and range, one row a point (``sweep``'s
    frame) and the jumps (``jumps``)."""

    param: str
    unit: str
    lo: float
    hi: float
    frame: pd.DataFrame
    jumps: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """The sweep as JSON-ready data (rows as records)."""
        import json
        return {"param": self.param, "unit": self.unit, "lo": self.lo, "hi": self.hi,
                "rows": json.loads(self.frame.to_json(orient="records")),
                "jumps": self.jumps}


def sweep_study(opts: SweepOptions, progress=None) -> SweepResult:
    """Run the sweep ``opts`` asks for.

    Parameters
    ----------
    opts : SweepOptions
    progress : callable, optional
        Called with 1 as each point finishes.

    Returns
    -------
    SweepResult

    Raises
    ------
    OptionError, ValueError
        An option out of range, an unknown parameter or a range outside its allowed one.
    """
    from dataset.space import DesignSpace
    opts.check()
    s = spec(opts.param)
    base = opts.base if opts.base is not None else Params.nominal()
    space = DesignSpace.load(opts.space)
    lo, hi = sweep_range(opts.param, base, space, opts.lo, opts.hi)
    derived = [d for d in space.derived if d.source == opts.param]
    frame = sweep(opts.param, np.linspace(lo, hi, opts.points), base, derived,
                  opts.workers, progress)
    return SweepResult(opts.param, s.unit, lo, hi, frame, jumps(frame, opts.param))
