"""Calibration of the nominal design to the paper's neutral-pressure tests (table 4).

Which unknowns, and why. At neutral the swash settles where its centring spring and the
mean swivel moment balance (``swash_control``); the residual displacement of that angle
turns the free motor at a creep speed, and the loop holds what the motor friction needs
there, dp = 2 pi T_f(omega_creep) / D_m (MODEL.md 4). Of the quantities MODEL.md section
3 leaves to calibration, two set that pressure:

* ``servo_null_offset``    (the mechanical null of the centring spring): the residual
  angle, hence the creep speed and how it grows with pump speed, i.e. where each speed of
  table 4 sits on the Stribeck curve (28.6 psi at 710 rpm falling to 27.5 at 1525);
* ``motor_coulomb_torque`` (the friction level), with the breakaway torque at the fixed
  ratio BREAKAWAY_RATIO and the Stribeck speed at its MODEL.md nominal.

Two unknowns for the two speeds of table 4: F-to-N and R-to-N settle in the same
equilibrium (they differ by a few hundredths of a psi), so the four residuals hold two
numbers, and a third unknown would be a fit without information. The fit is
``scipy.optimize.least_squares`` on the relative errors of F-to-N and R-to-N against the
test average at both speeds. Then it is validated (``cross_validate``): the level alone
is calibrated on one speed, with the null offset at its prior (the ``Params`` nominal),
and the other speed is predicted. The fitted values, the residuals and the validation go
to ``data/calibration.json``, which ``Params.nominal()`` reads. The CTQs come out of the
simulation; the test values only enter the residuals.
"""
import csv
import datetime as _dt
import io
import json
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from . import ctq, published
from .params import CALIBRATION_FILE, Params, spec

FITTED = ("servo_null_offset", "motor_coulomb_torque")
LEVEL = ("motor_coulomb_torque",)
"""The unknown a single test case can determine (cross-validation)."""
BREAKAWAY_RATIO = spec("motor_breakaway_torque").nominal / spec("motor_coulomb_torque").nominal
"""Breakaway over Coulomb torque of the motor (MODEL.md nominal values, 2.5 / 1.5)."""
SCALE = {"servo_null_offset": 1e-6, "motor_coulomb_torque": 1.0}
"""Unit of each unknown as the optimiser sees it (um, N m)."""
BOUNDS = {"servo_null_offset": (2e-6, 4e-4), "motor_coulomb_torque": (0.2, 5.0)}
X0 = {"servo_null_offset": 85e-6, "motor_coulomb_torque": 0.93}
"""Start of the fit, near an earlier solution so that ``hst calibrate`` takes a minute; it
still has to converge on its own."""
SCHEMA = 2


@dataclass(frozen=True)
class TestCase:
    """One row of the paper's table 4 (``data/neutral_pressure_tests.csv``).

    Attributes
    ----------
    case : int
        The case number of table 4.
    pump_speed_rpm : float
        Pump speed [rpm].
    load_pressure_psi : float
        Load pressure before the destroke [psi].
    test_avg_psi : float
        The test's average neutral pressure [psi].
    paper_model_f_to_n_psi, paper_model_r_to_n_psi : float
        The paper's model, forward- and reverse-to-neutral [psi].
    """

    case: int
    pump_speed_rpm: float
    load_pressure_psi: float
    test_avg_psi: float
    paper_model_f_to_n_psi: float
    paper_model_r_to_n_psi: float


TEST_COLUMNS = ("case", "pump_speed_rpm", "load_pressure_psi", "test_avg_psi",
                "paper_model_f_to_n_psi", "paper_model_r_to_n_psi")
"""Columns of the paper's neutral-pressure tests (``data/neutral_pressure_tests.csv``)."""


def load_tests(path: Path | None = None) -> list[TestCase]:
    """The test cases of ``path`` (default: the paper's table 4 as the package ships it,
    ``data/neutral_pressure_tests.csv``); ``#`` lines before the header are its source
    and are skipped. ValueError naming the file for a file that cannot be read as text,
    missing columns, non-numbers or no rows.

    Parameters
    ----------
    path : str or Path, optional
        A CSV of the packaged table's columns (TEST_COLUMNS).

    Returns
    -------
    list of TestCase
        The cases.

    Raises
    ------
    ValueError
        The file cannot be read, lacks columns, holds a non-number or no rows.
    """
    if path is None:
        name = f"highfid/data/{published.NEUTRAL_PRESSURE_TESTS}"
        text = published.read_text(published.NEUTRAL_PRESSURE_TESTS)
    else:
        name = path = Path(path)
        if path.is_dir():
            raise ValueError(f"{path} is a directory, not a CSV of neutral-pressure tests")
        try:
            text = path.read_text()
        except FileNotFoundError:
            raise ValueError(f"{path}: no such file (a CSV of neutral-pressure tests, "
                             f"columns {list(TEST_COLUMNS)})") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"{path}: cannot be read as a CSV of neutral-pressure tests "
                             f"({exc.__class__.__name__})") from None
    body = published.strip_comments(text)[1]
    return _parse_tests(name, body, first_line=text.count("\n") - body.count("\n") + 2)


def _parse_tests(path, text: str, first_line: int = 2) -> list[TestCase]:
    """The ``TestCase`` rows of CSV ``text`` (``path`` names it in errors; its first data
    row is line ``first_line`` of the file)."""
    reader = csv.DictReader(io.StringIO(text))
    missing = [c for c in TEST_COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise ValueError(f"{path}: not a table of neutral-pressure tests (missing "
                         f"columns {missing}; expected {list(TEST_COLUMNS)})")
    out = []
    for line, r in enumerate(reader, start=first_line):
        try:
            out.append(TestCase(int(r["case"]), *(float(r[c]) for c in TEST_COLUMNS[1:])))
        except (TypeError, ValueError):
            raise ValueError(f"{path}, line {line}: a value is not a number: "
                             f"{dict(r)}") from None
    if not out:
        raise ValueError(f"{path}: no test cases")
    return out


def neutral_pressures(prm: Params) -> tuple[float, float]:
    """(F-to-N, R-to-N) neutral pressures [psi] of ``prm`` at its operating point.

    A trial point of the fit whose run does not settle still gives its value (flagged on
    stdout) so that the optimiser can move on; the final table is computed strictly.

    Parameters
    ----------
    prm : Params
        The design at a test's operating point.

    Returns
    -------
    tuple of float
        (F-to-N, R-to-N) [psi].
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
    """(F-to-N, R-to-N) neutral pressures [psi] of ``prm``, settled or an error.

    Parameters
    ----------
    prm : Params
        The design at a test's operating point.

    Returns
    -------
    tuple of float
        (F-to-N, R-to-N) [psi].

    Raises
    ------
    NotSettledError
        A neutral window never settled.
    """
    return ctq.neutral_pressure_fn_psi(prm), ctq.neutral_pressure_rn_psi(prm)


def with_values(base: Params, values: dict) -> Params:
    """``base`` with calibration ``values``; the breakaway torque follows the Coulomb
    torque at BREAKAWAY_RATIO.

    Parameters
    ----------
    base : Params
        The design.
    values : dict
        FITTED values by name (their SI units).

    Returns
    -------
    Params
        The design with them.
    """
    changes = dict(values)
    if "motor_coulomb_torque" in changes:
        changes["motor_breakaway_torque"] = BREAKAWAY_RATIO * changes["motor_coulomb_torque"]
    return base.replace(**changes)


def at_case(prm: Params, tc: "TestCase") -> Params:
    """``prm`` at the operating point of test case ``tc`` (pump speed, load pressure).

    Parameters
    ----------
    prm : Params
        The design.
    tc : TestCase
        The case.

    Returns
    -------
    Params
        The design at the case's pump speed [rpm] and load pressure [psi].
    """
    return prm.replace(pump_speed_rpm=tc.pump_speed_rpm, load_pressure_psi=tc.load_pressure_psi)


def table(prm: Params, tests: list[TestCase]) -> list[dict]:
    """Model against test for every case of table 4.

    Parameters
    ----------
    prm : Params
        The design.
    tests : list of TestCase
        The cases.

    Returns
    -------
    list of dict
        One row per case: the case, its speed [rpm], the test's and the paper's neutral
        pressures [psi], ours (``model_f_to_n_psi``, ``model_r_to_n_psi`` [psi]) and the
        errors [%].
    """
    rows = []
    for tc in tests:
        fn, rn = strict_neutral_pressures(at_case(prm, tc))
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


def fit(tests: list[TestCase], unknowns=FITTED, base: Params | None = None,
        verbose: bool = True):
    """Least-squares fit of ``unknowns`` to ``tests``; returns (values, solution, evals).

    Parameters
    ----------
    tests : list of TestCase
        The cases.
    unknowns : sequence of str
        The fields fitted (of FITTED).
    base : Params, optional
        The design (default the uncalibrated nominal).
    verbose : bool
        Print each evaluation.

    Returns
    -------
    values : dict
        The fitted values by name (SI).
    solution : scipy.optimize.OptimizeResult
        The least-squares solution.
    evals : list
        The evaluations.
    """
    base = base or Params.nominal(calibrated=False)
    names = tuple(unknowns)
    sc = np.array([SCALE[n] for n in names])
    x0 = np.array([X0[n] for n in names]) / sc
    lo = np.array([BOUNDS[n][0] for n in names]) / sc
    hi = np.array([BOUNDS[n][1] for n in names]) / sc
    evals = []

    def residuals(x):
        values = dict(zip(names, (float(v) for v in x * sc)))
        prm = with_values(base, values)
        r = []
        for tc in tests:
            fn, rn = neutral_pressures(at_case(prm, tc))
            r += [fn / tc.test_avg_psi - 1.0, rn / tc.test_avg_psi - 1.0]
        evals.append((values, r))
        if verbose:
            shown = ", ".join(f"{n} = {v / SCALE[n]:.4f}" for n, v in values.items())
            print(f"  {shown} -> errors " + ", ".join(f"{100 * v:+.2f}%" for v in r),
                  flush=True)
        return np.array(r)

    # the window of whole motor pitches moves the CTQ by a few hundredths of a psi as a
    # parameter changes, so the finite-difference step is a percent of each unknown
    sol = least_squares(residuals, x0, bounds=(lo, hi), diff_step=0.01, xtol=1e-3,
                        ftol=1e-5, max_nfev=40)
    return dict(zip(names, (float(v) for v in sol.x * sc))), sol, evals


def cross_validate(tests: list[TestCase], verbose: bool = False,
                   base: Params | None = None) -> list[dict]:
    """Calibrate the level (LEVEL) on each case alone, the null offset at its prior, and
    predict every other case: model mean of F-to-N and R-to-N against the test average
    (on ``base``, default the uncalibrated nominal).

    Parameters
    ----------
    tests : list of TestCase
        The cases.
    verbose : bool
        Print each evaluation.
    base : Params, optional
        The design.

    Returns
    -------
    list of dict
        One row per pair of cases: the speeds [rpm], the fitted level, the test's average
        and the model's mean [psi], the error [%].
    """
    base = base or Params.nominal(calibrated=False)
    rows = []
    for tc in tests:
        values, _, _ = fit([tc], LEVEL, base, verbose=verbose)
        prm = with_values(base, values)
        for other in tests:
            if other is tc:
                continue
            fn, rn = strict_neutral_pressures(at_case(prm, other))
            mean = 0.5 * (fn + rn)
            rows.append(dict(calibrated_on_rpm=tc.pump_speed_rpm,
                             predicted_rpm=other.pump_speed_rpm,
                             fitted={n: v for n, v in values.items()},
                             test_avg_psi=other.test_avg_psi, model_mean_psi=mean,
                             error_mean_pct=100 * (mean / other.test_avg_psi - 1)))
    return rows


def calibrate(tests: list[TestCase] | None = None, verbose: bool = True,
              validate: bool = True, base: Params | None = None) -> dict:
    """Fit ``FITTED`` to table 4 (and cross-validate) on ``base`` (default the
    uncalibrated nominal; a designer's own unit with ``hst calibrate --design``); returns
    the calibration record.

    Parameters
    ----------
    tests : list of TestCase, optional
        The cases (default the paper's table 4).
    verbose : bool
        Print each evaluation.
    validate : bool
        Also cross-validate.
    base : Params, optional
        The design (default the uncalibrated nominal).

    Returns
    -------
    dict
        The record: ``fitted`` (value, unit, start of each field), the fit's cost and
        residuals [%], ``table`` and ``cross_validation``.
    """
    tests = tests or load_tests()
    base = base or Params.nominal(calibrated=False)
    values, sol, evals = fit(tests, FITTED, base, verbose)
    fitted = with_values(base, values)
    rows = table(fitted, tests)
    record_fitted = {n: dict(value=float(getattr(fitted, n)), unit=spec(n).unit,
                             initial=float(getattr(base, n))) for n in FITTED}
    record_fitted["motor_breakaway_torque"] = dict(
        value=float(fitted.motor_breakaway_torque), unit=spec("motor_breakaway_torque").unit,
        initial=float(base.motor_breakaway_torque),
        derived=f"{BREAKAWAY_RATIO:.6g} x motor_coulomb_torque")
    return dict(
        schema=SCHEMA,
        created=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        method="scipy.optimize.least_squares (trf, 2-point jacobian, diff_step 0.01) on the "
               "relative errors of F-to-N and R-to-N against the test average",
        fitted=record_fitted,
        cost=float(sol.cost), evaluations=len(evals), success=bool(sol.success),
        residuals_pct=[float(100 * v) for v in sol.fun],
        table=rows,
        cross_validation=cross_validate(tests, base=base) if validate else [])


def check(tests: list[TestCase], base: Params | None = None) -> dict:
    """Table 4 and the cross-validation of a design as it is, nothing fitted (``hst
    calibrate --check``).

    Parameters
    ----------
    tests : list of TestCase
        The neutral-pressure tests (``load_tests``).
    base : Params, optional
        The design; default the calibrated nominal for the table and the uncalibrated
        nominal for the cross-validation (which fits the level on each case).

    Returns
    -------
    dict
        ``table`` (``table``) and ``cross_validation`` (``cross_validate``) rows.
    """
    return dict(table=table(base or Params.nominal(), tests),
                cross_validation=cross_validate(tests, base=base))


def write(record: dict, path: Path | None = None) -> Path:
    """Write the record to the package's ``data/calibration.json`` (or ``path``).

    Parameters
    ----------
    record : dict
        The calibration record.
    path : str or Path, optional
        Where (default the package's ``data/calibration.json``).

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path) if path else Path(str(resources.files("highfid").joinpath(
        "data", CALIBRATION_FILE)))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=2) + "\n")
    os.replace(tmp, path)
    return path


def format_table4(rows: list[dict]) -> str:
    """Table 4 rows (``table``) as aligned text.

    Parameters
    ----------
    rows : list of dict
        The rows.

    Returns
    -------
    str
        The table.
    """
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


def format_cross_validation(rows: list[dict]) -> str:
    """Cross-validation rows (``cross_validate``) as aligned text.

    Parameters
    ----------
    rows : list of dict
        The rows.

    Returns
    -------
    str
        The table.
    """
    head = (f"{'calibrated on':>13} {'predicted':>9} {'fitted':>28} {'test':>6} "
            f"{'model':>7} {'error':>7}")
    lines = ["cross-validation: the level fitted on one speed (null offset at its prior), "
             "the other speed predicted", head, "-" * len(head)]
    for r in rows:
        fitted = ", ".join(f"{n.replace('motor_', '')} {v:.4f}" for n, v in r["fitted"].items())
        lines.append(f"{r['calibrated_on_rpm']:>9.0f} rpm {r['predicted_rpm']:>5.0f} rpm "
                     f"{fitted:>28} {r['test_avg_psi']:>6.1f} {r['model_mean_psi']:>7.2f} "
                     f"{r['error_mean_pct']:>+6.2f}%")
    return "\n".join(lines)
