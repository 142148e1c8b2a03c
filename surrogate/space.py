"""The model side's design space: the box a model was trained on, one ``Dim`` per
sampled design parameter (range, unit, linear or log scale), its map onto the unit cube
and back, the check of a design against it, and the derived-parameter rules of the data
set (``InputSpace``). The generator's design space, with its TOML, sampling and units
checks, is ``dataset.space.DesignSpace``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd


@dataclass(frozen=True)
class Dim:
    """One design parameter: a ``highfid.Params`` field and its sampled range.

    Parameters
    ----------
    name : str
        The ``highfid.Params`` field.
    lo, hi : float
        Bounds of the sampled range, in the field's unit (SI unless the name says
        otherwise, e.g. ``pump_speed_rpm``); finite, lo <= hi.
    scale : {'linear', 'log'}, default 'linear'
        How the range maps onto [0, 1] (``InputSpace.to_unit``); 'log' needs lo > 0.
    unit : str, default ''
        The unit, for messages (e.g. 'Pa', 'rpm').
    nominal : float, optional
        The nominal value, when the manifest records it.

    Raises
    ------
    ValueError
        Non-finite or reversed bounds, an unknown scale, or a log scale with lo <= 0.
    """

    name: str
    lo: float
    hi: float
    scale: str = "linear"
    unit: str = ""
    nominal: float | None = None

    def __post_init__(self):
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and self.lo <= self.hi):
            raise ValueError(f"design parameter {self.name}: bounds [{self.lo}, {self.hi}] "
                             "must be finite with lo <= hi")
        if self.scale not in ("linear", "log"):
            raise ValueError(f"design parameter {self.name}: scale {self.scale!r} is not "
                             "'linear' or 'log'")
        if self.scale == "log" and self.lo <= 0:
            raise ValueError(f"design parameter {self.name}: log scale needs lo > 0, "
                             f"got {self.lo}")


@dataclass(frozen=True)
class InputSpace:
    """The box a model was trained on, plus the derived-parameter rules of the data set:
    the model side's input space (the generator's design space, with its TOML, sampling
    and units checks, is ``dataset.space.DesignSpace``).

    Parameters
    ----------
    dims : tuple of Dim
        The sampled design parameters, in column order; names unique.
    derived : tuple of dict, optional
        Derived-parameter rules ``{"name", "source", "factor"[, "floor"]}``
        (``parse_derived``).
    fixed : tuple of (str, float), optional
        Values of the parameters the data set held fixed (manifest ``"fixed"``).

    Raises
    ------
    ValueError
        A parameter is listed more than once.

    Examples
    --------
    A unit conversion onto the unit cube: a linear 1000-2000 rpm range puts 1500 rpm
    at 0.5; a log range 1e-6 to 1e-4 puts the geometric mean 1e-5 at 0.5 (log10: -5 is
    halfway between -6 and -4), and 1e-4 at 1:

    >>> sp = InputSpace((Dim("pump_speed_rpm", 1000.0, 2000.0, unit="rpm"),
    ...                  Dim("notch_area", 1e-6, 1e-4, "log", "m^2")))
    >>> U = sp.to_unit(np.array([[1500.0, 1e-5], [1000.0, 1e-4]]))
    >>> np.round(U, 12) + 0.0
    array([[0.5, 0.5],
           [0. , 1. ]])
    >>> bool(np.allclose(sp.from_unit(U), [[1500.0, 1e-5], [1000.0, 1e-4]]))
    True
    """

    dims: tuple[Dim, ...]
    derived: tuple[dict, ...] = field(default_factory=tuple)
    fixed: tuple[tuple[str, float], ...] = field(default_factory=tuple)
    """Values of the parameters held fixed in the data set (manifest ``"fixed"``), when
    the manifest records them; otherwise models assume ``Params.nominal()``."""

    def __post_init__(self):
        names = [d.name for d in self.dims]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"design space: parameter(s) {dup} listed more than once")

    @property
    def names(self) -> list[str]:
        """The parameter names, in column order."""
        return [d.name for d in self.dims]

    @property
    def lo(self) -> np.ndarray:
        """Lower bounds, shape (d,), in the parameters' units."""
        return np.array([d.lo for d in self.dims])

    @property
    def hi(self) -> np.ndarray:
        """Upper bounds, shape (d,), in the parameters' units."""
        return np.array([d.hi for d in self.dims])

    def to_unit(self, X: np.ndarray) -> np.ndarray:
        """Map design values (columns in ``names`` order) into the unit cube [0, 1]^d.

        u = (x - lo) / (hi - lo), or (ln x - ln lo) / (ln hi - ln lo) on a log scale;
        0.5 for a parameter whose range is a single value.

        Parameters
        ----------
        X : array_like, shape (n, d)
            Design values, in the parameters' units.

        Returns
        -------
        numpy.ndarray, shape (n, d)
            Unit-cube coordinates [-] (outside [0, 1] for values outside the box).
        """
        X = np.asarray(X, float)
        out = np.empty_like(X)
        for j, d in enumerate(self.dims):
            x = X[:, j]
            span_lo, span_hi = d.lo, d.hi
            if d.scale == "log":
                x, span_lo, span_hi = np.log(x), math.log(d.lo), math.log(d.hi)
            width = span_hi - span_lo
            out[:, j] = (x - span_lo) / width if width > 0 else 0.5
        return out

    def from_unit(self, U: np.ndarray) -> np.ndarray:
        """Unit-cube points (n, d) to design values, the inverse of ``to_unit`` (clipped
        to [lo, hi]: exp(log) round-off would put u = 0 an ulp outside the space).

        Parameters
        ----------
        U : array_like, shape (n, d)
            Unit-cube coordinates [-].

        Returns
        -------
        numpy.ndarray, shape (n, d)
            Design values, in the parameters' units, within [lo, hi].
        """
        U = np.asarray(U, float)
        out = np.empty_like(U)
        for j, d in enumerate(self.dims):
            if d.scale == "log":
                x = np.exp(math.log(d.lo) + U[:, j] * (math.log(d.hi) - math.log(d.lo)))
            else:
                x = d.lo + U[:, j] * (d.hi - d.lo)
            out[:, j] = np.clip(x, d.lo, d.hi)
        return out

    def changes_for(self, values: dict) -> dict[str, float]:
        """The ``Params.replace`` changes of one design: its values plus the derived
        fields (``factor`` x the source, at least ``floor``).

        Parameters
        ----------
        values : dict
            ``{name: value}`` of (at least) every parameter of ``names``.

        Returns
        -------
        dict of str to float
            The design's values plus its derived fields, for ``Params.replace``.

        Raises
        ------
        KeyError
            ``values`` lacks a parameter of the space.
        """
        ch = {n: float(values[n]) for n in self.names}
        for r in self.derived:
            v = r["factor"] * ch[r["source"]]
            ch[r["name"]] = max(v, r["floor"]) if "floor" in r else v
        return ch

    def outside(self, X: np.ndarray, rtol: float = 1e-9) -> np.ndarray:
        """Boolean mask (n, d): the values outside [lo, hi] (with a relative slack).

        Parameters
        ----------
        X : array_like, shape (n, d)
            Design values, in the parameters' units.
        rtol : float, default 1e-9
            Slack relative to max(hi - lo, |hi|) on either side.

        Returns
        -------
        numpy.ndarray of bool, shape (n, d)
            True where a value lies outside its range.
        """
        X = np.asarray(X, float)
        slack = rtol * np.maximum(self.hi - self.lo, np.abs(self.hi))
        return (X < self.lo - slack) | (X > self.hi + slack)

    def to_dict(self) -> dict:
        """The manifest-like form (``from_dict`` reads it back).

        Returns
        -------
        dict
            ``{"space": [{name, lo, hi, scale, unit, nominal}], "derived": [...],
            "fixed": {name: value}}``.
        """
        return {"space": [dict(name=d.name, lo=d.lo, hi=d.hi, scale=d.scale, unit=d.unit,
                               nominal=d.nominal) for d in self.dims],
                "derived": [dict(r) for r in self.derived],
                "fixed": dict(self.fixed)}

    @classmethod
    def from_dict(cls, doc: dict) -> "InputSpace":
        """From a manifest-like dict: ``{"space": [...], "derived": [...]}``.

        Parameters
        ----------
        doc : dict
            ``"space"``: entries with ``name``, ``lo``, ``hi`` and optionally ``scale``,
            ``unit``, ``nominal``; optional ``"derived"`` (``parse_derived``) and
            ``"fixed"`` (name -> value; non-numeric values are skipped).

        Returns
        -------
        InputSpace

        Raises
        ------
        ValueError
            An entry lacks name, lo or hi, the space is empty, ``"fixed"`` is not a
            mapping, or a ``Dim`` is invalid.
        """
        try:
            dims = tuple(Dim(name=str(e["name"]), lo=float(e["lo"]), hi=float(e["hi"]),
                             scale=str(e.get("scale", "linear")), unit=str(e.get("unit", "")),
                             nominal=None if e.get("nominal") is None else float(e["nominal"]))
                         for e in doc["space"])
        except (KeyError, TypeError) as exc:
            raise ValueError(f"design space entries need name, lo and hi: {exc}") from None
        if not dims:
            raise ValueError("design space is empty")
        fixed = doc.get("fixed") or {}
        if not isinstance(fixed, dict):
            raise ValueError("manifest 'fixed' must map parameter names to values")
        return cls(dims, parse_derived(doc.get("derived")),
                   tuple((str(k), float(v)) for k, v in sorted(fixed.items())
                         if isinstance(v, (int, float))))

    @classmethod
    def from_frame(cls, X: pd.DataFrame) -> "InputSpace":
        """The bounding box of the training designs (when no manifest space is given).

        Parameters
        ----------
        X : pandas.DataFrame
            Designs, one column per parameter.

        Returns
        -------
        InputSpace
            One linear ``Dim`` per column, from its minimum to its maximum.
        """
        return cls(tuple(Dim(name=str(c), lo=float(X[c].min()), hi=float(X[c].max()))
                         for c in X.columns))


def parse_derived(entries) -> tuple[dict, ...]:
    """Derived-parameter rules ``{"name", "source", "factor"[, "floor"]}``; other forms
    (free-text descriptions) are ignored.

    Parameters
    ----------
    entries : list of dict or object
        The manifest's ``"derived"``; a rule may name its source ``"source"`` or
        ``"of"``. Anything but a list gives no rules.

    Returns
    -------
    tuple of dict
        ``{"name", "source", "factor"[, "floor"]}`` per usable rule.

    Examples
    --------
    >>> parse_derived([{"name": "b", "of": "a", "factor": 2}, "b is twice a"])
    ({'name': 'b', 'source': 'a', 'factor': 2.0},)
    """
    out = []
    if isinstance(entries, list):
        for e in entries:
            if isinstance(e, dict) and {"name", "factor"} <= set(e) and \
                    (e.get("source") or e.get("of")):
                rule = {"name": str(e["name"]), "source": str(e.get("source") or e.get("of")),
                        "factor": float(e["factor"])}
                if e.get("floor") is not None:
                    rule["floor"] = float(e["floor"])
                out.append(rule)
    return tuple(out)


def infer_derived(frame: pd.DataFrame, space: InputSpace) -> tuple[dict, ...]:
    """Rules for extra Params-field columns that are a constant multiple of a design
    parameter (e.g. ``motor_breakaway_torque = 1.667 * motor_coulomb_torque``).

    Parameters
    ----------
    frame : pandas.DataFrame
        A data set's rows.
    space : InputSpace
        Its design space (parameters already derived are skipped).

    Returns
    -------
    tuple of dict
        ``{"name", "source", "factor"}`` per column that is a constant multiple (to a
        relative 1e-9) of a design parameter.
    """
    from highfid.params import NAMES as PARAM_NAMES
    known = {r["name"] for r in space.derived}
    rules = []
    for col in frame.columns:
        if col in PARAM_NAMES and col not in space.names and col not in known:
            y = frame[col].to_numpy(float)
            for src in space.names:
                x = frame[src].to_numpy(float)
                if np.all(np.abs(x) > 0):
                    ratio = y / x
                    if np.ptp(ratio) <= 1e-9 * abs(ratio.mean()):
                        rules.append({"name": col, "source": src, "factor": float(ratio.mean())})
                        break
    return tuple(rules)
