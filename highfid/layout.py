"""The layout of the compiled model's arrays: the state vector (paper section 2.4: 18
chamber pressures, then the 12 other states), the inputs evaluated at each step, and
the auxiliary outputs. ``circuit.evaluate`` fills them; ``integrator``, ``simulate`` and
``reference`` read them by these indices.

The state splits into two blocks for the Jacobian (``circuit`` module docstring): the
chamber pressures (diagonal, ``N_CH``) and the other states (dense, ``N_OTHER``), with
the chamber couplings into the other block at ``PUMP_COLS`` / ``MOTOR_COLS`` and back at
``PUMP_ROWS`` / ``MOTOR_ROWS``.
"""
import numpy as np

from .params import Z_PISTONS

Z = Z_PISTONS

# --- state layout --------------------------------------------------------------------
PP0 = 0            # pump chamber pressures PP0 .. PP0 + 8 [Pa]
PM0 = Z            # motor chamber pressures [Pa]
N_CH = 2 * Z       # chamber states (the diagonal block)
P1 = N_CH + 0      # side 1 pressure [Pa]
P2 = N_CH + 1      # side 2 pressure [Pa]
PC = N_CH + 2      # charge node pressure [Pa]
PS1 = N_CH + 3     # servo chamber 1 pressure [Pa]
PS2 = N_CH + 4     # servo chamber 2 pressure [Pa]
X = N_CH + 5       # servo piston position [m]; swash angle alpha = x / arm
V = N_CH + 6       # servo piston velocity [m/s]
WM = N_CH + 7      # motor speed [rad/s]
ZM = N_CH + 8      # motor friction bristle deflection [rad]
WR = N_CH + 9      # dynamometer reference speed [rad/s] (washout of the motor speed)
THM = N_CH + 10    # motor shaft angle [rad]
THP = N_CH + 11    # pump shaft angle [rad]
N_STATE = N_CH + 12
N_OTHER = N_STATE - N_CH
N_PRESSURE = PS2 + 1   # states 0 .. PS2 are absolute pressures

# chamber coupling columns / rows, as indices into the "other" block
PUMP_COLS = np.array([P1, P2, THP, X, V]) - N_CH
MOTOR_COLS = np.array([P1, P2, THM, WM, WM]) - N_CH    # 5th entry unused (zero)
PUMP_ROWS = np.array([P1, P2, V]) - N_CH
MOTOR_ROWS = np.array([P1, P2, WM]) - N_CH

STATE_NAMES = tuple([f"pp{i}" for i in range(Z)] + [f"pm{i}" for i in range(Z)]
                    + ["p1", "p2", "pc", "ps1", "ps2", "x", "v", "wm", "zm", "w_ref",
                       "theta_m", "theta_p"])

# --- inputs (time profiles evaluated at each step) -------------------------------------
U_IFWD, U_IREV, U_TLOAD, U_WP, U_DYNO_GAIN = 0, 1, 2, 3, 4
N_INPUT = 5

# --- auxiliary outputs ----------------------------------------------------------------
AUX_NAMES = ("q_pump", "q_motor", "motor_torque", "friction_torque", "swash_moment",
             "q_check1", "q_check2", "q_ipor1", "q_ipor2", "q_charge_relief",
             "q_flush1", "q_flush2", "q_leak", "q_control", "q_control_drain",
             "q_charge_pump", "compression", "volume_rate", "spool", "load_torque")
(A_QPUMP, A_QMOTOR, A_TORQUE, A_TFRIC, A_MSWASH, A_QCV1, A_QCV2, A_QR1, A_QR2, A_QCR,
 A_QF1, A_QF2, A_QLEAK, A_QCTRL, A_QDRAIN, A_QCP, A_COMP, A_VRATE, A_SPOOL,
 A_TLOAD) = range(20)
N_AUX = len(AUX_NAMES)

if len(STATE_NAMES) != N_STATE or A_TLOAD != N_AUX - 1:
    raise ImportError("highfid.layout: the state or aux names and their indices disagree")
