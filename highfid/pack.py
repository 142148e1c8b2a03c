"""The parameters as the compiled kernels read them: ``pack`` flattens ``Params`` (and the
numerical ``smooth.SmoothingScales``) into one float array, SI, with the derived values
the equations use computed once; ``K.<NAME>`` is the index of entry ``<name>``.

The layout ``PACKED`` is generated from three declarations, in this order:

* every ``Params`` field (``specs.SPECS``), as it is, unless ``DERIVED`` holds an entry
  of its name, which replaces it (the motor's breakaway torque, floored);
* the other ``DERIVED`` entries, each computed from several fields;
* every ``SmoothingScales`` field ``<field>``, as ``smooth_<field>``.

``K`` is generated from ``PACKED``; both are checked when this module is imported. In
compiled code ``P[K.NAME]`` reads the entry at a constant index: numba freezes the
module attributes it reads as globals when it compiles (and ``_numba_cache`` keys the
compiled code by every source of ``highfid``, so a changed layout recompiles).
"""
import math
import types
from dataclasses import fields

import numpy as np

from .motor import slipper_drag_force
from .params import NAMES, Params
from .piston import bore_leakage_conductance
from .smooth import SMOOTHING, SmoothingScales
from .valve_plate import kidney_half_span

MIN_BREAKAWAY_TORQUE = 1e-6
"""Floor [N m] of the motor's breakaway torque as packed: a design without one (0 is in
its range) keeps a positive static level in the Stribeck law (``friction``). Far below
any torque of the model (the law's own floor ``friction.G_FLOOR`` is 1e-3 N m)."""

DERIVED = {
    "orifice_flow_coefficient": lambda p: p.orifice_cd * math.sqrt(2.0 / p.fluid_density),
    "pump_piston_area": lambda p: math.pi * p.pump_piston_diameter ** 2 / 4.0,
    "pump_tan_max_swash": lambda p: math.tan(p.pump_max_swash_angle),
    "pump_bore_conductance": lambda p: bore_leakage_conductance(
        p.pump_piston_diameter, p.pump_piston_clearance, p.pump_piston_length, p.viscosity),
    "motor_piston_area": lambda p: math.pi * p.motor_piston_diameter ** 2 / 4.0,
    "motor_tan_swash": lambda p: math.tan(p.motor_swash_angle),
    "motor_bore_conductance": lambda p: bore_leakage_conductance(
        p.motor_piston_diameter, p.motor_piston_clearance, p.motor_piston_length,
        p.viscosity),
    # drag force of one slipper per unit sliding speed [N s/m] (its value at 1 m/s)
    "slipper_drag_per_speed": lambda p: slipper_drag_force(
        p.viscosity, 1.0, p.motor_pitch_radius, p.slipper_outer_radius,
        p.slipper_inner_radius, p.slipper_film)[1],
    # replaces the field of its name
    "motor_breakaway_torque": lambda p: max(p.motor_breakaway_torque, MIN_BREAKAWAY_TORQUE),
    # the cylinder port's half-width [rad]
    "port_half_width": lambda p: 0.5 * p.cylinder_port_width,
    "kidney_half_span": lambda p: kidney_half_span(
        0.5 * p.cylinder_port_width, p.notch_length, p.plate_lap),
    "servo_max_stroke": lambda p: p.servo_arm * p.pump_max_swash_angle,
}
"""Entries computed from the fields (``pack`` calls each on the ``Params``). One named as
a ``Params`` field takes that field's place; the others follow the fields."""

SMOOTH_PREFIX = "smooth_"
"""Entries ``smooth_<field>`` hold the ``SmoothingScales`` field ``<field>``."""

SCALES = tuple(f.name for f in fields(SmoothingScales))
"""The ``SmoothingScales`` fields, in their order."""

PACKED = (NAMES + tuple(n for n in DERIVED if n not in NAMES)
          + tuple(SMOOTH_PREFIX + s for s in SCALES))
"""The packed array's entries, in order."""

K = types.ModuleType(__name__ + ".K", "Index of each entry of ``PACKED``: ``K.<NAME>`` "
                     "is the position of entry ``<name>``.")
for _i, _name in enumerate(PACKED):
    setattr(K, _name.upper(), _i)


def _check_layout() -> None:
    """Every ``Params`` field and smoothing scale has one entry, no name is packed twice,
    and ``K`` indexes ``PACKED`` (and holds nothing else)."""
    index = {n: i for n, i in vars(K).items() if not n.startswith("__")}
    bad = [n for i, n in enumerate(PACKED) if index.get(n.upper()) != i]
    twice = sorted({n for n in PACKED if PACKED.count(n) > 1})
    missing = [n for n in NAMES + tuple(SMOOTH_PREFIX + s for s in SCALES)
               if n not in PACKED]
    if bad or twice or missing or len(index) != len(PACKED):
        raise ImportError(f"highfid.pack: the packed layout is inconsistent (index "
                          f"constants off: {bad}; packed twice: {twice}; not packed: "
                          f"{missing}; {len(index)} constants for {len(PACKED)} entries)")


_check_layout()


def pack(prm: Params, smoothing: SmoothingScales = SMOOTHING) -> np.ndarray:
    """Flatten ``Params`` into the array the compiled kernels read (SI, derived values),
    with the numerical ``smoothing`` scales (``smooth.SMOOTHING`` unless given).

    Parameters
    ----------
    prm : Params
        The design.
    smoothing : SmoothingScales
        The numerical smoothing scales.

    Returns
    -------
    numpy.ndarray
        The packed parameters (order ``PACKED``), SI.
    """
    values = prm.to_dict()
    values.update((name, f(prm)) for name, f in DERIVED.items())
    values.update((SMOOTH_PREFIX + s, getattr(smoothing, s)) for s in SCALES)
    return np.array([float(values[name]) for name in PACKED])
