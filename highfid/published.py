"""The source paper's published numbers, shipped with the package as data.

Two files in ``highfid/data``, each opening with ``#`` lines that name its source:

* ``circuit_parameters.csv``: the paper's table 3 ("CC circuit parameters") and the
  figures its sections 1-3 give in the text (the 49 cc units, 9 pistons, the 30 psi
  neutral limit, the validation run's 3000 rpm). ``highfid.specs`` builds the nominal
  design's table-3 fields from it.
* ``neutral_pressure_tests.csv``: table 4, the averaged test neutral pressures at 710
  and 1525 rpm beside the paper's own model values; ``highfid.calibration`` fits the
  nominal design to it.

These are facts of the paper, entered as data with their source; nothing here is
computed. The reader uses only the standard library (``highfid.specs`` imports it).
"""
from __future__ import annotations

import csv
import io
from importlib import resources

CIRCUIT_PARAMETERS = "circuit_parameters.csv"
NEUTRAL_PRESSURE_TESTS = "neutral_pressure_tests.csv"


def read_text(name: str) -> str:
    """The text of package data file ``name`` (``highfid/data/<name>``).

    Parameters
    ----------
    name : str
        The file's name.

    Returns
    -------
    str
        Its text.
    """
    return resources.files("highfid").joinpath("data", name).read_text()


def strip_comments(text: str) -> tuple[str, str]:
    """(the header comment without its ``#``, the CSV below it) of a data file's text.

    Parameters
    ----------
    text : str
        A data file's text.

    Returns
    -------
    source : str
        The header comment.
    csv : str
        The CSV.

    Examples
    --------
    >>> strip_comments("# from table 4\\na,b\\n1,2\\n")
    ('from table 4', 'a,b\\n1,2\\n')
    """
    head, body = [], []
    for line in text.splitlines(keepends=True):
        (head if line.lstrip().startswith("#") and not body else body).append(line)
    source = " ".join(h.strip().lstrip("#").strip() for h in head)
    return source, "".join(body)


def rows(name: str) -> list[dict]:
    """The rows of package data file ``name`` as dicts of strings.

    Parameters
    ----------
    name : str
        The file's name.

    Returns
    -------
    list of dict
        The rows, column -> string.
    """
    return list(csv.DictReader(io.StringIO(strip_comments(read_text(name))[1])))


def source(name: str) -> str:
    """The header comment of package data file ``name``: where its numbers come from.

    Parameters
    ----------
    name : str
        The file's name.

    Returns
    -------
    str
        The source.
    """
    return strip_comments(read_text(name))[0]


def circuit_parameter(parameter: str, unit: str) -> float:
    """The value of one row of ``circuit_parameters.csv`` (the paper's table 3 and text),
    in ``unit``, which must be the unit the file gives (no conversion here).

    Parameters
    ----------
    parameter : str
        The row's ``parameter``.
    unit : str
        The unit the file gives it in.

    Returns
    -------
    float
        The value, in ``unit``.

    Raises
    ------
    ValueError
        The file gives it in another unit.
    KeyError
        No such row.

    Examples
    --------
    >>> circuit_parameter("charge_pump_displacement", "cc/rev")
    13.8
    >>> circuit_parameter("neutral_pressure_limit", "psi")
    30.0
    """
    for r in rows(CIRCUIT_PARAMETERS):
        if r["parameter"] == parameter:
            if r["unit"] != unit:
                raise ValueError(f"{CIRCUIT_PARAMETERS}: {parameter} is given in "
                                 f"{r['unit']}, not {unit}")
            return float(r["value"])
    raise KeyError(f"{CIRCUIT_PARAMETERS} has no row {parameter!r}")
