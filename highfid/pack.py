"""The parameters as the compiled kernels read them: ``pack`` flattens ``Params`` (and the
numerical ``smooth.SmoothingScales``) into one float array, SI, with the derived values
the equations use computed once; ``K_<NAME>`` is the index of entry ``<name>``.

Entries named as a ``Params`` field hold that field as it is; the others are derived
(``DERIVED``, computed in ``pack``) or a smoothing scale (``smooth_<field>``). The
order of ``PACKED`` is the array's layout; it is checked against the ``K_*`` constants
and the ``Params`` fields when this module is imported.
"""
import math
from dataclasses import fields

import numpy as np

from .motor import slipper_drag_force
from .params import SPECS, Params
from .piston import bore_leakage_conductance
from .smooth import SMOOTHING, SmoothingScales
from .valve_plate import kidney_half_span

PACKED = (
    "bulk_modulus", "air_fraction", "orifice_flow_coefficient",
    "orifice_transition_pressure", "case_pressure", "pump_piston_area", "pump_pitch_radius",
    "pump_tan_max_swash", "pump_dead_volume", "pump_bore_conductance", "pump_piston_mass",
    "pump_pivot_offset", "pump_plate_index", "motor_piston_area", "motor_pitch_radius",
    "motor_tan_swash", "motor_dead_volume", "motor_bore_conductance", "motor_piston_mass",
    "motor_plate_index", "slipper_drag_per_speed", "motor_inertia", "motor_coulomb_torque",
    "motor_breakaway_torque", "motor_stribeck_speed", "motor_viscous_friction",
    "motor_bristle_stiffness", "motor_bristle_damping", "kidney_area", "port_half_width",
    "kidney_half_span", "notch_area", "notch_length", "servo_area", "servo_arm",
    "servo_spring_rate", "servo_null_offset", "servo_damping", "servo_mass",
    "servo_dead_volume", "control_orifice_area", "solenoid_threshold_current",
    "solenoid_full_current", "servo_max_stroke", "end_stop_stiffness", "end_stop_damping",
    "charge_displacement", "charge_relief_pressure", "charge_relief_gradient",
    "charge_volume", "check_cracking_pressure", "check_open_band", "check_area",
    "ipor_pressure", "ipor_gradient", "shuttle_shift_pressure", "shuttle_band",
    "flushing_area", "line_volume", "smooth_port_edge_rad", "smooth_motor_speed_rad_s",
    "smooth_bristle_onset", "smooth_spool", "smooth_check_band", "smooth_shuttle_band",
    "smooth_relief_pa", "smooth_end_stop_m", "smooth_vacuum_floor_pa")
"""The packed array's entries, in order."""

DERIVED = ("orifice_flow_coefficient", "pump_piston_area", "pump_tan_max_swash",
           "pump_bore_conductance", "motor_piston_area", "motor_tan_swash",
           "motor_bore_conductance", "slipper_drag_per_speed", "motor_breakaway_torque",
           "port_half_width", "kidney_half_span", "servo_max_stroke")
"""Entries computed from several fields (``pack``); every other entry not starting with
``smooth_`` is the ``Params`` field of its name."""

SMOOTH_PREFIX = "smooth_"
"""Entries ``smooth_<field>`` hold the ``SmoothingScales`` field ``<field>``."""

MIN_BREAKAWAY_TORQUE = 1e-6
"""Floor [N m] of the motor's breakaway torque as packed: a design without one (0 is in
its range) keeps a positive static level in the Stribeck law (``friction``). Far below
any torque of the model (the law's own floor ``friction.G_FLOOR`` is 1e-3 N m)."""

(K_BULK_MODULUS, K_AIR_FRACTION, K_ORIFICE_FLOW_COEFFICIENT, K_ORIFICE_TRANSITION_PRESSURE,
 K_CASE_PRESSURE, K_PUMP_PISTON_AREA, K_PUMP_PITCH_RADIUS, K_PUMP_TAN_MAX_SWASH,
 K_PUMP_DEAD_VOLUME, K_PUMP_BORE_CONDUCTANCE, K_PUMP_PISTON_MASS, K_PUMP_PIVOT_OFFSET,
 K_PUMP_PLATE_INDEX, K_MOTOR_PISTON_AREA, K_MOTOR_PITCH_RADIUS, K_MOTOR_TAN_SWASH,
 K_MOTOR_DEAD_VOLUME, K_MOTOR_BORE_CONDUCTANCE, K_MOTOR_PISTON_MASS, K_MOTOR_PLATE_INDEX,
 K_SLIPPER_DRAG_PER_SPEED, K_MOTOR_INERTIA, K_MOTOR_COULOMB_TORQUE,
 K_MOTOR_BREAKAWAY_TORQUE, K_MOTOR_STRIBECK_SPEED, K_MOTOR_VISCOUS_FRICTION,
 K_MOTOR_BRISTLE_STIFFNESS, K_MOTOR_BRISTLE_DAMPING, K_KIDNEY_AREA, K_PORT_HALF_WIDTH,
 K_KIDNEY_HALF_SPAN, K_NOTCH_AREA, K_NOTCH_LENGTH, K_SERVO_AREA, K_SERVO_ARM,
 K_SERVO_SPRING_RATE, K_SERVO_NULL_OFFSET, K_SERVO_DAMPING, K_SERVO_MASS,
 K_SERVO_DEAD_VOLUME, K_CONTROL_ORIFICE_AREA, K_SOLENOID_THRESHOLD_CURRENT,
 K_SOLENOID_FULL_CURRENT, K_SERVO_MAX_STROKE, K_END_STOP_STIFFNESS, K_END_STOP_DAMPING,
 K_CHARGE_DISPLACEMENT, K_CHARGE_RELIEF_PRESSURE, K_CHARGE_RELIEF_GRADIENT, K_CHARGE_VOLUME,
 K_CHECK_CRACKING_PRESSURE, K_CHECK_OPEN_BAND, K_CHECK_AREA, K_IPOR_PRESSURE,
 K_IPOR_GRADIENT, K_SHUTTLE_SHIFT_PRESSURE, K_SHUTTLE_BAND, K_FLUSHING_AREA, K_LINE_VOLUME,
 K_SMOOTH_PORT_EDGE_RAD, K_SMOOTH_MOTOR_SPEED_RAD_S, K_SMOOTH_BRISTLE_ONSET, K_SMOOTH_SPOOL,
 K_SMOOTH_CHECK_BAND, K_SMOOTH_SHUTTLE_BAND, K_SMOOTH_RELIEF_PA, K_SMOOTH_END_STOP_M,
 K_SMOOTH_VACUUM_FLOOR_PA) = range(len(PACKED))

K = {name: i for i, name in enumerate(PACKED)}


def _check_layout() -> None:
    """The ``K_*`` constants index ``PACKED``, and every entry is a ``Params`` field, a
    derived value or a smoothing scale."""
    g = globals()
    bad = [n for i, n in enumerate(PACKED) if g.get("K_" + n.upper()) != i]
    params = {s.name for s in SPECS}
    scales = {f.name for f in fields(SmoothingScales)}
    unknown = [n for n in PACKED if n not in DERIVED and n not in params
               and not (n.startswith(SMOOTH_PREFIX) and n[len(SMOOTH_PREFIX):] in scales)]
    missing = sorted(scales - {n[len(SMOOTH_PREFIX):] for n in PACKED
                                if n.startswith(SMOOTH_PREFIX)})
    if bad or unknown or missing or len(set(PACKED)) != len(PACKED):
        raise ImportError(f"highfid.pack: the packed layout is inconsistent (index "
                          f"constants off: {bad}; not a field: {unknown}; smoothing "
                          f"scales not packed: {missing})")


_check_layout()


def pack(prm: Params, smoothing: SmoothingScales = SMOOTHING) -> np.ndarray:
    """Flatten ``Params`` into the array the compiled kernels read (SI, derived values),
    with the numerical ``smoothing`` scales (``smooth.SMOOTHING`` unless given)."""
    p = prm
    half_port = 0.5 * p.cylinder_port_width      # the port's half-width [m]
    derived = dict(
        orifice_flow_coefficient=p.orifice_cd * math.sqrt(2.0 / p.fluid_density),
        pump_piston_area=math.pi * p.pump_piston_diameter ** 2 / 4.0,
        pump_tan_max_swash=math.tan(p.pump_max_swash_angle),
        pump_bore_conductance=bore_leakage_conductance(
            p.pump_piston_diameter, p.pump_piston_clearance, p.pump_piston_length,
            p.viscosity),
        motor_piston_area=math.pi * p.motor_piston_diameter ** 2 / 4.0,
        motor_tan_swash=math.tan(p.motor_swash_angle),
        motor_bore_conductance=bore_leakage_conductance(
            p.motor_piston_diameter, p.motor_piston_clearance, p.motor_piston_length,
            p.viscosity),
        # drag force of one slipper per unit sliding speed [N s/m] (its value at 1 m/s)
        slipper_drag_per_speed=slipper_drag_force(
            p.viscosity, 1.0, p.motor_pitch_radius, p.slipper_outer_radius,
            p.slipper_inner_radius, p.slipper_film)[1],
        motor_breakaway_torque=max(p.motor_breakaway_torque, MIN_BREAKAWAY_TORQUE),
        port_half_width=half_port,
        kidney_half_span=kidney_half_span(half_port, p.notch_length, p.plate_lap),
        servo_max_stroke=p.servo_arm * p.pump_max_swash_angle)
    out = np.empty(len(PACKED))
    for i, name in enumerate(PACKED):
        if name in derived:
            out[i] = derived[name]
        elif name.startswith(SMOOTH_PREFIX):
            out[i] = getattr(smoothing, name[len(SMOOTH_PREFIX):])
        else:
            out[i] = getattr(p, name)
    return out
