"""Every physical parameter of the HST model: SI value, unit, allowed range, source.

``Params`` is an immutable set of values over the table below. ``Params.nominal()`` is
the design of MODEL.md section 3 (table 3 of the paper plus a sized 49 cc/rev, 9-piston,
18 deg rotating group), with the calibrated values of ``data/calibration.json`` when that
file exists (written by ``highfid.calibration``). Names carry their unit when it is not
SI (``pump_speed_rpm``, ``load_pressure_psi``); everything else is SI, angles in rad,
pressures in Pa (absolute only where the name says so).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from importlib import resources
from typing import Iterator

DEG = math.pi / 180.0
BAR = 1.0e5
PSI = 6894.757293168
RPM = 2.0 * math.pi / 60.0
CC = 1.0e-6


@dataclass(frozen=True)
class ParamSpec:
    """Metadata of one parameter: nominal SI value, unit, allowed range, description."""

    name: str
    nominal: float
    unit: str
    lo: float
    hi: float
    doc: str


_S = ParamSpec
SPECS: tuple[ParamSpec, ...] = (
    # --- fluid (MODEL.md section 3: VG46 at 50 C) -------------------------------------
    _S("fluid_density", 870.0, "kg/m^3", 750.0, 1000.0, "oil density (MODEL.md 3)"),
    _S("bulk_modulus", 1.5e9, "Pa", 3.0e8, 3.0e9, "liquid bulk modulus (MODEL.md 3)"),
    _S("viscosity", 0.026, "Pa s", 0.004, 0.3, "dynamic viscosity, VG46 at 50 C (MODEL.md 3)"),
    _S("air_fraction", 0.002, "-", 0.0, 0.05,
       "free-air volume fraction at atmospheric pressure (entrained air, MODEL.md 2.8)"),
    _S("orifice_cd", 0.7, "-", 0.5, 0.9, "discharge coefficient of every orifice (eq 3)"),
    _S("orifice_transition_pressure", 1.0e4, "Pa", 1.0e2, 1.0e5,
       "laminar/turbulent transition of the smoothed orifice law: Re_crit = 100 in a "
       "1 mm notch passage gives dp_t = rho (Re mu / (rho D))^2 / (2 Cd^2) ~ 0.1 bar"),
    _S("case_pressure", 1.01325e5, "Pa", 0.9e5, 5.0e5, "case (drain) pressure, absolute"),
    # --- pump rotating group (49 cc/rev, 9 pistons, 18 deg) ---------------------------
    _S("pump_piston_diameter", 17.74e-3, "m", 10e-3, 25e-3, "piston diameter (MODEL.md 3)"),
    _S("pump_pitch_radius", 33.9e-3, "m", 20e-3, 50e-3, "piston pitch radius R (MODEL.md 3)"),
    _S("pump_max_swash_angle", 18.0 * DEG, "rad", 10.0 * DEG, 21.0 * DEG,
       "maximum swash angle (MODEL.md 3)"),
    _S("pump_dead_volume", 2.5e-6, "m^3", 0.5e-6, 8e-6, "dead volume per chamber (MODEL.md 3)"),
    _S("pump_piston_clearance", 12e-6, "m", 4e-6, 30e-6, "radial piston-bore clearance"),
    _S("pump_piston_length", 25e-3, "m", 10e-3, 50e-3, "engaged piston length in its bore"),
    _S("pump_piston_mass", 0.08, "kg", 0.02, 0.3, "piston plus slipper mass"),
    _S("pump_pivot_offset", 0.0, "m", -5e-3, 5e-3, "swash pivot offset e (eq 7, 14)"),
    _S("pump_plate_index", 0.0, "rad", -6.0 * DEG, 6.0 * DEG,
       "valve-plate indexing (timing) angle, positive in the sense of rotation"),
    # --- motor rotating group ---------------------------------------------------------
    _S("motor_piston_diameter", 17.74e-3, "m", 10e-3, 25e-3, "piston diameter (MODEL.md 3)"),
    _S("motor_pitch_radius", 33.9e-3, "m", 20e-3, 50e-3, "pitch radius R (MODEL.md 3)"),
    _S("motor_swash_angle", 18.0 * DEG, "rad", 10.0 * DEG, 21.0 * DEG, "fixed swash angle beta"),
    _S("motor_dead_volume", 2.5e-6, "m^3", 0.5e-6, 8e-6, "dead volume per chamber"),
    _S("motor_piston_clearance", 12e-6, "m", 4e-6, 30e-6, "radial piston-bore clearance"),
    _S("motor_piston_length", 25e-3, "m", 10e-3, 50e-3, "engaged piston length"),
    _S("motor_piston_mass", 0.08, "kg", 0.02, 0.3, "piston plus slipper mass"),
    _S("motor_plate_index", 0.0, "rad", -6.0 * DEG, 6.0 * DEG, "motor valve-plate indexing"),
    _S("slipper_outer_radius", 10.8e-3, "m", 5e-3, 20e-3, "slipper land outer radius (eq 24)"),
    _S("slipper_inner_radius", 6.2e-3, "m", 2e-3, 15e-3, "slipper land inner radius (eq 24)"),
    _S("slipper_film", 8e-6, "m", 2e-6, 30e-6, "slipper film thickness h_g (eq 24, paper)"),
    _S("motor_inertia", 0.25, "kg m^2", 0.01, 10.0, "motor plus flywheel inertia J (eq 32)"),
    _S("motor_coulomb_torque", 1.5, "N m", 0.0, 20.0, "motor Coulomb friction torque"),
    _S("motor_breakaway_torque", 2.5, "N m", 0.0, 40.0,
       "motor static (breakaway) friction torque, >= the Coulomb torque"),
    _S("motor_stribeck_speed", 1.0, "rad/s", 0.01, 20.0, "Stribeck speed of the motor friction"),
    _S("motor_viscous_friction", 0.02, "N m s/rad", 0.0, 0.2, "viscous shaft friction"),
    _S("motor_bristle_stiffness", 2.0e3, "N m/rad", 1e2, 1e5, "LuGre presliding stiffness"),
    _S("motor_bristle_damping", 30.0, "N m s/rad", 0.0, 1e3, "LuGre micro-damping"),
    # --- valve plates (same design on both units) -------------------------------------
    _S("kidney_area", 119e-6, "m^2", 50e-6, 250e-6, "full kidney port area (MODEL.md 3)"),
    _S("cylinder_port_width", 30.0 * DEG, "rad", 15.0 * DEG, 45.0 * DEG,
       "angular width of the cylinder (barrel) port"),
    _S("notch_length", 10.0 * DEG, "rad", 2.0 * DEG, 20.0 * DEG, "relief notch length"),
    _S("notch_area", 4e-6, "m^2", 0.5e-6, 20e-6, "relief notch area at its root"),
    _S("plate_lap", 0.0, "rad", -3.0 * DEG, 6.0 * DEG,
       "extra lap at the dead centres (0: ideal timing, > 0 trapped, < 0 underlap)"),
    # --- swash control (2.1.3) --------------------------------------------------------
    _S("servo_area", 1.59e-3, "m^2", 3e-4, 4e-3, "servo piston area A_s (eq 16), 45 mm bore"),
    _S("servo_arm", 0.08, "m", 0.03, 0.15, "linkage arm: alpha = x / arm"),
    _S("servo_spring_rate", 6.0e4, "N/m", 5e3, 2e5, "centring spring rate K (eq 17)"),
    _S("servo_null_offset", 50e-6, "m", -1e-3, 1e-3,
       "mechanical null of the centring spring: the servo position where its force "
       "vanishes, from the zero-displacement swash position (eq 17: -x_preload); an "
       "assembly tolerance (50 um, 0.2 % of the servo stroke, before calibration)"),
    _S("servo_damping", 2000.0, "N s/m", 0.0, 1e4, "viscous damping c (eq 18)"),
    _S("servo_mass", 1.4, "kg", 0.1, 10.0, "servo piston plus swash inertia seen at the arm"),
    _S("servo_dead_volume", 10e-6, "m^3", 1e-6, 1e-4, "servo chamber dead volume (at its end of travel)"),
    _S("control_orifice_area", 6.0e-6, "m^2", 0.2e-6, 10e-6, "4-way valve metering area"),
    _S("solenoid_threshold_current", 0.4, "A", 0.0, 1.0, "current where the spool starts"),
    _S("solenoid_full_current", 1.2, "A", 0.5, 3.0, "current for full spool travel"),
    _S("stroke_current", 1.2, "A", 0.0, 3.0, "solenoid current of a full-stroke command"),
    _S("end_stop_stiffness", 5.0e7, "N/m", 1e6, 1e9, "servo end-stop stiffness"),
    _S("end_stop_damping", 2.0e3, "N s/m", 0.0, 1e5, "servo end-stop damping"),
    # --- charge circuit and valves (table 3) ------------------------------------------
    _S("charge_displacement", 13.8 * CC, "m^3/rev", 4 * CC, 30 * CC, "charge pump (table 3)"),
    _S("charge_relief_pressure", 16.0 * BAR, "Pa", 8 * BAR, 30 * BAR,
       "charge relief cracking pressure over case (table 3)"),
    _S("charge_relief_gradient", 3.4e-9, "m^3/(s Pa)", 1e-10, 1e-7,
       "charge relief gradient: 41 L/min over 2 bar override"),
    _S("charge_volume", 0.1e-3, "m^3", 0.01e-3, 1e-3, "charge node volume"),
    _S("check_cracking_pressure", 0.3 * BAR, "Pa", 0.0, 3 * BAR, "check valve cracking pressure"),
    _S("check_open_band", 0.5 * BAR, "Pa", 0.05 * BAR, 5 * BAR, "check valve opening band"),
    _S("check_area", 50e-6, "m^2", 5e-6, 200e-6, "check valve full area"),
    _S("ipor_pressure", 320.0 * BAR, "Pa", 100 * BAR, 450 * BAR,
       "IPOR relief cracking pressure over case (table 3)"),
    _S("ipor_gradient", 1.0e-9, "m^3/(s Pa)", 1e-11, 1e-7, "IPOR gradient: 60 L/min over 10 bar"),
    _S("shuttle_shift_pressure", 10.0 * BAR, "Pa", 2 * BAR, 30 * BAR, "shuttle shift (table 3)"),
    _S("shuttle_band", 2.0 * BAR, "Pa", 0.2 * BAR, 10 * BAR, "pressure band of full shift"),
    _S("flushing_area", 2.8e-6, "m^2", 0.0, 20e-6, "loop-flushing orifice: ~7 L/min at 15 bar"),
    _S("line_volume", 0.5e-3, "m^3", 0.05e-3, 5e-3, "lumped volume of each side (MODEL.md 3)"),
    # --- operating point of the scenarios (MODEL.md section 4) ------------------------
    _S("pump_speed_rpm", 1525.0, "rpm", 300.0, 3600.0, "pump shaft speed"),
    _S("load_pressure_psi", 1000.0, "psi", 0.0, 4500.0, "loop pressure set by the motor load"),
)
GROUPS: tuple[tuple[str, str], ...] = (
    ("fluid", "fluid_density"), ("pump", "pump_piston_diameter"),
    ("motor", "motor_piston_diameter"), ("valve_plate", "kidney_area"),
    ("swash_control", "servo_area"), ("charge_and_valves", "charge_displacement"),
    ("operating_point", "pump_speed_rpm"))
"""The sections of the table above: (group, its first field), in the table's order."""
_BY_NAME = {s.name: s for s in SPECS}
NAMES: tuple[str, ...] = tuple(s.name for s in SPECS)


def spec(name: str) -> ParamSpec:
    """The ``ParamSpec`` of ``name``; unknown names raise ``ValueError`` with the choices."""
    try:
        return _BY_NAME[name]
    except KeyError:
        close = [n for n in NAMES if name.split("_")[0] in n][:6]
        hint = f"; similar: {', '.join(close)}" if close else ""
        raise ValueError(f"unknown parameter {name!r}{hint}") from None


def group_of(name: str) -> str:
    """The section of ``GROUPS`` that holds ``name`` (``fluid``, ``pump``, ...).

    >>> group_of("notch_length"), group_of("pump_speed_rpm")
    ('valve_plate', 'operating_point')
    """
    index = NAMES.index(spec(name).name)
    return [g for g, first in GROUPS if NAMES.index(first) <= index][-1]


def check_value(name: str, value) -> float:
    """Validate one value against its spec and return it as float."""
    s = spec(name)
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"parameter {name} = {value!r} is not a number "
                         f"(allowed [{s.lo:g}, {s.hi:g}] {s.unit})") from None
    if not math.isfinite(v):
        raise ValueError(f"parameter {name} = {v} is not finite "
                         f"(allowed [{s.lo:g}, {s.hi:g}] {s.unit})")
    if not (s.lo <= v <= s.hi):
        raise ValueError(f"parameter {name} = {v:g} {s.unit} is out of range "
                         f"[{s.lo:g}, {s.hi:g}] {s.unit}")
    return v


CALIBRATION_FILE = "calibration.json"


def load_calibration() -> dict:
    """The calibration record of ``data/calibration.json`` ({} when there is none)."""
    try:
        text = resources.files("highfid").joinpath("data", CALIBRATION_FILE).read_text()
    except (FileNotFoundError, OSError):
        return {}
    return json.loads(text)


class Params:
    """An immutable, validated set of physical parameters (SI unless the name says)."""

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
        """MODEL.md section 3 nominal design, with the calibrated values if present."""
        fitted = load_calibration().get("fitted", {}) if calibrated else {}
        return cls({k: v["value"] for k, v in fitted.items()})

    @classmethod
    def from_toml(cls, path, base: "Params | None" = None) -> "Params":
        """The design of a TOML design file (``highfid.design_file``): ``base`` (default
        the calibrated nominal) with the file's fields."""
        from . import design_file
        return design_file.load(path, base)

    def to_toml(self, path, name: str = "design") -> None:
        """Write this design as a commented design file (reads back identical)."""
        from . import design_file
        design_file.write(self, path, name)

    def replace(self, **changes) -> "Params":
        """A copy with ``changes`` applied (validated)."""
        return Params(self._v, **changes)

    def to_dict(self) -> dict[str, float]:
        return dict(self._v)

    def __getattr__(self, name):
        try:
            return self._v[name]
        except KeyError:
            raise AttributeError(name) from None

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
        """Full-stroke pump displacement [m^3/rev]: z (pi d^2/4) 2 R tan(alpha_max)."""
        return displacement(self.pump_piston_diameter, self.pump_pitch_radius,
                            self.pump_max_swash_angle)

    @property
    def motor_displacement(self) -> float:
        """Motor displacement [m^3/rev]: z (pi d^2/4) 2 R tan(beta)."""
        return displacement(self.motor_piston_diameter, self.motor_pitch_radius,
                            self.motor_swash_angle)


Z_PISTONS = 9
"""Pistons per unit (paper eq 15, 31)."""


def displacement(d_p: float, r: float, angle: float, z: int = Z_PISTONS) -> float:
    """Geometric displacement [m^3/rev] of a swash-plate unit (MODEL.md section 3).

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
    h = 0.5 * math.pi - 0.5 * v["cylinder_port_width"] - v["notch_length"] - v["plate_lap"]
    if h <= 0.5 * v["cylinder_port_width"]:
        raise ValueError("valve plate: cylinder_port_width, notch_length and plate_lap leave "
                         f"a kidney half-span of {h / DEG:.1f} deg, shorter than the port")
