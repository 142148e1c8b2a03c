"""Calibration of the nominal design to the paper's neutral-pressure tests (table 4).

Which unknowns, and why: the neutral pressure of a free motor on its flywheel is the
loop pressure difference that holds the motor's own friction while it creeps (or
sticks and slips) on the residual flow of a swash plate that its friction kept a hair
off centre (``ctq``): dp ~ 2 pi T_friction(omega_creep) / D. Of the quantities MODEL.md
section 3 leaves to calibration, the motor friction sets that level, and its Stribeck
part (breakaway above Coulomb, fading over the Stribeck speed) sets how it changes with
the creep speed, i.e. with pump speed (table 4: 28.6 psi at 710 rpm, 27.5 psi at 1525
rpm). So three parameters are fitted:

* ``motor_coulomb_torque``   (the sliding level),
* ``motor_breakaway_torque`` (fitted as its excess over the Coulomb torque),
* ``motor_stribeck_speed``   (how fast the breakaway excess fades with creep speed),

with ``scipy.optimize.least_squares`` on the relative errors of the forward-to-neutral
and reverse-to-neutral pressures against the test average at both speeds (four
residuals). Everything else stays at MODEL.md's nominal values. The fitted values and
the residuals go to ``data/calibration.json``, which ``Params.nominal()`` reads. The
CTQs come out of the simulation; the test values only enter the residuals.
"""
from __future__ import annotations

import csv
import datetime as _dt
import json
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from . import ctq
from .params import CALIBRATION_FILE, Params, spec

FITTED = ("motor_coulomb_torque", "motor_breakaway_torque", "motor_stribeck_speed")
SCHEMA = 1


@dataclass(frozen=True)
class TestCase:
    """One row of the paper's table 4 (``shared/data/neutral_pressure_tests.csv``)."""

    case: int
    pump_speed_rpm: float
    load_pressure_psi: float
    test_avg_psi: float
    paper_model_f_to_n_psi: float
    paper_model_r_to_n_psi: float


def find_test_data() -> Path:
    """The table-4 CSV: $HST_SHARED_DATA, else ../shared/data beside the checkout."""
    env = os.environ.get("HST_SHARED_DATA")
    cands = [Path(env)] if env else []
    here = Path(__file__).resolve()
    cands += [p / "shared" / "data" for p in here.parents] + [Path.cwd() / ".." / "shared" / "data"]
    for c in cands:
        f = c / "neutral_pressure_tests.csv"
        if f.is_file():
            return f
    raise FileNotFoundError("neutral_pressure_tests.csv not found: set HST_SHARED_DATA to "
                            "the folder that holds it (shared/data)")


def load_tests(path: Path | None = None) -> list[TestCase]:
    path = Path(path) if path else find_test_data()
    with open(path, newline="") as fh:
        return [TestCase(int(r["case"]), float(r["pump_speed_rpm"]),
                         float(r["load_pressure_psi"]), float(r["test_avg_psi"]),
                         float(r["paper_model_f_to_n_psi"]), float(r["paper_model_r_to_n_psi"]))
                for r in csv.DictReader(fh)]


def neutral_pressures(prm: Params) -> tuple[float, float]:
    """(F-to-N, R-to-N) neutral pressures [psi] of ``prm`` at its operating point.

    A trial point of the fit whose run does not settle still gives its value (flagged on
    stdout) so that the optimiser can move on; the final table is computed strictly.
    """
    out = []
    for d in (1, -1):
        v, ok, _ = ctq.settled_neutral(prm, d, strict=False)
        if not ok:
            print(f"    (not settled: {'F' if d > 0 else 'R'}-to-N at "
                  f"{prm.pump_speed_rpm:g} rpm)", flush=True)
        out.append(v)
    return out[0], out[1]


def strict_neutral_pressures(prm: Params) -> tuple[float, float]:
    return ctq.neutral_pressure_fn_psi(prm), ctq.neutral_pressure_rn_psi(prm)


def _params(base: Params, x) -> Params:
    tc, excess, ws = (float(v) for v in x)
    return base.replace(motor_coulomb_torque=tc, motor_breakaway_torque=tc + excess,
                        motor_stribeck_speed=ws)


X0 = (0.953, 0.573, 0.496)
"""Start of the fit: Coulomb torque, breakaway excess [N m], Stribeck speed [rad/s].

A first fit from (1.2, 0.8, 0.5) reached (0.953, 0.573, 0.496) in 40 evaluations with
every residual under 0.1%; the fit restarts near it so that ``hst calibrate`` takes
minutes, not tens of minutes, and still has to converge on its own."""


def table(prm: Params, tests: list[TestCase]) -> list[dict]:
    """Model against test for every case of table 4."""
    rows = []
    for tc in tests:
        p = prm.replace(pump_speed_rpm=tc.pump_speed_rpm, load_pressure_psi=tc.load_pressure_psi)
        fn, rn = strict_neutral_pressures(p)
        mean = 0.5 * (fn + rn)
        rows.append(dict(case=tc.case, pump_speed_rpm=tc.pump_speed_rpm,
                         test_avg_psi=tc.test_avg_psi, model_f_to_n_psi=fn,
                         model_r_to_n_psi=rn, model_mean_psi=mean,
                         paper_model_f_to_n_psi=tc.paper_model_f_to_n_psi,
                         paper_model_r_to_n_psi=tc.paper_model_r_to_n_psi,
                         error_f_to_n_pct=100 * (fn / tc.test_avg_psi - 1),
                         error_r_to_n_pct=100 * (rn / tc.test_avg_psi - 1),
                         error_mean_pct=100 * (mean / tc.test_avg_psi - 1)))
    return rows


def calibrate(tests: list[TestCase] | None = None, verbose: bool = True) -> dict:
    """Fit ``FITTED`` to table 4; returns the calibration record (see ``write``)."""
    tests = tests or load_tests()
    base = Params.nominal(calibrated=False)
    x0 = np.array(X0)
    lo = np.array([0.2, 0.0, 0.02])
    hi = np.array([5.0, 5.0, 5.0])
    evals = []

    def residuals(x):
        prm = _params(base, x)
        r = []
        for tc in tests:
            p = prm.replace(pump_speed_rpm=tc.pump_speed_rpm,
                            load_pressure_psi=tc.load_pressure_psi)
            fn, rn = neutral_pressures(p)
            r += [fn / tc.test_avg_psi - 1.0, rn / tc.test_avg_psi - 1.0]
        evals.append((x.copy(), r))
        if verbose:
            print(f"  T_c = {x[0]:.4f} N m, T_s - T_c = {x[1]:.4f} N m, w_s = {x[2]:.4f} "
                  "rad/s -> errors "
                  + ", ".join(f"{100 * v:+.2f}%" for v in r), flush=True)
        return np.array(r)

    # the CTQs move in steps of ~0.05% with the friction (stick-slip windows), so the fit
    # stops at a 1% change of the parameters (half its finite-difference step)
    sol = least_squares(residuals, x0, bounds=(lo, hi), diff_step=0.02, xtol=1e-2,
                        ftol=1e-4, max_nfev=30)
    fitted = _params(base, sol.x)
    rows = table(fitted, tests)
    return dict(
        schema=SCHEMA,
        created=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        method="scipy.optimize.least_squares (trf, 2-point jacobian, diff_step 0.02, xtol 0.01) on "
               "the relative errors of F-to-N and R-to-N against the test average",
        fitted={n: dict(value=float(getattr(fitted, n)), unit=spec(n).unit,
                        initial=float(getattr(base, n))) for n in FITTED},
        cost=float(sol.cost), evaluations=len(evals), success=bool(sol.success),
        residuals_pct=[float(100 * v) for v in sol.fun],
        table=rows)


def write(record: dict, path: Path | None = None) -> Path:
    """Write the record to the package's ``data/calibration.json`` (or ``path``)."""
    path = Path(path) if path else Path(str(resources.files("highfid").joinpath(
        "data", CALIBRATION_FILE)))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=2) + "\n")
    os.replace(tmp, path)
    return path


def format_table(rows: list[dict]) -> str:
    head = (f"{'case':>4} {'rpm':>6} {'test':>6} {'our F-N':>8} {'our R-N':>8} "
            f"{'paper F-N':>9} {'paper R-N':>9} {'err F-N':>8} {'err R-N':>8} {'err mean':>8}")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['case']:>4} {r['pump_speed_rpm']:>6.0f} {r['test_avg_psi']:>6.1f} "
                     f"{r['model_f_to_n_psi']:>8.2f} {r['model_r_to_n_psi']:>8.2f} "
                     f"{r['paper_model_f_to_n_psi']:>9.1f} {r['paper_model_r_to_n_psi']:>9.1f} "
                     f"{r['error_f_to_n_pct']:>+7.2f}% {r['error_r_to_n_pct']:>+7.2f}% "
                     f"{r['error_mean_pct']:>+7.2f}%")
    return "\n".join(lines)
