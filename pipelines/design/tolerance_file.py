"""Tolerance files: how built units vary around a design, and the spec limits they must meet.

TOML, read and checked like design files (``highfid.design_file``: the field's units, its
allowed range, the file and line of every fault). One table per ``Params`` field that
varies from unit to unit, centred on the design's value::

    [servo_null_offset]                 # a Params field
    distribution = "normal"             # normal | uniform | truncnormal
    sd_um = 7.0                         # spread: sd (normal, truncnormal) or plusminus
                                        # (uniform), in the field's unit, with a unit
                                        # suffix, as { value, unit }, or _pct of the value
    [viscosity]
    distribution = "truncnormal"
    sd_pct = 8.0
    lo = 0.020                          # truncnormal only: absolute bounds
    hi = 0.032

    [[correlation]]                     # optional: a Gaussian copula between two fields
    fields = ["motor_coulomb_torque", "pump_piston_clearance"]
    rho = 0.3

    [spec]                              # spec limits per CTQ (max and/or min)
    neutral_pressure_fn_psi = { max = 30.0 }

    [tolerances]                        # optional metadata: name, notes
    name = "production"

``check_against_space`` checks a file against a model's design space and a design (every
field a design parameter, the units inside the trained range): every check of a tolerance
file is here.
"""
from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from highfid import specs as hp
from highfid.design_file import _Lines, _suffix_units, read_text, units_of

KINDS = ("normal", "uniform", "truncnormal")
SPREADS = {"normal": "sd", "truncnormal": "sd", "uniform": "plusminus"}
"""The spread key each distribution takes."""
META = "tolerances"
SPEC = "spec"
CORRELATION = "correlation"
_QTY = re.compile(r"^(?P<key>sd|plusminus|lo|hi)(?:_(?P<unit>[A-Za-z0-9]+))?$")


class ToleranceFileError(ValueError):
    """A bad tolerance file: the message names the file, the line and the field."""


def _fail(path, line, msg) -> ToleranceFileError:
    at = f", line {line}" if line else ""
    return ToleranceFileError(f"tolerance file {path}{at}: {msg}")


@dataclass(frozen=True)
class Tolerance:
    """How one field varies from unit to unit around the design's value ``x0``:
    ``kind`` normal (sd), uniform (x0 +- plusminus) or truncnormal (sd, cut at lo / hi);
    a spread given in percent is kept relative (``relative``) and scaled by x0."""

    field: str
    kind: str
    spread: float
    relative: bool = False
    lo: float | None = None
    hi: float | None = None
    line: int | None = None

    def width(self, x0: float) -> float:
        """The sd or plusminus in the field's unit at design value ``x0``."""
        return self.spread * abs(x0) / 100.0 if self.relative else self.spread

    def scaled(self, factor: float) -> "Tolerance":
        """The same tolerance with its spread times ``factor`` (tolerance allocation)."""
        return Tolerance(self.field, self.kind, self.spread * factor, self.relative,
                         self.lo, self.hi, self.line)

    def frozen(self, x0: float):
        """The scipy.stats distribution of the field's value in built units."""
        from scipy import stats
        w = self.width(x0)
        if self.kind == "normal":
            return stats.norm(loc=x0, scale=w)
        if self.kind == "uniform":
            return stats.uniform(loc=x0 - w, scale=2.0 * w)
        return stats.truncnorm((self.lo - x0) / w, (self.hi - x0) / w, loc=x0, scale=w)

    def ppf(self, x0: float, u: np.ndarray) -> np.ndarray:
        """The field's value at probabilities ``u`` (the inverse CDF of ``frozen``, in
        closed form: ndtri for the normal laws, the truncated one by its CDF's range)."""
        from scipy.special import ndtr, ndtri
        w = self.width(x0)
        if self.kind == "normal":
            return x0 + w * ndtri(u)
        if self.kind == "uniform":
            return x0 + w * (2.0 * u - 1.0)
        a, b = ndtr((self.lo - x0) / w), ndtr((self.hi - x0) / w)
        return np.clip(x0 + w * ndtri(a + u * (b - a)), self.lo, self.hi)

    def sd(self, x0: float) -> float:
        """The standard deviation of the field's value (uniform: plusminus / sqrt 3)."""
        return float(self.frozen(x0).std())

    def describe(self, x0: float) -> str:
        s = hp.spec(self.field)
        w = self.width(x0)
        pct = f" ({self.spread:.3g} %)" if self.relative else ""
        if self.kind == "uniform":
            return f"uniform +- {w:.4g} {s.unit}{pct}"
        if self.kind == "normal":
            return f"normal, sd {w:.4g} {s.unit}{pct}"
        return f"truncated normal, sd {w:.4g} {s.unit}{pct}, in [{self.lo:.4g}, {self.hi:.4g}]"


@dataclass
class ToleranceFile:
    """A parsed tolerance file."""

    tolerances: list[Tolerance]
    correlation: dict[tuple[str, str], float] = field(default_factory=dict)
    specs: dict[str, dict[str, float]] = field(default_factory=dict)
    """CTQ -> {"max": ..., "min": ...} (either or both)."""
    meta: dict = field(default_factory=dict)
    path: str = "<text>"
    lines: dict = field(default_factory=dict)

    @property
    def fields(self) -> list[str]:
        return [t.field for t in self.tolerances]

    def tolerance(self, name: str) -> Tolerance:
        for t in self.tolerances:
            if t.field == name:
                return t
        raise ValueError(f"{name!r} has no tolerance in {self.path} (it has "
                         f"{', '.join(self.fields)})")

    def with_tolerance(self, tol: Tolerance) -> "ToleranceFile":
        return ToleranceFile([tol if t.field == tol.field else t for t in self.tolerances],
                             dict(self.correlation), dict(self.specs), dict(self.meta),
                             self.path, dict(self.lines))

    def correlation_matrix(self) -> np.ndarray:
        """The copula's correlation matrix in ``fields`` order."""
        f = self.fields
        R = np.eye(len(f))
        for (a, b), rho in self.correlation.items():
            i, j = f.index(a), f.index(b)
            R[i, j] = R[j, i] = rho
        return R


def _quantity(fname: str, key: str, value, path, line) -> tuple[str, float, bool]:
    """(key without unit, value in the field's unit, relative) of a spread or bound key."""
    s = hp.spec(fname)
    if key.endswith("_pct") and key[:-4] in ("sd", "plusminus"):
        factor, rel, base = 1.0, True, key[:-4]
    else:
        m = _QTY.match(key)
        if not m:
            raise _fail(path, line, f"[{fname}] {key}: not a key of a tolerance (distribution, "
                        "sd, plusminus, lo, hi, with a unit suffix or _pct)")
        base, rel = m.group("key"), False
        if m.group("unit"):
            suffixes = _suffix_units(s.unit)
            if m.group("unit") not in suffixes:
                raise _fail(path, line, f"[{fname}] {key}: unit {m.group('unit')!r} is not a "
                            f"unit of {fname} (its unit is {s.unit}; allowed suffixes: "
                            f"{', '.join(suffixes)})")
            if isinstance(value, dict):
                raise _fail(path, line, f"[{fname}] {key}: a unit suffix and a table value; "
                            "give one")
            factor = suffixes[m.group("unit")]
        elif isinstance(value, dict):
            if set(value) != {"value", "unit"}:
                raise _fail(path, line, f"[{fname}] {key} = {value!r}: a table value needs "
                            "exactly 'value' and 'unit'")
            allowed = units_of(s.unit)
            if value["unit"] not in allowed:
                raise _fail(path, line, f"[{fname}] {key}: unit {value['unit']!r} is not a unit "
                            f"of {fname} (its unit is {s.unit}; allowed: {', '.join(allowed)})")
            factor, value = allowed[value["unit"]], value["value"]
        else:
            factor = 1.0
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(float(value)):
        raise _fail(path, line, f"[{fname}] {key} = {value!r} is not a finite number")
    return base, float(value) * factor, rel


def _parse_tolerance(fname: str, table, path, lines) -> Tolerance:
    line = lines.line("", fname)
    if fname not in hp.NAMES:
        import difflib
        close = difflib.get_close_matches(fname, hp.NAMES, n=3, cutoff=0.6)
        hint = f"; did you mean {', '.join(close)}?" if close else \
            " (hst params show lists the fields)"
        raise _fail(path, line, f"unknown field [{fname}]{hint}")
    if not isinstance(table, dict):
        raise _fail(path, line, f"{fname} = {table!r}: a tolerance is a table [{fname}] with "
                    "distribution and its spread")
    kind = table.get("distribution")
    if kind not in KINDS:
        raise _fail(path, lines.line(fname, "distribution") or line,
                    f"[{fname}] distribution = {kind!r}: choose one of {', '.join(KINDS)}")
    got: dict[str, tuple[float, bool, int | None]] = {}
    for key, value in table.items():
        if key == "distribution":
            continue
        kline = lines.line(fname, key) or line
        base, v, rel = _quantity(fname, key, value, path, kline)
        if base in got:
            raise _fail(path, kline, f"[{fname}] {base} is given twice")
        got[base] = (v, rel, kline)
    spread = SPREADS[kind]
    wrong = [k for k in got if k in SPREADS.values() and k != spread]
    if wrong:
        raise _fail(path, got[wrong[0]][2], f"[{fname}] a {kind} distribution takes {spread}, "
                    f"not {wrong[0]}")
    if spread not in got:
        raise _fail(path, line, f"[{fname}] a {kind} distribution needs {spread} (e.g. "
                    f"{spread} = ..., {spread}_pct = ...)")
    w, rel, wline = got[spread]
    if not w > 0:
        raise _fail(path, wline, f"[{fname}] {spread} = {w:g} must be positive")
    bounds = {k: got[k] for k in ("lo", "hi") if k in got}
    if kind != "truncnormal" and bounds:
        k = next(iter(bounds))
        raise _fail(path, bounds[k][2], f"[{fname}] {k}: only a truncnormal distribution has "
                    "bounds")
    s = hp.spec(fname)
    if kind == "truncnormal":
        for k in ("lo", "hi"):
            if k not in bounds:
                raise _fail(path, line, f"[{fname}] a truncnormal distribution needs lo and hi")
            v, _, bl = bounds[k]
            if not s.lo <= v <= s.hi:
                raise _fail(path, bl, f"[{fname}] {k} = {v:g} is out of the field's range "
                            f"[{s.lo:g}, {s.hi:g}] {s.unit}")
        if not bounds["lo"][0] < bounds["hi"][0]:
            raise _fail(path, bounds["lo"][2], f"[{fname}] lo = {bounds['lo'][0]:g} must be "
                        f"below hi = {bounds['hi'][0]:g}")
    return Tolerance(fname, kind, w, rel, bounds.get("lo", (None,))[0],
                     bounds.get("hi", (None,))[0], line)


def _parse_spec(table, path, lines) -> dict[str, dict[str, float]]:
    from surrogate.data import CTQS
    line = lines.line("", SPEC)
    if not isinstance(table, dict):
        raise _fail(path, line, f"[{SPEC}] is a table of CTQ = {{ max = ..., min = ... }}")
    out = {}
    for ctq, lim in table.items():
        cl = lines.line(SPEC, ctq) or line
        if ctq not in CTQS:
            raise _fail(path, cl, f"[{SPEC}] {ctq}: not a CTQ (the CTQs: {', '.join(CTQS)})")
        if not isinstance(lim, dict) or not lim or set(lim) - {"max", "min"}:
            raise _fail(path, cl, f"[{SPEC}] {ctq} = {lim!r}: give {{ max = ... }}, "
                        "{ min = ... } or both")
        for k, v in lim.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) \
                    or not math.isfinite(float(v)):
                raise _fail(path, cl, f"[{SPEC}] {ctq} {k} = {v!r} is not a finite number")
        if "max" in lim and "min" in lim and not lim["min"] < lim["max"]:
            raise _fail(path, cl, f"[{SPEC}] {ctq}: min = {lim['min']:g} must be below "
                        f"max = {lim['max']:g}")
        out[ctq] = {k: float(v) for k, v in lim.items()}
    return out


def _parse_correlation(entries, fields, path, lines) -> dict[tuple[str, str], float]:
    line = lines.line("", CORRELATION)
    if not isinstance(entries, list):
        raise _fail(path, line, f"write correlations as [[{CORRELATION}]] tables with fields "
                    "= [A, B] and rho")
    out = {}
    for e in entries:
        if not isinstance(e, dict) or set(e) != {"fields", "rho"}:
            raise _fail(path, line, f"[[{CORRELATION}]] needs exactly fields = [A, B] and rho; "
                        f"got {e!r}")
        f = e["fields"]
        if not (isinstance(f, list) and len(f) == 2 and all(isinstance(x, str) for x in f)
                and f[0] != f[1]):
            raise _fail(path, line, f"[[{CORRELATION}]] fields = {f!r}: two different field "
                        "names")
        for x in f:
            if x not in fields:
                raise _fail(path, line, f"[[{CORRELATION}]] field {x!r} has no tolerance in "
                            f"this file (toleranced: {', '.join(fields)})")
        rho = e["rho"]
        if isinstance(rho, bool) or not isinstance(rho, (int, float)) or not -1 < rho < 1:
            raise _fail(path, line, f"[[{CORRELATION}]] {f[0]}, {f[1]}: rho = {rho!r} must be "
                        "a number in (-1, 1)")
        key = tuple(sorted(f))
        if key in out:
            raise _fail(path, line, f"[[{CORRELATION}]] {key[0]}, {key[1]} is given twice")
        out[key] = float(rho)
    return out


def parse_tolerances(text: str, path: str = "<text>") -> ToleranceFile:
    """A tolerance file's text; ``ToleranceFileError`` names the file, line and field."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ToleranceFileError(f"tolerance file {path}: not valid TOML ({exc})") from None
    lines = _Lines(text)
    meta = data.pop(META, {})
    if not isinstance(meta, dict) or set(meta) - {"name", "notes"}:
        raise _fail(path, lines.line("", META), f"[{META}] holds only name and notes")
    specs = _parse_spec(data.pop(SPEC), path, lines) if SPEC in data else {}
    corr_raw = data.pop(CORRELATION, [])
    tols = [_parse_tolerance(k, v, path, lines) for k, v in data.items()]
    if not tols:
        raise _fail(path, None, "no field has a tolerance (add a [FIELD] table with "
                    "distribution and sd or plusminus)")
    fields = [t.field for t in tols]
    corr = _parse_correlation(corr_raw, fields, path, lines)
    tf = ToleranceFile(tols, corr, specs, meta, path,
                       {t.field: t.line for t in tols})
    if corr:
        ev = np.linalg.eigvalsh(tf.correlation_matrix())
        if ev.min() <= 1e-9:
            raise _fail(path, lines.line("", CORRELATION), f"the correlations of "
                        f"[[{CORRELATION}]] are not a valid correlation matrix (smallest "
                        f"eigenvalue {ev.min():.3g} <= 0)")
    return tf


def read(path: str | Path) -> ToleranceFile:
    """``parse_tolerances`` of a file; an unreadable file is a ``ToleranceFileError`` too."""
    return parse_tolerances(read_text(path, "tolerance file", ToleranceFileError), str(path))


OUTSIDE_MAX = 0.01
"""Largest share of sampled units outside the trained space that an analysis accepts
(those few are predicted with the extrapolation flag and counted in the report)."""


def check_against_space(tf, space, center: dict) -> None:
    """Every toleranced field is a design parameter of the model; a truncnormal's bounds
    hold the design's value; the distribution leaves at most ``OUTSIDE_MAX`` of the units
    outside the trained space. Errors name the file, line and field.

    Parameters
    ----------
    tf : ToleranceFile
    space : InputSpace
        The model's design space (its ``derived`` rules too).
    center : dict
        The design.

    Raises
    ------
    ToleranceFileError
        Naming the file, the line and the field.
    """
    dims = {d.name: d for d in space.dims}
    derived = {r["name"]: r["source"] for r in getattr(space, "derived", ())}
    for t in tf.tolerances:
        line = tf.lines.get(t.field)
        if t.field in derived:
            raise _fail(tf.path, line, f"[{t.field}] follows {derived[t.field]} in the model's "
                        f"design space (a derived field); give the tolerance to "
                        f"{derived[t.field]}")
        if t.field not in dims:
            raise _fail(tf.path, line, f"[{t.field}] is not a design parameter of the model "
                        f"(it keeps the base design's value); the model varies "
                        f"{', '.join(dims)}")
        d, x0 = dims[t.field], center[t.field]
        if t.kind == "truncnormal" and not t.lo < x0 < t.hi:
            raise _fail(tf.path, line, f"[{t.field}] the design's value {x0:g} is not inside "
                        f"lo = {t.lo:g}, hi = {t.hi:g}")
        dist = t.frozen(x0)
        out = float(dist.cdf(d.lo) + dist.sf(d.hi))
        if out > OUTSIDE_MAX:
            raise _fail(tf.path, line, f"[{t.field}] {t.describe(x0)} around {x0:g} puts "
                        f"{100 * out:.2g} % of the units outside the trained range "
                        f"[{d.lo:g}, {d.hi:g}]{' ' + d.unit if d.unit else ''}; narrow it, "
                        f"truncate it (truncnormal with lo and hi) or train on a space that "
                        "holds it")
