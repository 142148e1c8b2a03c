"""The parameter table of the HST model: every ``Params`` field's nominal SI value, unit,
allowed range and source, its section, and where it enters the model.

``highfid.params`` builds the ``Params`` class on this table and re-exports its names;
``highfid.design_file`` reads and writes design files against it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .published import circuit_parameter

DEG = math.pi / 180.0
BAR = 1.0e5
PSI = 6894.757293168
RPM = 2.0 * math.pi / 60.0
CC = 1.0e-6

_TABLE3 = {"charge_displacement": circuit_parameter("charge_pump_displacement", "cc/rev") * CC,
           "charge_relief_pressure": circuit_parameter("charge_relief_cracking_pressure",
                                                       "bar") * BAR,
           "ipor_pressure": circuit_parameter("ipor_relief_cracking_pressure", "bar") * BAR,
           "shuttle_shift_pressure": circuit_parameter("shuttle_valve_cracking_pressure",
                                                       "bar") * BAR}
"""The nominal values of the paper's table 3, in SI, from the packaged
``data/circuit_parameters.csv`` (``highfid.published``)."""


@dataclass(frozen=True)
class ParamSpec:
    """Metadata of one parameter: nominal SI value, unit, allowed range, description, and
    where it enters the model (the paper's equation or section, or MODEL.md's).

    Attributes
    ----------
    name : str
        The ``Params`` field.
    nominal : float
        Nominal value, in ``unit``.
    unit : str
        SI unit (or the one the name says).
    lo, hi : float
        The allowed range, in ``unit``.
    doc : str
        What it is.
    equation : str
        Where it enters the model: the paper's equation or section, or MODEL.md's.
    """

    name: str
    nominal: float
    unit: str
    lo: float
    hi: float
    doc: str
    equation: str


_LEAK = "M2.1 leakage pi d h^3 / (12 mu L)"
_PLATE = "M2.1 valve-plate area A_i(theta), eq 3"
_FRICTION = "eq 32 (M2.4 friction torque)"
_S = ParamSpec
SPECS: tuple[ParamSpec, ...] = (
    # --- fluid (MODEL.md section 3: VG46 at 50 C) -------------------------------------
    _S("fluid_density", 870.0, "kg/m^3", 750.0, 1000.0, "oil density (MODEL.md 3)", "eq 3"),
    _S("bulk_modulus", 1.5e9, "Pa", 3.0e8, 3.0e9, "liquid bulk modulus (MODEL.md 3)",
       "2.1.1 dp/dt = B/V (...), 2.4"),
    _S("viscosity", 0.026, "Pa s", 0.004, 0.3, "dynamic viscosity, VG46 at 50 C (MODEL.md 3)",
       f"{_LEAK}; eq 24"),
    _S("air_fraction", 0.002, "-", 0.0, 0.05,
       "free-air volume fraction at atmospheric pressure (entrained air, MODEL.md 2.8)",
       "M2.8 effective bulk modulus"),
    _S("orifice_cd", 0.7, "-", 0.5, 0.9, "discharge coefficient of every orifice (eq 3)", "eq 3"),
    _S("orifice_transition_pressure", 1.0e4, "Pa", 1.0e2, 1.0e5,
       "laminar/turbulent transition of the smoothed orifice law: Re_crit = 100 in a "
       "1 mm notch passage gives dp_t = rho (Re mu / (rho D))^2 / (2 Cd^2) ~ 0.1 bar",
       "eq 3 (laminar transition, M2.1)"),
    _S("case_pressure", 1.01325e5, "Pa", 0.9e5, 5.0e5, "case (drain) pressure, absolute",
       "M2.8 (fixed case pressure)"),
    # --- pump rotating group (49 cc/rev, 9 pistons, 18 deg) ---------------------------
    _S("pump_piston_diameter", 17.74e-3, "m", 10e-3, 25e-3, "piston diameter (MODEL.md 3)",
       "eq 7-8, 10-15"),
    _S("pump_pitch_radius", 33.9e-3, "m", 20e-3, 50e-3, "piston pitch radius R (MODEL.md 3)",
       "eq 7-8, 10-15"),
    _S("pump_max_swash_angle", 18.0 * DEG, "rad", 10.0 * DEG, 21.0 * DEG,
       "maximum swash angle (MODEL.md 3)", "eq 7-8; eq 19 end stops"),
    _S("pump_dead_volume", 2.5e-6, "m^3", 0.5e-6, 8e-6, "dead volume per chamber (MODEL.md 3)",
       "eq 7"),
    _S("pump_piston_clearance", 12e-6, "m", 4e-6, 30e-6, "radial piston-bore clearance", _LEAK),
    _S("pump_piston_length", 25e-3, "m", 10e-3, 50e-3, "engaged piston length in its bore", _LEAK),
    _S("pump_piston_mass", 0.08, "kg", 0.02, 0.3, "piston plus slipper mass",
       "eq 10-15 (inertia force)"),
    _S("pump_pivot_offset", 0.0, "m", -5e-3, 5e-3, "swash pivot offset e (eq 7, 14)", "eq 7, 14"),
    _S("pump_plate_index", 0.0, "rad", -6.0 * DEG, 6.0 * DEG,
       "valve-plate indexing (timing) angle, positive in the sense of rotation", _PLATE),
    # --- motor rotating group ---------------------------------------------------------
    _S("motor_piston_diameter", 17.74e-3, "m", 10e-3, 25e-3, "piston diameter (MODEL.md 3)",
       "eq 30-31"),
    _S("motor_pitch_radius", 33.9e-3, "m", 20e-3, 50e-3, "pitch radius R (MODEL.md 3)", "eq 30-31"),
    _S("motor_swash_angle", 18.0 * DEG, "rad", 10.0 * DEG, 21.0 * DEG, "fixed swash angle beta",
       "eq 30-31"),
    _S("motor_dead_volume", 2.5e-6, "m^3", 0.5e-6, 8e-6, "dead volume per chamber",
       "2.2 (as eq 7)"),
    _S("motor_piston_clearance", 12e-6, "m", 4e-6, 30e-6, "radial piston-bore clearance", _LEAK),
    _S("motor_piston_length", 25e-3, "m", 10e-3, 50e-3, "engaged piston length", _LEAK),
    _S("motor_piston_mass", 0.08, "kg", 0.02, 0.3, "piston plus slipper mass",
       "eq 26-28 (inertia, centrifugal)"),
    _S("motor_plate_index", 0.0, "rad", -6.0 * DEG, 6.0 * DEG, "motor valve-plate indexing",
       _PLATE),
    _S("slipper_outer_radius", 10.8e-3, "m", 5e-3, 20e-3, "slipper land outer radius (eq 24)",
       "eq 24-25"),
    _S("slipper_inner_radius", 6.2e-3, "m", 2e-3, 15e-3, "slipper land inner radius (eq 24)",
       "eq 24-25"),
    _S("slipper_film", 8e-6, "m", 2e-6, 30e-6, "slipper film thickness h_g (eq 24, paper)",
       "eq 24-25"),
    _S("motor_inertia", 0.25, "kg m^2", 0.01, 10.0, "motor plus flywheel inertia J (eq 32)",
       "eq 32"),
    _S("motor_coulomb_torque", 1.5, "N m", 0.0, 20.0, "motor Coulomb friction torque", _FRICTION),
    _S("motor_breakaway_torque", 2.5, "N m", 0.0, 40.0,
       "motor static (breakaway) friction torque, >= the Coulomb torque", _FRICTION),
    _S("motor_stribeck_speed", 1.0, "rad/s", 0.01, 20.0, "Stribeck speed of the motor friction",
       _FRICTION),
    _S("motor_viscous_friction", 0.02, "N m s/rad", 0.0, 0.2, "viscous shaft friction", _FRICTION),
    _S("motor_bristle_stiffness", 2.0e3, "N m/rad", 1e2, 1e5, "LuGre presliding stiffness",
       _FRICTION),
    _S("motor_bristle_damping", 30.0, "N m s/rad", 0.0, 1e3, "LuGre micro-damping", _FRICTION),
    # --- valve plates (same design on both units) -------------------------------------
    _S("kidney_area", 119e-6, "m^2", 50e-6, 250e-6, "full kidney port area (MODEL.md 3)", _PLATE),
    _S("cylinder_port_width", 30.0 * DEG, "rad", 15.0 * DEG, 45.0 * DEG,
       "angular width of the cylinder (barrel) port", _PLATE),
    _S("notch_length", 10.0 * DEG, "rad", 2.0 * DEG, 20.0 * DEG, "relief notch length", _PLATE),
    _S("notch_area", 4e-6, "m^2", 0.5e-6, 20e-6, "relief notch area at its root", _PLATE),
    _S("plate_lap", 0.0, "rad", -3.0 * DEG, 6.0 * DEG,
       "extra lap at the dead centres (0: ideal timing, > 0 trapped, < 0 underlap)", _PLATE),
    # --- swash control (2.1.3) --------------------------------------------------------
    _S("servo_area", 1.59e-3, "m^2", 3e-4, 4e-3, "servo piston area A_s (eq 16), 45 mm bore",
       "eq 16"),
    _S("servo_arm", 0.08, "m", 0.03, 0.15, "linkage arm: alpha = x / arm",
       "eq 19 (alpha = x / arm)"),
    _S("servo_spring_rate", 6.0e4, "N/m", 5e3, 2e5, "centring spring rate K (eq 17)", "eq 17"),
    _S("servo_null_offset", 50e-6, "m", -1e-3, 1e-3,
       "mechanical null of the centring spring: the servo position where its force "
       "vanishes, from the zero-displacement swash position (eq 17: -x_preload); an "
       "assembly tolerance (50 um, 0.2 % of the servo stroke, before calibration)",
       "eq 17 (x_preload)"),
    _S("servo_damping", 2000.0, "N s/m", 0.0, 1e4, "viscous damping c (eq 18)", "eq 18"),
    _S("servo_mass", 1.4, "kg", 0.1, 10.0, "servo piston plus swash inertia seen at the arm",
       "eq 19"),
    _S("servo_dead_volume", 10e-6, "m^3", 1e-6, 1e-4,
       "servo chamber dead volume (at its end of travel)", "2.1.3 (servo chambers)"),
    _S("control_orifice_area", 6.0e-6, "m^2", 0.2e-6, 10e-6, "4-way valve metering area",
       "2.1.3, eq 3"),
    _S("solenoid_threshold_current", 0.4, "A", 0.0, 1.0, "current where the spool starts",
       "2.1.3 (spool travel)"),
    _S("solenoid_full_current", 1.2, "A", 0.5, 3.0, "current for full spool travel",
       "2.1.3 (spool travel)"),
    _S("stroke_current", 1.2, "A", 0.0, 3.0, "solenoid current of a full-stroke command",
       "M4 (scenarios)"),
    _S("end_stop_stiffness", 5.0e7, "N/m", 1e6, 1e9, "servo end-stop stiffness",
       "eq 19 end stops (M2.3)"),
    _S("end_stop_damping", 2.0e3, "N s/m", 0.0, 1e5, "servo end-stop damping",
       "eq 19 end stops (M2.3)"),
    # --- charge circuit and valves (table 3) ------------------------------------------
    _S("charge_displacement", _TABLE3["charge_displacement"], "m^3/rev", 4 * CC, 30 * CC,
       "charge pump (table 3)",
       "table 3, M2.5"),
    _S("charge_relief_pressure", _TABLE3["charge_relief_pressure"], "Pa", 8 * BAR, 30 * BAR,
       "charge relief cracking pressure over case (table 3)", "table 3, M2.5"),
    _S("charge_relief_gradient", 3.4e-9, "m^3/(s Pa)", 1e-10, 1e-7,
       "charge relief gradient: 41 L/min over 2 bar override", "M2.5"),
    _S("charge_volume", 0.1e-3, "m^3", 0.01e-3, 1e-3, "charge node volume", "M2.5 (charge node)"),
    _S("check_cracking_pressure", 0.3 * BAR, "Pa", 0.0, 3 * BAR, "check valve cracking pressure",
       "M2.5"),
    _S("check_open_band", 0.5 * BAR, "Pa", 0.05 * BAR, 5 * BAR, "check valve opening band", "M2.5"),
    _S("check_area", 50e-6, "m^2", 5e-6, 200e-6, "check valve full area", "M2.5, eq 3"),
    _S("ipor_pressure", _TABLE3["ipor_pressure"], "Pa", 100 * BAR, 450 * BAR,
       "IPOR relief cracking pressure over case (table 3)", "table 3, M2.6"),
    _S("ipor_gradient", 1.0e-9, "m^3/(s Pa)", 1e-11, 1e-7, "IPOR gradient: 60 L/min over 10 bar",
       "M2.6"),
    _S("shuttle_shift_pressure", _TABLE3["shuttle_shift_pressure"], "Pa", 2 * BAR, 30 * BAR,
       "shuttle shift (table 3)",
       "table 3, M2.7"),
    _S("shuttle_band", 2.0 * BAR, "Pa", 0.2 * BAR, 10 * BAR, "pressure band of full shift", "M2.7"),
    _S("flushing_area", 2.8e-6, "m^2", 0.0, 20e-6, "loop-flushing orifice: ~7 L/min at 15 bar",
       "M2.7, eq 3"),
    _S("line_volume", 0.5e-3, "m^3", 0.05e-3, 5e-3, "lumped volume of each side (MODEL.md 3)",
       "2.4, M2.8"),
    # --- operating point of the scenarios (MODEL.md section 4) ------------------------
    _S("pump_speed_rpm", 1525.0, "rpm", 300.0, 3600.0, "pump shaft speed", "M4 (operating point)"),
    _S("load_pressure_psi", 1000.0, "psi", 0.0, 4500.0, "loop pressure set by the motor load",
       "M4 (operating point)"),
)
GROUPS: tuple[tuple[str, str], ...] = (
    ("fluid", "fluid_density"), ("pump", "pump_piston_diameter"),
    ("motor", "motor_piston_diameter"), ("valve_plate", "kidney_area"),
    ("swash_control", "servo_area"), ("charge_and_valves", "charge_displacement"),
    ("operating_point", "pump_speed_rpm"))
"""The sections of the table above: (group, its first field), in the table's order."""
_BY_NAME = {s.name: s for s in SPECS}
NAMES: tuple[str, ...] = tuple(s.name for s in SPECS)
EQUATIONS: dict[str, str] = {s.name: s.equation for s in SPECS}
"""Where each parameter enters the model (``ParamSpec.equation`` by name)."""


def spec(name: str) -> ParamSpec:
    """The ``ParamSpec`` of ``name``; unknown names raise ``ValueError`` with the choices.

    Parameters
    ----------
    name : str
        A ``Params`` field.

    Returns
    -------
    ParamSpec
        Its spec.

    Raises
    ------
    ValueError
        ``name`` is not a field (similar names listed).
    """
    try:
        return _BY_NAME[name]
    except KeyError:
        close = [n for n in NAMES if name.split("_")[0] in n][:6]
        hint = f"; similar: {', '.join(close)}" if close else ""
        raise ValueError(f"unknown parameter {name!r}{hint}") from None


def group_of(name: str) -> str:
    """The section of ``GROUPS`` that holds ``name`` (``fluid``, ``pump``, ...).

    Parameters
    ----------
    name : str
        A ``Params`` field.

    Returns
    -------
    str
        Its group.

    Examples
    --------
    >>> group_of("notch_length"), group_of("pump_speed_rpm")
    ('valve_plate', 'operating_point')
    """
    index = NAMES.index(spec(name).name)
    return [g for g, first in GROUPS if NAMES.index(first) <= index][-1]


class ParameterError(ValueError):
    """A bad argument of a library function, in the library's words: the parameter's name
    (as the function spells it), its value and what is allowed.

    Parameters
    ----------
    parameter : str
        The name of the parameter, e.g. ``"batch_size"``.
    detail : str
        The rest of the message: the value and the allowed range, e.g.
        ``"= 0 is out of range: an integer in [1, 100000]"``.

    Notes
    -----
    A command line that passes its options to the function names its own option instead
    (``named``), so the user reads the flag they typed.

    >>> exc = ParameterError("batch_size", "= 0 is out of range: an integer in [1, 100000]")
    >>> str(exc)
    'batch_size = 0 is out of range: an integer in [1, 100000]'
    >>> exc.named("--batch-size")
    '--batch-size = 0 is out of range: an integer in [1, 100000]'
    """

    def __init__(self, parameter: str, detail: str):
        super().__init__(f"{parameter} {detail}")
        self.parameter = parameter
        self.detail = detail

    def named(self, name: str) -> str:
        """The message with ``name`` (a command-line flag) in place of the parameter.

        Parameters
        ----------
        name : str
            What the caller calls the parameter, e.g. ``"--batch-size"``.

        Returns
        -------
        str
            ``"<name> <detail>"``.
        """
        return f"{name} {self.detail}"


def number_in_range(what: str, value, lo: float, hi: float, unit: str = "",
                    slack: float = 0.0, where: str = "") -> float:
    """``value`` as a float in [lo, hi] (widened by ``slack``); otherwise a ValueError that
    names ``what``, the value and the allowed range in ``unit`` (``where``: what the range
    is, appended to the out-of-range message).

    Parameters
    ----------
    what : str
        The value's name in the message.
    value : object
        The value.
    lo, hi : float
        The allowed range.
    unit : str
        Its unit, for the message.
    slack : float
        How far outside [lo, hi] still passes.
    where : str
        What the range is, appended to the message.

    Returns
    -------
    float
        ``value`` as a float.

    Raises
    ------
    ValueError
        Not a number, not finite, or out of range.
    """
    u = f" {unit}" if unit else ""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} = {value!r} is not a number (allowed [{lo:g}, {hi:g}]{u})") \
            from None
    if not math.isfinite(v):
        raise ValueError(f"{what} = {v} is not finite (allowed [{lo:g}, {hi:g}]{u})")
    if not (lo - slack <= v <= hi + slack):
        raise ValueError(f"{what} = {v:g}{u} is out of range [{lo:g}, {hi:g}]{u}{where}")
    return v


def check_value(name: str, value) -> float:
    """Validate one value against its spec and return it as float.

    Parameters
    ----------
    name : str
        A ``Params`` field.
    value : object
        Its value.

    Returns
    -------
    float
        The value as a float.

    Raises
    ------
    ValueError
        An unknown field or a value outside its range.
    """
    s = spec(name)
    return number_in_range(f"parameter {name}", value, s.lo, s.hi, s.unit)


