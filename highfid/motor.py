"""Motor rotating group: per-piston torque (paper eq 22-31) and its shaft (eq 32).

Per piston ``i`` at angle ``phi_i`` on a plate of fixed angle ``beta``:

* pressure and inertia: the axial force F_i = A_p (p_i - p_case) - m a_i (eq 11-12)
  meets the inclined plate, whose tangential reaction F_i tan(beta) acts at the arm
  R cos(phi_i). The paper's eq (22) divides by tan(beta) where the product is meant
  (MODEL.md section 1); the product follows from the power balance
  T omega = sum p_i dV_i/dt and gives the mean torque D dp / (2 pi).
* slipper viscous drag (eq 24-25): F_TG = mu omega R pi (R_o^2 - R_i^2) / h_g,
  tangential, so its torque is -R F_TG for every piston.
* centrifugal force (eq 26-28): radial, F_w (cos phi, sin phi); eq (30) gives it the
  torque R cos(phi) F_w sin(phi) - R sin(phi) F_w cos(phi) = 0 exactly. It loads the
  slippers and bearings, not the shaft, so it does not enter the shaft balance.

Shaft (eq 32): J domega/dt = sum M_z,i - T_friction - T_load, with the friction in
``friction`` (breakaway, Coulomb and viscous parts).
"""
from numba import njit

from ._jit import JIT


@njit(**JIT)
def piston_torque_arm(r, tan_b, cos_t):
    """Arm [m] turning a piston's axial force into shaft torque: R tan(beta) cos(phi).

    Parameters
    ----------
    r : float
        Pitch radius of the pistons R [m].
    tan_b : float
        tan(beta) of the motor's fixed plate angle [-].
    cos_t : float
        cos(phi) of the piston's angle [-].

    Returns
    -------
    float
        The arm R tan(beta) cos(phi) [m].
    """
    return r * tan_b * cos_t


@njit(**JIT)
def slipper_drag_force(mu, omega, r, r_outer, r_inner, film):
    """Viscous slipper drag [N] (paper eq 24) and its derivative per unit omega.

    A Couette film of thickness h_g under a slipper land of radii r_i..r_o sliding at
    omega R: F = mu omega R pi (r_o^2 - r_i^2) / h_g. The paper calls R_g the inner
    and r_g the outer radius; the area is the land's, so the outer radius comes first.

    Parameters
    ----------
    mu : float
        Oil viscosity [Pa s].
    omega : float
        Shaft speed [rad/s].
    r : float
        Pitch radius R [m].
    r_outer, r_inner : float
        Slipper land radii [m].
    film : float
        Film thickness h_g [m].

    Returns
    -------
    force : float
        The drag [N].
    d_domega : float
        Its derivative per unit omega [N s].
    """
    k = mu * r * 3.141592653589793 * (r_outer * r_outer - r_inner * r_inner) / film
    return k * omega, k
