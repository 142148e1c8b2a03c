"""A saved model's ``model.json``: its format number and the one reader that checks it
(``Surrogate.save`` writes it; ``Surrogate.load``, the registry and ``hst infill`` read
it)."""
from __future__ import annotations

import json
import os

FORMAT_VERSION = 1
"""The ``format`` of a ``model.json`` this toolkit writes and reads."""


def read_model_json(path: str) -> dict:
    """The ``model.json`` document of a saved model directory, checked for its format.

    Parameters
    ----------
    path : str
        Directory written by ``Surrogate.save``.

    Returns
    -------
    dict
        The document: ``format``, ``class``, ``name``, ``version``, ``space``,
        ``params``, ``state`` and ``interval``.

    Raises
    ------
    ValueError
        No ``model.json``, a binary, truncated or non-JSON file, or a format other
        than ``FORMAT_VERSION`` (each message names the path).
    """
    fpath = os.path.join(path, "model.json")
    if not os.path.isfile(fpath):
        raise ValueError(f"{path!r} is not a saved model (no model.json)")
    with open(fpath) as fh:
        try:
            doc = json.load(fh)
        except UnicodeDecodeError:
            raise ValueError(f"{fpath}: not a readable saved model (not text: a binary or "
                             "damaged file)") from None
        except json.JSONDecodeError as exc:
            raise ValueError(f"{fpath}: not a readable saved model (truncated or not JSON: "
                             f"{exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT_VERSION or "name" not in doc:
        raise ValueError(f"{fpath}: unknown model format "
                         f"{doc.get('format') if isinstance(doc, dict) else type(doc).__name__!r}")
    return doc
