"""Values as JSON: the one conversion of what ``json`` cannot write itself, and the one
writer of a JSON file (a saved model's ``model.json``, every report's ``.json``).

``json`` writes dicts, lists, tuples, str, int, float (NaN as ``NaN``), bool and None;
``to_jsonable`` is its ``default`` hook for the rest: numpy arrays as lists, numpy
scalars (integers, floats, booleans) as Python numbers and booleans, paths and anything
else as their text, or a ``TypeError`` where ``strict`` (a saved model must read back
what it wrote). ``frame_records`` gives a table's rows with a missing number as null.
"""
from __future__ import annotations

import functools
import json
from pathlib import Path, PurePath

import numpy as np


def to_jsonable(o, strict: bool = False):
    """The JSON form of one value ``json`` cannot write itself (``json.dump``'s
    ``default`` hook).

    Parameters
    ----------
    o : object
        The value ``json`` met: a numpy array, a numpy scalar, a path or anything
        else.
    strict : bool, default False
        Raise on a value none of those; otherwise write its ``str``.

    Returns
    -------
    object
        A list for an array, a Python int, float or bool for a numpy scalar, the text
        of a path (and, unless ``strict``, of anything else).

    Raises
    ------
    TypeError
        ``strict`` and ``o`` is none of those.

    Examples
    --------
    >>> json.dumps({"a": np.arange(2), "b": np.float64(0.5), "ok": np.bool_(True)},
    ...            default=to_jsonable)
    '{"a": [0, 1], "b": 0.5, "ok": true}'
    >>> to_jsonable(Path("runs") / "x"), to_jsonable(3j)
    ('runs/x', '3j')
    >>> to_jsonable(3j, strict=True)
    Traceback (most recent call last):
    ...
    TypeError: cannot write complex to JSON
    """
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, PurePath):
        return str(o)
    if strict:
        raise TypeError(f"cannot write {type(o).__name__} to JSON")
    return str(o)


def write_json(path, obj, strict: bool = False) -> Path:
    """Write ``obj`` as indented JSON (one space a level) to the file ``path``.

    Parameters
    ----------
    path : str or path-like
        The file (replaced when it exists; its directory must exist).
    obj : object
        A JSON document; values ``json`` cannot write go through ``to_jsonable``.
    strict : bool, default False
        As ``to_jsonable``: a value it does not know raises instead of being written as
        text.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    TypeError
        ``strict`` and a value ``to_jsonable`` does not know.
    ValueError
        ``obj`` holds a circular reference.
    """
    text = json.dumps(obj, indent=1, default=functools.partial(to_jsonable, strict=strict))
    path = Path(path)
    path.write_text(text)
    return path


def frame_records(df) -> list[dict] | None:
    """Rows as JSON-ready dicts at full precision, a non-finite number as None (null).

    Parameters
    ----------
    df : pandas.DataFrame or None
        The table.

    Returns
    -------
    list of dict or None
        One ``{column: value}`` per row, numpy scalars as Python ones; None for None.

    Examples
    --------
    >>> import pandas as pd
    >>> frame_records(pd.DataFrame({"ctq": ["a", "b"], "r2": [0.5, float("nan")]}))
    [{'ctq': 'a', 'r2': 0.5}, {'ctq': 'b', 'r2': None}]
    """
    if df is None:
        return None
    out = []
    for r in df.to_dict(orient="records"):
        out.append({k: (None if isinstance(v, float) and not np.isfinite(v) else
                        v.item() if isinstance(v, np.generic) else v) for k, v in r.items()})
    return out
