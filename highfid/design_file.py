"""Design files: a designer's own unit as TOML of ``Params`` fields.

Every field left out keeps the calibrated nominal. A value is given in one of three ways::

    bulk_modulus = 1.6e9                          # in the field's own unit (Pa)
    notch_length_deg = 12.0                       # a unit suffix on the name
    ipor_pressure = { value = 300, unit = "bar" } # an explicit unit

Fields may stand at the top level or in the section tables that ``write`` uses
(``[fluid]``, ``[pump]``, ... of ``params.GROUPS``); ``[design]`` holds ``name`` and
``notes``. Units are checked against the field's unit: a unit of another quantity is an
error that names the field, the value, the file and its line. ``hst params write FILE``
writes the nominal design as a commented file to start from.
"""
from __future__ import annotations

import difflib
import hashlib
import json
import math
import re
import tomllib
from pathlib import Path

from . import specs as hp

UNIT_CONVERSIONS: dict[str, dict[str, float]] = {
    "Pa": {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "GPa": 1e9, "bar": hp.BAR, "psi": hp.PSI},
    "psi": {"psi": 1.0, "bar": hp.BAR / hp.PSI, "Pa": 1.0 / hp.PSI, "kPa": 1e3 / hp.PSI,
            "MPa": 1e6 / hp.PSI},
    "m": {"m": 1.0, "mm": 1e-3, "um": 1e-6},
    "rad": {"rad": 1.0, "deg": hp.DEG},
    "m^2": {"m^2": 1.0, "mm^2": 1e-6, "cm^2": 1e-4},
    "m^3": {"m^3": 1.0, "L": 1e-3, "cm^3": 1e-6, "cc": 1e-6, "mm^3": 1e-9},
    "m^3/rev": {"m^3/rev": 1.0, "cc/rev": hp.CC, "cm^3/rev": hp.CC},
    "rpm": {"rpm": 1.0, "rad/s": 1.0 / hp.RPM},
    "rad/s": {"rad/s": 1.0, "rpm": hp.RPM},
    "Pa s": {"Pa s": 1.0, "mPa s": 1e-3, "cP": 1e-3},
    "kg": {"kg": 1.0, "g": 1e-3},
    "A": {"A": 1.0, "mA": 1e-3},
    "N/m": {"N/m": 1.0, "N/mm": 1e3},
    "m^3/(s Pa)": {"m^3/(s Pa)": 1.0, "L/(min bar)": 1e-3 / 60.0 / hp.BAR},
}
"""Units a design file may use per model unit, with the factor to the model unit (a unit
not listed here is accepted only when it is the field's own)."""

_SUFFIX = re.compile(r"^(?P<field>.+)_(?P<unit>[A-Za-z0-9]+)$")
_META = {"name", "notes"}
META_TABLE = "design"
GROUP_NAMES = tuple(g for g, _ in hp.GROUPS)


class DesignFileError(ValueError):
    """A bad design file: the message names the file, the line, the field and the value.

    Notes
    -----
    A ``ValueError``, so the command line reports it as bad input (exit 2).
    """


def units_of(unit: str) -> dict[str, float]:
    """The units accepted for a field of model unit ``unit`` (factor to it).

    Parameters
    ----------
    unit : str
        A model unit (``ParamSpec.unit``).

    Returns
    -------
    dict
        Accepted unit -> factor to ``unit``.

    Examples
    --------
    A psi is a pound-force per square inch: 4.4482216152605 N / 0.0254^2 m^2 =
    4.4482216152605 / 6.4516e-4 = 6894.757 Pa; a bar is 1e5 Pa:

    >>> f = units_of("Pa")
    >>> round(f["psi"], 3), f["bar"]
    (6894.757, 100000.0)
    """
    return UNIT_CONVERSIONS.get(unit, {unit: 1.0})


def _suffix_units(unit: str) -> dict[str, float]:
    """The units of ``units_of`` that can stand as a name suffix (letters and digits)."""
    return {re.sub(r"[^A-Za-z0-9]", "", u): f for u, f in units_of(unit).items()}


class _Lines:
    """Line numbers of keys in a TOML text (tomllib keeps none): the first line that
    assigns ``key`` inside ``table`` (or at the top level)."""

    def __init__(self, text: str):
        self.where: dict[tuple[str, str], int] = {}
        table = ""
        for no, line in enumerate(text.splitlines(), 1):
            s = line.strip()
            m = re.match(r"^\[\s*([A-Za-z0-9_.\-\"' ]+?)\s*\]", s)
            if m:
                table = m.group(1).strip("\"' ")
                self.where.setdefault(("", table), no)
                continue
            m = re.match(r"^[\"']?([A-Za-z0-9_\-]+)[\"']?\s*=", s)
            if m:
                self.where.setdefault((table, m.group(1)), no)

    def line(self, table: str, key: str) -> int | None:
        return self.where.get((table, key))


def _fail(path, line, msg) -> DesignFileError:
    at = f", line {line}" if line else ""
    return DesignFileError(f"design file {path}{at}: {msg}")


def _field_and_factor(key: str, value, path, line) -> tuple[str, str, float, object]:
    """The field a key names, the unit given, its factor to the field's unit, the number."""
    if key in hp.NAMES:
        s = hp.spec(key)
        if isinstance(value, dict):
            if set(value) != {"value", "unit"}:
                raise _fail(path, line, f"{key} = {value!r}: a table value needs exactly "
                            "'value' and 'unit' (e.g. { value = 12, unit = \"deg\" })")
            unit = value["unit"]
            allowed = units_of(s.unit)
            if unit not in allowed:
                raise _fail(path, line, f"{key}: unit {unit!r} is not a unit of this field "
                            f"(its unit is {s.unit}; allowed: {', '.join(allowed)})")
            return key, unit, allowed[unit], value["value"]
        return key, s.unit, 1.0, value
    m = _SUFFIX.match(key)
    if m and m.group("field") in hp.NAMES:
        s = hp.spec(m.group("field"))
        suffixes = _suffix_units(s.unit)
        if m.group("unit") in suffixes:
            if isinstance(value, dict):
                raise _fail(path, line, f"{key}: a unit suffix and a table value; give one")
            return m.group("field"), m.group("unit"), suffixes[m.group("unit")], value
        raise _fail(path, line, f"{key}: unit suffix {m.group('unit')!r} is not a unit of "
                    f"{m.group('field')} (its unit is {s.unit}; allowed suffixes: "
                    f"{', '.join(suffixes)})")
    close = difflib.get_close_matches(key, hp.NAMES, n=3, cutoff=0.6)
    hint = f"; did you mean {', '.join(close)}?" if close else \
        " (hst params show lists the fields)"
    raise _fail(path, line, f"unknown field {key!r}{hint}")


def _number(field: str, value, unit: str, factor: float, path, line) -> float:
    s = hp.spec(field)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(path, line, f"{field} = {value!r} is not a number "
                    f"(allowed [{s.lo:g}, {s.hi:g}] {s.unit})")
    v = float(value) * factor
    if not math.isfinite(v):
        raise _fail(path, line, f"{field} = {value!r} is not finite")
    if not s.lo <= v <= s.hi:
        given = f"{value!r}" if unit == s.unit else f"{value!r} {unit} (= {v:g} {s.unit})"
        raise _fail(path, line, f"{field} = {given} is out of range "
                    f"[{s.lo:g}, {s.hi:g}] {s.unit}")
    return v


def parse(text: str, path: str = "<text>") -> tuple[dict[str, float], dict, dict]:
    """The field values (in the fields' units), the ``[design]`` metadata and the line of
    each field of a design file's text; ``DesignFileError`` names the file, line, field
    and value of any fault.

    Parameters
    ----------
    text : str
        The file's text.
    path : str
        Its name in messages.

    Returns
    -------
    values : dict
        Field -> value in the field's unit.
    meta : dict
        The ``[design]`` table.
    lines : dict
        Field -> line number.

    Raises
    ------
    DesignFileError
        A fault, named with its file, line, field and value.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DesignFileError(f"design file {path}: not valid TOML ({exc})") from None
    lines = _Lines(text)
    values: dict[str, float] = {}
    given_at: dict[str, int | None] = {}
    meta = data.pop(META_TABLE, {})
    if not isinstance(meta, dict) or set(meta) - _META:
        bad = sorted(set(meta) - _META) if isinstance(meta, dict) else meta
        raise _fail(path, lines.line("", META_TABLE), f"[{META_TABLE}] holds only "
                    f"{', '.join(sorted(_META))}; got {bad!r}")
    entries = []
    for key, value in data.items():
        if key in GROUP_NAMES and isinstance(value, dict):
            entries += [(key, k, v) for k, v in value.items()]
        elif isinstance(value, dict) and key not in hp.NAMES and "value" not in value:
            raise _fail(path, lines.line("", key), f"unknown section [{key}] (sections: "
                        f"{', '.join((META_TABLE,) + GROUP_NAMES)})")
        else:
            entries.append(("", key, value))
    for table, key, value in entries:
        line = lines.line(table, key)
        field, unit, factor, number = _field_and_factor(key, value, path, line)
        if field in values:
            raise _fail(path, line, f"{field} is given twice (also on line "
                        f"{given_at[field]})")
        values[field] = _number(field, number, unit, factor, path, line)
        given_at[field] = line
    return values, meta, given_at


def read_text(path: str | Path, what: str = "design file", error=None) -> str:
    """The text of a TOML input file; an unreadable file raises ``error`` (default
    ``DesignFileError``) naming ``what`` and the path.

    Parameters
    ----------
    path : str or Path
        The file.
    what : str
        What it is, for the message.
    error : type, optional
        The exception raised.

    Returns
    -------
    str
        The text.

    Raises
    ------
    DesignFileError
        (or ``error``) The file cannot be read.
    """
    error = error or DesignFileError
    p = Path(path)
    try:
        return p.read_text()
    except OSError as exc:
        raise error(f"{what} {p}: cannot read it ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise error(f"{what} {p}: not a text file") from None


def read(path: str | Path) -> tuple[dict[str, float], dict, dict]:
    """``parse`` of a file; an unreadable file is a ``DesignFileError`` too.

    Parameters
    ----------
    path : str or Path
        The design file.

    Returns
    -------
    tuple
        As ``parse``.

    Raises
    ------
    DesignFileError
        The file cannot be read or holds a fault.
    """
    return parse(read_text(path), str(path))


def located(exc: ValueError, path, values: dict, lines: dict) -> DesignFileError:
    """A relation between fields that failed (``Params`` raised ``exc``), with the file
    and the lines of the fields it names.

    Parameters
    ----------
    exc : ValueError
        What ``Params`` raised.
    path : str or Path
        The file.
    values : dict
        The file's fields.
    lines : dict
        Their lines.

    Returns
    -------
    DesignFileError
        The error, with the file and lines.
    """
    named = sorted({lines[n] for n in values if n in str(exc) and lines.get(n)})
    at = f", line {', '.join(map(str, named))}" if named else ""
    return DesignFileError(f"design file {path}{at}: {exc}")


def digest(values: dict[str, float]) -> str:
    """sha256 of a design's full field values (the identity a manifest records).

    Parameters
    ----------
    values : dict
        Every field's value.

    Returns
    -------
    str
        The hex digest.
    """
    text = json.dumps({k: float(values[k]) for k in hp.NAMES}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _friendly(value: float, unit: str) -> str:
    """The value in the first alternative unit of ``UNIT_CONVERSIONS`` (for the comments)."""
    alts = [(u, f) for u, f in units_of(unit).items() if u != unit]
    if not alts or value == 0.0:
        return ""
    u, f = next(((u, f) for u, f in alts if 1.0 <= abs(value / f) < 1000.0), alts[0])
    return f" = {value / f:.6g} {u}"


def dumps(params, name: str = "nominal", only_changed_from=None) -> str:
    """A commented design file of ``params``: every field in its own unit (``repr``
    floats, so the file reads back to the identical design), a comment with its unit,
    range, description and equation, one section per group.

    Parameters
    ----------
    params : Params
        The design.
    name : str
        Its name in the file.
    only_changed_from : Params, optional
        Write only the fields that differ from this design.

    Returns
    -------
    str
        The file's text.
    """
    out = ["# HST design file: highfid.Params fields, each in its own unit (SI unless the",
           "# name says). Leave a field out to keep the calibrated nominal; give another",
           "# unit as name_<unit> = v (notch_length_deg = 12) or { value = v, unit = \"u\" }.",
           "# hst params show --design THIS_FILE checks it; --design THIS_FILE runs it.",
           "", f"[{META_TABLE}]", f"name = {json.dumps(name)}", ""]
    for group, _ in hp.GROUPS:
        names = [n for n in hp.NAMES if hp.group_of(n) == group]
        if only_changed_from is not None:
            names = [n for n in names if getattr(params, n) != getattr(only_changed_from, n)]
        if not names:
            continue
        out.append(f"[{group}]")
        for n in names:
            s, v = hp.spec(n), getattr(params, n)
            out.append(f"# {s.doc}; {hp.EQUATIONS[n]}")
            out.append(f"{f'{n} = {v!r}':<48} # {s.unit}{_friendly(v, s.unit)}, "
                       f"allowed [{s.lo:g}, {s.hi:g}]")
        out.append("")
    return "\n".join(out)


def write(params, path: str | Path, name: str = "nominal") -> Path:
    """Write ``dumps(params)`` to ``path`` (atomically: a temporary file, then renamed).

    Parameters
    ----------
    params : Params
        The design.
    path : str or Path
        The file.
    name : str
        The design's name.

    Returns
    -------
    Path
        The file written.
    """
    p = Path(path)
    tmp = p.with_name(f".{p.name}.tmp")
    tmp.write_text(dumps(params, name))
    tmp.replace(p)
    return p
