"""The parameter catalogue: every ``Params`` field with its value, unit, allowed range,
description and the equation of the paper (or the section of MODEL.md) it enters.

``hst params show`` prints it; ``rows(params)`` is the same as data. Equation numbers
are the source paper's; "M2.k" is item k of the model reference's section 2 (the
components, ``docs/model.md`` section 2), "M4" its scenarios (``highfid.specs.EQUATIONS``).
"""
from __future__ import annotations

from .params import SPECS, Params, group_of
from .specs import EQUATIONS


def rows(params: Params | None = None) -> list[dict]:
    """One row per field: name, group, value (of ``params``, default the calibrated
    nominal), nominal, unit, lo, hi, description, equation.

    Parameters
    ----------
    params : Params, optional
        The design (default the calibrated nominal).

    Returns
    -------
    list of dict
        One row per field.
    """
    params = params if params is not None else Params.nominal()
    return [{"name": s.name, "group": group_of(s.name), "value": getattr(params, s.name),
             "nominal": s.nominal, "unit": s.unit, "lo": s.lo, "hi": s.hi,
             "description": s.doc, "equation": EQUATIONS[s.name]} for s in SPECS]


def format_catalogue(table: list[dict], changed: set[str] = frozenset()) -> str:
    """The catalogue as text, one section per group; ``*`` marks the ``changed`` fields.

    Parameters
    ----------
    table : list of dict
        The rows (``rows``).
    changed : set of str
        Fields to mark.

    Returns
    -------
    str
        The catalogue.
    """
    out, group = [], None
    for r in table:
        if r["group"] != group:
            group = r["group"]
            out += ["", f"[{group}]",
                    f"  {'name':<28} {'value':>12} {'unit':<11} {'allowed range':<21} "
                    f"{'equation':<40} description"]
        mark = "*" if r["name"] in changed else " "
        rng = f"[{r['lo']:.4g}, {r['hi']:.4g}]"
        out.append(f"{mark} {r['name']:<28} {r['value']:>12.6g} {r['unit']:<11} {rng:<21} "
                   f"{r['equation']:<40} {r['description']}")
    return "\n".join(out[1:])
