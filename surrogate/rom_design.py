"""The reduced model's view of a batch of designs: every ``Params`` field as an array
over the designs (``params_of_designs``), the geometry, conductances and loss coefficients
its three scenario models share (``derived_quantities``), the fluid law over arrays
(``bulk_modulus_of_designs``), and the mean swivel moment of the pump's pressure transitions
(``swivel_moment``, paper eq 14-15 averaged)."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from highfid.fluid import bulk_modulus as fluid_bulk_modulus
from highfid.params import Z_PISTONS, Params
from highfid.smooth import SMOOTHING

from .transition_lag import transition_mean_lag

Z = Z_PISTONS


def params_of_designs(names, X: np.ndarray, derived=(), base: dict | None = None) -> dict:
    """Every Params field as an array over the designs: ``base`` values (default
    ``Params.nominal()``), overridden by the design columns, then the derived rules.

    The breakaway torque is then floored at the Coulomb torque.

    Parameters
    ----------
    names : sequence of str
        ``Params`` fields of the columns of ``X``.
    X : numpy.ndarray, shape (n, len(names))
        Designs, in the fields' units (SI unless the name says otherwise).
    derived : iterable of dict, optional
        Rules ``{"name", "source", "factor"[, "floor"]}`` (``space.parse_derived``).
    base : dict, optional
        Values of the other fields; default ``Params.nominal().to_dict()``.

    Returns
    -------
    dict of str to numpy.ndarray
        Every field, shape (n,).
    """
    n = X.shape[0]
    base = base if base is not None else Params.nominal().to_dict()
    p = {k: np.full(n, float(v)) for k, v in base.items()}
    for j, name in enumerate(names):
        p[name] = X[:, j].astype(float)
    for rule in derived:
        v = rule["factor"] * p[rule["source"]]
        if "floor" in rule:
            v = np.maximum(v, rule["floor"])
        p[rule["name"]] = v
    p["motor_breakaway_torque"] = np.maximum(p["motor_breakaway_torque"], p["motor_coulomb_torque"])
    return p


@njit(cache=True)
def _bulk_array(p_abs, b_liquid, eps0, p_floor):
    out = np.empty(p_abs.size)
    for i in range(p_abs.size):
        out[i] = fluid_bulk_modulus(p_abs[i], b_liquid[i], eps0[i], p_floor)[0]
    return out


def bulk_modulus_of_designs(p_abs, b_liquid, eps0):
    """Effective bulk modulus [Pa] of oil with free air: ``highfid.fluid.bulk_modulus``
    (the same law as the full model, MODEL.md 2.14) over arrays of designs.

    Parameters
    ----------
    p_abs : array_like
        Absolute pressure [Pa].
    b_liquid : array_like
        Bulk modulus of the air-free oil [Pa].
    eps0 : array_like
        Free-air volume fraction at atmospheric pressure [-].

    Returns
    -------
    numpy.ndarray
        Effective bulk modulus [Pa], of the broadcast shape of the inputs.
    """
    p_abs, b_liquid, eps0 = np.broadcast_arrays(*(np.asarray(v, float) for v in
                                                  (p_abs, b_liquid, eps0)))
    shape = p_abs.shape
    return _bulk_array(np.ascontiguousarray(p_abs).ravel(), np.ascontiguousarray(b_liquid).ravel(),
                       np.ascontiguousarray(eps0).ravel(), SMOOTHING.vacuum_floor_pa).reshape(shape)


def derived_quantities(p: dict) -> dict:
    """Geometry, conductances and loss coefficients the three models share (SI).

    Piston areas A = pi d^2 / 4; displacements D_p = z A_p 2 R tan(alpha_max)
    [m^3/rev] and d_m = z A_m 2 R tan(beta) / (2 pi) [m^3/rad] (paper eq 7-8 over a
    revolution); pump speed omega_p = 2 pi n / 60 [rad/s] from ``pump_speed_rpm``;
    ``g_leak`` = z / 2 times the sum of one pump and one motor piston's bore
    conductance pi d h^3 / (12 mu L) (one side's chambers to the case, MODEL.md 2.4);
    ``c_slip`` = z R k_s, k_s = mu R pi (R_o^2 - R_i^2) / h_g (eq 24-25) [N m s];
    ``p_charge`` [Pa, abs]; ``v_side``, a side's line plus half of each machine's
    mid-stroke chambers [m^3]; ``cq`` = Cd sqrt(2 / rho) (eq 3) [m^1.5/kg^0.5];
    ``half_port`` [rad].

    Parameters
    ----------
    p : dict of str to numpy.ndarray
        Every ``Params`` field over the designs (``params_of_designs``).

    Returns
    -------
    dict of str to numpy.ndarray
        ``a_p``, ``a_m`` [m^2], ``tan_amax``, ``tan_b`` [-], ``D_p`` [m^3/rev], ``d_m``
        [m^3/rad], ``omega_p`` [rad/s], ``g_leak`` [m^3/(s Pa)], ``c_slip`` [N m s],
        ``p_charge`` [Pa], ``v_side`` [m^3], ``cq`` [m^1.5/kg^0.5], ``half_port`` [rad].

    Examples
    --------
    Unit conversions by hand: 1800 rpm is 1800 * 2 pi / 60 = 60 pi = 188.496 rad/s; a
    9-piston pump of 17.74 mm bores on a 33.9 mm pitch radius at 18 deg displaces
    9 * (pi/4) 0.01774^2 * 2 * 0.0339 * tan(18 deg) = 4.9006e-5 m^3, i.e. 49.01 cc/rev
    (1 cc = 1e-6 m^3), and the motor of the same geometry 49.01 / (2 pi) = 7.7995
    cc/rad; the orifice coefficient of Cd = 0.7 in oil of 870 kg/m^3 is
    0.7 sqrt(2 / 870) = 0.033562:

    >>> names = ["pump_speed_rpm", "pump_piston_diameter", "pump_pitch_radius",
    ...          "pump_max_swash_angle", "motor_piston_diameter", "motor_pitch_radius",
    ...          "motor_swash_angle", "orifice_cd", "fluid_density"]
    >>> X = np.array([[1800.0, 0.01774, 0.0339, math.radians(18.0), 0.01774, 0.0339,
    ...                math.radians(18.0), 0.7, 870.0]])
    >>> q = derived_quantities(params_of_designs(names, X))
    >>> round(float(q["omega_p"][0]), 3), round(float(q["D_p"][0]) * 1e6, 2)
    (188.496, 49.01)
    >>> round(float(q["d_m"][0]) * 1e6, 4), round(float(q["cq"][0]), 6)
    (7.7995, 0.033562)
    """
    q = {}
    q["a_p"] = math.pi * p["pump_piston_diameter"] ** 2 / 4.0
    q["a_m"] = math.pi * p["motor_piston_diameter"] ** 2 / 4.0
    q["tan_amax"] = np.tan(p["pump_max_swash_angle"])
    q["tan_b"] = np.tan(p["motor_swash_angle"])
    q["D_p"] = Z * q["a_p"] * 2.0 * p["pump_pitch_radius"] * q["tan_amax"]
    q["d_m"] = Z * q["a_m"] * 2.0 * p["motor_pitch_radius"] * q["tan_b"] / (2.0 * math.pi)
    q["omega_p"] = p["pump_speed_rpm"] * 2.0 * math.pi / 60.0
    g = lambda d, h, L: math.pi * d * h ** 3 / (12.0 * p["viscosity"] * L)  # noqa: E731
    q["g_leak"] = 0.5 * Z * (g(p["pump_piston_diameter"], p["pump_piston_clearance"],
                                p["pump_piston_length"])
                             + g(p["motor_piston_diameter"], p["motor_piston_clearance"],
                                 p["motor_piston_length"]))   # one side's chambers to case
    q["c_slip"] = Z * p["motor_pitch_radius"] * p["viscosity"] * p["motor_pitch_radius"] * \
        math.pi * (p["slipper_outer_radius"] ** 2 - p["slipper_inner_radius"] ** 2) / \
        p["slipper_film"]
    q["p_charge"] = p["case_pressure"] + p["charge_relief_pressure"]
    vp = p["pump_dead_volume"] + q["a_p"] * p["pump_pitch_radius"] * q["tan_amax"]
    vm = p["motor_dead_volume"] + q["a_m"] * p["motor_pitch_radius"] * q["tan_b"]
    q["v_side"] = p["line_volume"] + 0.5 * Z * (vp + vm)
    q["cq"] = p["orifice_cd"] * np.sqrt(2.0 / p["fluid_density"])
    q["half_port"] = 0.5 * p["cylinder_port_width"]
    return q


def lag_k(p, q, volume, omega, p_mean):
    """k = B Cd sqrt(2/rho) / (V omega) of a port transition (``transition_lag``).

    Parameters
    ----------
    p, q : dict of str to numpy.ndarray
        The designs' fields and derived quantities (``derived_quantities``).
    volume : array_like
        Chamber volume V [m^3].
    omega : array_like
        Shaft speed [rad/s] (its magnitude, at least 1e-6).
    p_mean : array_like
        Absolute pressure the bulk modulus is taken at [Pa].

    Returns
    -------
    numpy.ndarray
        k [Pa^0.5 / (m^2 rad)] (``transition_lag.transition_fraction``).
    """
    b = bulk_modulus_of_designs(p_mean, p["bulk_modulus"], p["air_fraction"])
    return b * q["cq"] / (volume * np.maximum(np.abs(omega), 1e-6))


def swivel_moment(p, q, dp, tan_a):
    """Mean swivel moment [N m] of the pressure transitions, toward the neutral angle.

    Averaging eq (14-15) over a revolution with the high-pressure arc shifted by the lags
    d_r, d_d of its compression and decompression (plus indexing and lap) gives
    M = z A_p R dp (sin(d_r + s) + sin(d_d + s)) / (2 pi); a pivot offset e adds
    -e z A_p (p_mean - p_case) in the sense of increasing angle (sign of stroke below).
    A gradual transition shifts the arc's edge by its mean lag
    (``transition_lag.transition_mean_lag``), not by the angle at which it completes: at neutral
    (stalled motor, swash at 0.005-0.013 deg) the full model's swivel moment gives a lag of
    0.49-0.52 of the completion angle on the ten stalled designs of a 400-design set, and
    the completion angle overstated the moment by up to 26 % at 1800 rpm.

    Parameters
    ----------
    p, q : dict of str to numpy.ndarray
        The designs' fields and derived quantities (``derived_quantities``).
    dp : array_like
        Loop pressure difference [Pa].
    tan_a : array_like
        tan of the pump's swash angle [-] (sets the compressed and decompressed
        chamber volumes).

    Returns
    -------
    numpy.ndarray
        Mean swivel moment [N m].
    """
    start = p["pump_plate_index"] + p["plate_lap"]
    a_p, r = q["a_p"], p["pump_pitch_radius"]
    v_big = p["pump_dead_volume"] + a_p * r * (q["tan_amax"] + np.abs(tan_a))
    v_small = p["pump_dead_volume"] + a_p * r * np.maximum(q["tan_amax"] - np.abs(tan_a), 0.0)
    pm = q["p_charge"] + 0.5 * dp
    args = (dp, p["notch_area"], p["notch_length"], p["kidney_area"], q["half_port"])
    lag_r = transition_mean_lag(lag_k(p, q, v_big, q["omega_p"], pm), *args)
    lag_d = transition_mean_lag(lag_k(p, q, v_small, q["omega_p"], pm), *args)
    return Z * a_p * r * dp * (np.sin(lag_r + start) + np.sin(lag_d + start)) / (2.0 * math.pi)


def inertia_stiffness(p, q) -> np.ndarray:
    """The pump pistons' negative stiffness on the servo piston [N/m]:
    z m R^2 omega^2 / (2 arm^2) (paper eq 10-12 averaged over a revolution).

    Parameters
    ----------
    p, q : dict of str to numpy.ndarray
        The designs' fields and derived quantities (``derived_quantities``).

    Returns
    -------
    numpy.ndarray
    """
    r = p["pump_pitch_radius"]
    return Z * p["pump_piston_mass"] * r * r * q["omega_p"] ** 2 / (2.0 * p["servo_arm"] ** 2)


def charge_circuit(p, q) -> dict:
    """The charge circuit's columns the reduced model's low side reads
    (``low_side.steady_low_side``, ``low_side.low_side_pulsation``): the charge pump's
    flow D_c omega_p / (2 pi) [m^3/s], the check valve, the shuttle and flushing orifice,
    the charge relief (with the simulator's smoothing scales), the orifice law's
    coefficient and laminar transition, and the case pressure.

    Parameters
    ----------
    p, q : dict of str to numpy.ndarray
        The designs' fields and derived quantities (``derived_quantities``).

    Returns
    -------
    dict of str to numpy.ndarray or float
        ``q_charge``, ``cv_crack``, ``cv_band``, ``cv_area``, ``cv_w``, ``fl_shift``,
        ``fl_band``, ``fl_area``, ``fl_w``, ``cr_set``, ``cr_grad``, ``rl_w``, ``cq``,
        ``dp_t``, ``p_case`` (SI).
    """
    return dict(
        q_charge=p["charge_displacement"] * q["omega_p"] / (2.0 * math.pi),
        cv_crack=p["check_cracking_pressure"], cv_band=p["check_open_band"],
        cv_area=p["check_area"], cv_w=SMOOTHING.check_band,
        fl_shift=p["shuttle_shift_pressure"], fl_band=p["shuttle_band"],
        fl_area=p["flushing_area"], fl_w=SMOOTHING.shuttle_band,
        cr_set=p["charge_relief_pressure"], cr_grad=p["charge_relief_gradient"],
        rl_w=SMOOTHING.relief_pa, cq=q["cq"], dp_t=p["orifice_transition_pressure"],
        p_case=p["case_pressure"])


def design_rows(cols, fields, shape) -> np.ndarray:
    """Per-design rows of a compiled kernel: ``cols[f]`` for each of ``fields``, each
    broadcast to ``shape``, as one C-contiguous float array.

    Parameters
    ----------
    cols : dict
        Field name -> scalar or array (SI).
    fields : sequence of str
        Column order of the kernel.
    shape : tuple
        Shape of one column, (n,).

    Returns
    -------
    numpy.ndarray, shape (n, len(fields))

    Examples
    --------
    >>> design_rows({"a": 1.0, "b": np.array([2.0, 3.0])}, ("b", "a"), (2,))
    array([[2., 1.],
           [3., 1.]])
    """
    return np.ascontiguousarray(np.column_stack([np.broadcast_to(cols[k], shape)
                                                 for k in fields]), float)
