"""Every physical parameter of the HST model: SI value, unit, allowed range, source.

``Params`` is an immutable set of values over the table of ``highfid.specs`` (whose
names this module re-exports). ``Params.nominal()`` is
the design of MODEL.md section 3 (table 3 of the paper plus a sized 49 cc/rev, 9-piston,
18 deg rotating group), with the calibrated values of ``data/calibration.json`` when that
file exists (written by ``highfid.calibration``). Names carry their unit when it is not
SI (``pump_speed_rpm``, ``load_pressure_psi``); everything else is SI, angles in rad,
pressures in Pa (absolute only where the name says so).
"""
from __future__ import annotations

import json
import math
from importlib import resources
from typing import Iterator

from . import design_file
from .specs import (BAR, CC, DEG, EQUATIONS, GROUPS, NAMES, PSI, RPM, SPECS,  # noqa: F401
                    ParamSpec, _BY_NAME, check_value, group_of, spec)
from .valve_plate import kidney_half_span

CALIBRATION_FILE = "calibration.json"


def load_calibration() -> dict:
    """The calibration record of ``data/calibration.json`` ({} when there is none).

    Returns
    -------
    dict
        The record (``calibration.calibrate``): ``fitted`` values with their units, the
        table 4 rows, the cross-validation.
    """
    try:
        text = resources.files("highfid").joinpath("data", CALIBRATION_FILE).read_text()
    except (FileNotFoundError, OSError):
        return {}
    return json.loads(text)


class Params:
    """An immutable, validated set of physical parameters (SI unless the name says).

    Parameters
    ----------
    values : dict, optional
        Field values (SI unless the name says), the others nominal (``specs.SPECS``).
    **changes : float
        More field values, over ``values``.

    Raises
    ------
    ValueError
        An unknown field, a value outside its range (``specs.check_value``), or values that
        break a relation between fields (a Coulomb torque above the breakaway torque).
    """

    __slots__ = ("_v",)

    def __init__(self, values: dict | None = None, **changes):
        base = {s.name: s.nominal for s in SPECS}
        merged = dict(values or {})
        merged.update(changes)
        for k, v in merged.items():
            base[k] = check_value(k, v)
        _check_consistency(base)
        object.__setattr__(self, "_v", base)

    @classmethod
    def nominal(cls, calibrated: bool = True) -> "Params":
        """MODEL.md section 3 nominal design, with the calibrated values if present.

        Parameters
        ----------
        calibrated : bool
            With the fitted values of ``data/calibration.json``.

        Returns
        -------
        Params
            The nominal design.
        """
        fitted = load_calibration().get("fitted", {}) if calibrated else {}
        return cls({k: v["value"] for k, v in fitted.items()})

    @classmethod
    def from_toml(cls, path, base: "Params | None" = None) -> "Params":
        """The design of a TOML design file (``highfid.design_file``): ``base`` (default
        the calibrated nominal) with the file's fields. A relation between fields that
        fails (a Coulomb torque above its breakaway torque) names the file and lines.

        Parameters
        ----------
        path : str or Path
            The design file.
        base : Params, optional
            The design the file's fields go over (default the calibrated nominal).

        Returns
        -------
        Params
            The design.

        Raises
        ------
        highfid.design_file.DesignFileError
            The file cannot be read or holds a bad field (named with its line).
        """
        return cls.from_toml_text(design_file.read_text(path), str(path), base)

    @classmethod
    def from_toml_text(cls, text: str, path: str = "<text>",
                       base: "Params | None" = None) -> "Params":
        """``from_toml`` of a design file's text (``path`` names it in messages).

        Parameters
        ----------
        text : str
            A design file's text.
        path : str
            Its name in messages.
        base : Params, optional
            The design the fields go over (default the calibrated nominal).

        Returns
        -------
        Params
            The design.

        Raises
        ------
        highfid.design_file.DesignFileError
            A bad field (named with its line).
        """
        values, _, lines = design_file.parse(text, path)
        base = base if base is not None else cls.nominal()
        try:
            return base.replace(**values)
        except ValueError as exc:
            raise design_file.located(exc, path, values, lines) from None

    def to_toml(self, path, name: str = "design") -> None:
        """Write this design as a commented design file (reads back identical).

        Parameters
        ----------
        path : str or Path
            The file written.
        name : str
            The design's name in the file.
        """
        design_file.write(self, path, name)

    def replace(self, **changes) -> "Params":
        """A copy with ``changes`` applied (validated).

        Parameters
        ----------
        **changes : float
            Field values.

        Returns
        -------
        Params
            The changed copy.

        Raises
        ------
        ValueError
            As ``Params``.
        """
        return Params(self._v, **changes)

    def to_dict(self) -> dict[str, float]:
        """Every field's value by name (SI unless the name says).

        Returns
        -------
        dict
            Field name -> value.
        """
        return dict(self._v)

    def __getattr__(self, name):
        if name == "_v":              # not yet set (an object being unpickled)
            raise AttributeError(name)
        try:
            return self._v[name]
        except KeyError:
            raise AttributeError(name) from None

    def __reduce__(self):
        """Pickled as its values: unpickling builds it again through ``__init__``."""
        return (type(self), (dict(self._v),))

    def __setattr__(self, name, value):
        raise AttributeError("Params is immutable; use .replace(**changes)")

    def __iter__(self) -> Iterator[str]:
        return iter(NAMES)

    def __eq__(self, other):
        return isinstance(other, Params) and self._v == other._v

    def __hash__(self):
        return hash(tuple(self._v[n] for n in NAMES))

    def __repr__(self):
        diff = {k: v for k, v in self._v.items() if v != _BY_NAME[k].nominal}
        return f"Params({diff})"

    # derived quantities used at the edges -----------------------------------------
    @property
    def pump_displacement(self) -> float:
        """Full-stroke pump displacement [m^3/rev]: z (pi d^2/4) 2 R tan(alpha_max).

        Returns
        -------
        float
            The displacement [m^3/rev] (``displacement``).
        """
        return displacement(self.pump_piston_diameter, self.pump_pitch_radius,
                            self.pump_max_swash_angle)

    @property
    def motor_displacement(self) -> float:
        """Motor displacement [m^3/rev]: z (pi d^2/4) 2 R tan(beta).

        Returns
        -------
        float
            The displacement [m^3/rev] (``displacement``).
        """
        return displacement(self.motor_piston_diameter, self.motor_pitch_radius,
                            self.motor_swash_angle)


Z_PISTONS = 9
"""Pistons per unit (paper eq 15, 31)."""


def displacement(d_p: float, r: float, angle: float, z: int = Z_PISTONS) -> float:
    """Geometric displacement [m^3/rev] of a swash-plate unit (MODEL.md section 3).

    Parameters
    ----------
    d_p : float
        Piston diameter [m].
    r : float
        Pitch radius R [m].
    angle : float
        Swash angle [rad].
    z : int
        Pistons.

    Returns
    -------
    float
        z (pi d^2 / 4) 2 R tan(angle) [m^3/rev].

    Examples
    --------
    >>> round(displacement(17.74e-3, 33.9e-3, 18 * DEG) / CC, 1)
    49.0
    """
    return z * math.pi * d_p ** 2 / 4.0 * 2.0 * r * math.tan(angle)


def _check_consistency(v: dict) -> None:
    """Relations between parameters that single ranges cannot express."""
    pairs = (("motor_coulomb_torque", "motor_breakaway_torque"),
             ("slipper_inner_radius", "slipper_outer_radius"),
             ("solenoid_threshold_current", "solenoid_full_current"))
    for lo, hi in pairs:
        if v[lo] > v[hi]:
            raise ValueError(f"parameter {lo} = {v[lo]:g} must not exceed {hi} = {v[hi]:g}")
    half_port = 0.5 * v["cylinder_port_width"]
    h = kidney_half_span(half_port, v["notch_length"], v["plate_lap"])
    if h <= half_port:
        raise ValueError("valve plate: cylinder_port_width, notch_length and plate_lap leave "
                         f"a kidney half-span of {h / DEG:.1f} deg, shorter than the port")
