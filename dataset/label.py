"""Labelling one design on a Dask worker: ``evaluate_design`` runs the CTQ scenarios of
``highfid`` on a base design with changes and returns a record (``ok`` with the CTQs and
wall time, or ``failed`` with the error), never raising for a bad design.
"""
from __future__ import annotations

import math
import os
import time

from highfid import CTQ_NAMES

FAULT_HANG_ENV = "HST_FAULT_HANG_ABOVE_RPM"
"""Fault injection for the tests: in a process with this variable set, a design whose
pump speed exceeds its value hangs (sleeps) instead of running, as a stuck simulation
would."""


def evaluate_design(changes: dict, base: dict, settings: dict | None = None) -> dict:
    """CTQs of one design: ``base`` Params values with ``changes`` applied.

    Any error of the model or of the design (``SimulationError``, ``NotSettledError``,
    an invalid combination of values, a non-finite CTQ) is returned as a failed record
    with the message; only a broken environment (``highfid`` not importable) raises.
    """
    import highfid as hf  # outside the try: a missing package is not a design failure

    hang = os.environ.get(FAULT_HANG_ENV)
    if hang and float(changes.get("pump_speed_rpm", base.get("pump_speed_rpm", 0.0))) \
            > float(hang):
        time.sleep(86400.0)
    t0 = time.perf_counter()
    try:
        prm = hf.Params(base).replace(**changes)
        solver = hf.SolverSettings.from_dict(settings) if settings else None
        r = hf.evaluate_ctqs(prm, solver)
        ctqs = {k: float(r[k]) for k in CTQ_NAMES}
        bad = [k for k, v in ctqs.items() if not math.isfinite(v)]
        if bad:
            raise hf.SimulationError(f"non-finite CTQ(s): {', '.join(bad)}")
        rec = {"status": "ok", "error": "", **ctqs, "wall_s": float(r["wall_s"])}
    except Exception as exc:  # noqa: BLE001 - a failed design is data, never fatal
        rec = failed_record(f"{type(exc).__name__}: {exc}", time.perf_counter() - t0)
    rec["worker"] = worker_address()
    return rec


WARM_UP_S = 2e-3
"""Simulated time [s] of the warm-up run (enough to call every compiled kernel once)."""


def warm_up() -> float:
    """Load (or, with a cold cache, compile) the model's compiled kernels in this process:
    a ``WARM_UP_S`` run of the start scenario. Run on every worker before the designs, so
    that compilation never counts against a design's timeout. Returns its wall time [s]."""
    import dataclasses

    import highfid as hf
    from highfid import scenarios
    t0 = time.perf_counter()
    prm = hf.Params.nominal()
    hf.simulate(prm, dataclasses.replace(scenarios.start_from_rest(prm), t_end=WARM_UP_S))
    return time.perf_counter() - t0


def warm_up_design(base: dict, settings: dict | None = None) -> float:
    """Label the base design ``base`` here, after ``warm_up``; returns the labelling's wall
    time [s]: what a design takes on this worker now, the reference of the default design
    timeout (``cluster.DesignTimeout``). A base design the model cannot label still
    gives the time it ran until it failed."""
    import highfid as hf
    warm_up()
    t0 = time.perf_counter()
    try:
        hf.evaluate_ctqs(hf.Params(base), hf.SolverSettings(**settings) if settings else None)
    except Exception:  # noqa: BLE001 - the time is the measurement; the design is no batch's
        pass
    return time.perf_counter() - t0


def worker_address() -> str | None:
    """Address of the Dask worker running this call (None outside a worker)."""
    try:
        from distributed import get_worker   # on a worker only: distributed is heavy
        return get_worker().address
    except (ImportError, ValueError):
        return None


def failed_record(message: str, wall_s: float = 0.0) -> dict:
    return {"status": "failed", "error": message or "unknown error",
            **{k: None for k in CTQ_NAMES}, "wall_s": float(wall_s)}
