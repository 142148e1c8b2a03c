"""Line volumes and the pressure equation of any fluid volume (paper 2.1.1 and 2.4).

Mass conservation in a volume V with effective bulk modulus B(p) (``fluid``):

    dp/dt = B(p) / V * (sum Q_in - dV/dt)

Each side of the loop (pump, motor, valves and hoses) is lumped into one such volume
(paper 2.4); the charge node and the servo chambers are volumes of the same kind.
"""
from numba import njit

from ._jit import JIT


@njit(**JIT)
def pressure_rate(b, db_dp, volume, net_flow, dnet_dp):
    """dp/dt [Pa/s] and its derivative with respect to the volume's own pressure.

    Parameters
    ----------
    b : float
        Effective bulk modulus of the volume's oil [Pa].
    db_dp : float
        Its derivative with respect to the volume's pressure [-].
    volume : float
        The volume [m^3].
    net_flow : float
        Net flow into it [m^3/s].
    dnet_dp : float
        The net flow's derivative with respect to its pressure [m^3/(s Pa)].

    Returns
    -------
    dp_dt : float
        B Q / V [Pa/s].
    d_dp : float
        Its derivative with respect to the pressure [1/s].

    Examples
    --------
    A 0.1 l line of oil at 1.5 GPa filled at 0.6 l/min (1e-5 m^3/s) rises at
    1.5e9 / 1e-4 * 1e-5 = 1.5e8 Pa/s, 1500 bar a second:

    >>> round(pressure_rate(1.5e9, 0.0, 1e-4, 1e-5, 0.0)[0] / 1e5, 6)
    1500.0
    """
    g = b / volume
    return g * net_flow, (db_dp * net_flow + b * dnet_dp) / volume
