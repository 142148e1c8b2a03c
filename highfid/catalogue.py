"""The parameter catalogue: every ``Params`` field with its value, unit, allowed range,
description and the equation of the paper (or the section of MODEL.md) it enters.

``hst params show`` prints it; ``rows(params)`` is the same as data. Equation numbers
are the paper's (Ayyasamy et al., the source paper in ``shared/reference``); "M2.k" is
item k of MODEL.md section 2, "M4" its scenarios.
"""
from __future__ import annotations

from .params import NAMES, SPECS, Params, group_of

_LEAK = "M2.1 leakage pi d h^3 / (12 mu L)"
_PLATE = "M2.1 valve-plate area A_i(theta), eq 3"
_FRICTION = "eq 32 (M2.4 friction torque)"
EQUATIONS: dict[str, str] = {
    "fluid_density": "eq 3", "bulk_modulus": "2.1.1 dp/dt = B/V (...), 2.4",
    "viscosity": f"{_LEAK}; eq 24", "air_fraction": "M2.8 effective bulk modulus",
    "orifice_cd": "eq 3", "orifice_transition_pressure": "eq 3 (laminar transition, M2.1)",
    "case_pressure": "M2.8 (fixed case pressure)",
    "pump_piston_diameter": "eq 7-8, 10-15", "pump_pitch_radius": "eq 7-8, 10-15",
    "pump_max_swash_angle": "eq 7-8; eq 19 end stops", "pump_dead_volume": "eq 7",
    "pump_piston_clearance": _LEAK, "pump_piston_length": _LEAK,
    "pump_piston_mass": "eq 10-15 (inertia force)", "pump_pivot_offset": "eq 7, 14",
    "pump_plate_index": _PLATE,
    "motor_piston_diameter": "eq 30-31", "motor_pitch_radius": "eq 30-31",
    "motor_swash_angle": "eq 30-31", "motor_dead_volume": "2.2 (as eq 7)",
    "motor_piston_clearance": _LEAK, "motor_piston_length": _LEAK,
    "motor_piston_mass": "eq 26-28 (inertia, centrifugal)", "motor_plate_index": _PLATE,
    "slipper_outer_radius": "eq 24-25", "slipper_inner_radius": "eq 24-25",
    "slipper_film": "eq 24-25", "motor_inertia": "eq 32",
    "motor_coulomb_torque": _FRICTION, "motor_breakaway_torque": _FRICTION,
    "motor_stribeck_speed": _FRICTION, "motor_viscous_friction": _FRICTION,
    "motor_bristle_stiffness": _FRICTION, "motor_bristle_damping": _FRICTION,
    "kidney_area": _PLATE, "cylinder_port_width": _PLATE, "notch_length": _PLATE,
    "notch_area": _PLATE, "plate_lap": _PLATE,
    "servo_area": "eq 16", "servo_arm": "eq 19 (alpha = x / arm)",
    "servo_spring_rate": "eq 17", "servo_null_offset": "eq 17 (x_preload)",
    "servo_damping": "eq 18", "servo_mass": "eq 19",
    "servo_dead_volume": "2.1.3 (servo chambers)", "control_orifice_area": "2.1.3, eq 3",
    "solenoid_threshold_current": "2.1.3 (spool travel)",
    "solenoid_full_current": "2.1.3 (spool travel)", "stroke_current": "M4 (scenarios)",
    "end_stop_stiffness": "eq 19 end stops (M2.3)", "end_stop_damping": "eq 19 end stops (M2.3)",
    "charge_displacement": "table 3, M2.5", "charge_relief_pressure": "table 3, M2.5",
    "charge_relief_gradient": "M2.5", "charge_volume": "M2.5 (charge node)",
    "check_cracking_pressure": "M2.5", "check_open_band": "M2.5", "check_area": "M2.5, eq 3",
    "ipor_pressure": "table 3, M2.6", "ipor_gradient": "M2.6",
    "shuttle_shift_pressure": "table 3, M2.7", "shuttle_band": "M2.7",
    "flushing_area": "M2.7, eq 3", "line_volume": "2.4, M2.8",
    "pump_speed_rpm": "M4 (operating point)", "load_pressure_psi": "M4 (operating point)",
}
"""Where each parameter enters the model: the paper's equation or section, or MODEL.md."""

if set(EQUATIONS) != set(NAMES):      # a new Params field needs its catalogue entry
    raise ImportError("highfid.catalogue.EQUATIONS does not cover Params: "
                      f"{sorted(set(NAMES) ^ set(EQUATIONS))}")


def rows(params: Params | None = None) -> list[dict]:
    """One row per field: name, group, value (of ``params``, default the calibrated
    nominal), nominal, unit, lo, hi, description, equation."""
    params = params if params is not None else Params.nominal()
    return [{"name": s.name, "group": group_of(s.name), "value": getattr(params, s.name),
             "nominal": s.nominal, "unit": s.unit, "lo": s.lo, "hi": s.hi,
             "description": s.doc, "equation": EQUATIONS[s.name]} for s in SPECS]


def format_table(table: list[dict], changed: set[str] = frozenset()) -> str:
    """The catalogue as text, one section per group; ``*`` marks the ``changed`` fields."""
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
