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
    """dp/dt [Pa/s] and its derivative with respect to the volume's own pressure."""
    g = b / volume
    return g * net_flow, (db_dp * net_flow + b * dnet_dp) / volume
