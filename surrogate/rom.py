"""Mean-value reduced model of the closed-loop HST: the CTQs of MODEL.md 4 in microseconds.

The piston-resolved simulator is averaged over a shaft revolution: pump and motor
become displacements with bore leakage, the loop becomes two lumped compressible sides
fed by the charge circuit through check valves, the swash servo a spring, a friction
and the mean swivel moment, the motor shaft a flywheel with breakaway friction. Per
scenario of MODEL.md 4:

* ``neutral_pressure_{fn,rn}_psi`` (steady balance at neutral): after the destroke the
  swash settles where its centring spring balances the mean swivel moment (no dry
  friction on the swash, ``highfid.swash_control``):

      K (x - k_null x_null) + M_sw / arm - M_inertia / arm = 0          (paper eq 19)

  with the mean swivel moment of the pressure transitions (``swivel_moment``, paper
  eq 14-15 averaged) and of the piston inertia. The residual pump flow (less bore
  leakage) turns the motor at a creep speed, and the loop pressure is what the motor
  friction at that speed needs (Coulomb + Stribeck + viscous + slipper drag, eq 24, 32):
  dp = 2 pi T_f(omega_m) / D_m. Solved by fixed-point iteration (dp enters the moments
  and the leakage).
* ``starting_torque_nm`` (lumped ODE, fixed step, compiled): swash servo stroking at
  the rate its 4-way valve's orifices allow against spring, friction and swivel
  moment; two side volumes with bore leakage, IPOR reliefs (linear gradient) and check
  valves holding them at charge pressure; motor shaft with flywheel and breakaway
  friction. The CTQ is the peak |motor torque| = |D_m dp / 2 pi - slipper drag|.
* ``torque_ripple_pct`` (``ripple``, compiled): one chamber per machine carried through
  its port transitions between kidneys at the loop pressures (the simulator's area,
  orifice, volume and fluid laws), the motor torque and the flows summed over the 9
  pistons, the high side's pulsation from the pump's and the motor's flow waveforms,
  the low side's behind its check valve and the charge node (``low_side``), and the
  per-revolution peak-to-peak averaged over the pump's relative phase.

The scenario models are ``rom_neutral``, ``rom_start`` and ``ripple`` (its inputs from
``ripple_inputs`` here), on the design arrays of ``rom_design``; this module fits the
coefficients and predicts.

Fitted coefficients (``COEFFICIENTS``; ``scipy.optimize.least_squares`` on the training
designs, one group per scenario): ``k_null``, ``k_swivel`` and ``k_leak`` (neutral),
``k_servo`` and ``k_cap`` (start), ``k_line`` and ``k_motor`` (ripple). Unfitted values
are the physical defaults (1). ``k_leak`` (the high side's leakage, which sets the stall
pressure of a motor stalled at neutral) is learnt from the designs on the faces and
corners where motors stall (plate indexed forward, high friction, slow creep): with it,
fitted on 240 Latin-hypercube and 100 boundary designs, the worst neutral error on 99
boundary test designs falls from 3.6 to 1.7 psi (``benchmarks/boundary_share.py``,
issue 22). Only the ratios of ``k_swivel`` and ``k_leak`` to ``k_null`` are sharp where
leakage does not vary across the designs.
"""
from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
from scipy.optimize import least_squares

from highfid.ctq import NEUTRAL_CTQS
from highfid.params import PSI, Params
from highfid.piston import bore_leakage_conductance
from highfid.smooth import SMOOTHING
from highfid.valve_plate import kidney_half_span

from . import ripple as R
from . import ripple_beat as RB
from .base import Surrogate
from .data import CTQS
from .metrics import Z95
from .rom_design import (Z, bulk_modulus_of_designs, charge_circuit, derived_quantities,
                         params_of_designs)
from .rom_neutral import neutral_balance
from .rom_start import starting_torque
from .servo_breathing import breathing_inputs


# name: (unfitted value, lower bound, upper bound, meaning)
COEFFICIENTS = {
    "k_null": (1.0, 0.1, 3.0, "multiplier on the centring spring's mechanical null offset"),
    "k_swivel": (1.0, 0.0, 10.0, "multiplier on the mean swivel moment of the port transitions"),
    "k_leak": (1.0, 0.2, 5.0, "multiplier on the high side's bore leakage at neutral"),
    "k_servo": (1.0, 0.1, 5.0, "multiplier on the orifice-limited servo stroking rate"),
    "k_cap": (1.0, 0.3, 3.0, "multiplier on the lumped side volume (compliance)"),
    "k_line": (1.0, 0.0, 10.0, "weight of the high-side pressure pulsation in the ripple"),
    "k_motor": (1.0, 0.3, 3.0, "factor on the motor's own torque ripple (its resolved port "
                "transitions at fixed kidney pressures)"),
}
GROUPS = {
    "neutral": (("k_null", "k_swivel", "k_leak"), NEUTRAL_CTQS),
    "start": (("k_servo", "k_cap"), ("starting_torque_nm",)),
    "ripple": (("k_line", "k_motor"), ("torque_ripple_pct",)),
}


ROM_PARTS = (*RB.RIPPLE_PARTS, "free_start_nm")
"""What the reduced model computes besides its CTQs for a residual learner to read
(``MeanValueROM.predict_parts``): the two parts of its ripple (``ripple_beat.RIPPLE_PARTS``)
and the starting torque that no relief holds (``rom_start.starting_torque`` with
``relief=False``), in their order."""
PART_GROUPS = {"ripple": RB.RIPPLE_PARTS, "start": ("free_start_nm",)}
"""The groups that give the ``ROM_PARTS``, each its own in the order it returns them."""


def default_coefficients() -> dict:
    """The unfitted (physical) value of every coefficient of ``COEFFICIENTS``.

    Returns
    -------
    dict of str to float
        ``{name: 1.0}``: each coefficient is a multiplier or weight on a physical term
        [-].

    Examples
    --------
    >>> sorted(default_coefficients().items())[:2]
    [('k_cap', 1.0), ('k_leak', 1.0)]
    """
    return {k: v[0] for k, v in COEFFICIENTS.items()}


# --- torque ripple -------------------------------------------------------------------------
def ripple_inputs(p, q) -> np.ndarray:
    """Per-design rows of ``ripple.RIPPLE_FIELDS`` at steady full stroke and the load
    pressure: the low side at charge pressure (its pulsation from its check valve,
    flushing orifice and the charge circuit, ``low_side``), the motor's speed guessed
    from the pump's flow less the bore leakage (the kernel corrects it by the chambers'
    compression, ``chamber_cycle.motor_speed``), the slippers' drag per speed ``m_drag``.

    omega_m = (D_p omega_p / (2 pi) - G (p_low + dp - p_case)) / d_m, at least 1e-3 of
    the pump's flow over d_m; the line's bulk modulus at the mean loop pressure
    (``rom_design.bulk_modulus_of_designs``).

    Parameters
    ----------
    p : dict of str to numpy.ndarray
        Every ``Params`` field over the designs (``rom_design.params_of_designs``), SI
        except ``load_pressure_psi`` [psi].
    q : dict of str to numpy.ndarray
        Their derived quantities (``rom_design.derived_quantities``), SI.

    Returns
    -------
    numpy.ndarray, shape (n, len(ripple.RIPPLE_FIELDS))
        The rows of ``ripple.ripple_kernel``, SI (Pa, m^3, m^2, m, rad, rad/s).
    """
    dp = p["load_pressure_psi"] * PSI
    p_low = q["p_charge"]
    b_line = bulk_modulus_of_designs(p_low + 0.5 * dp, p["bulk_modulus"], p["air_fraction"])
    q_pump = q["D_p"] * q["omega_p"] / (2.0 * math.pi)
    leak = q["g_leak"] * (p_low + dp - p["case_pressure"])
    omega_m = np.maximum(q_pump - leak, 1e-3 * q_pump) / q["d_m"]
    gl = lambda m: bore_leakage_conductance(p[m + "_piston_diameter"],  # noqa: E731
                                            p[m + "_piston_clearance"],
                                            p[m + "_piston_length"], p["viscosity"])
    cols = dict(
        **charge_circuit(p, q), dp=dp, p_low=p_low, b_liquid=p["bulk_modulus"],
        air_fraction=p["air_fraction"], a_kidney=p["kidney_area"], half_port=q["half_port"],
        half_span=kidney_half_span(q["half_port"], p["notch_length"], p["plate_lap"]),
        a_notch=p["notch_area"], notch_length=p["notch_length"],
        edge=SMOOTHING.port_edge_rad, b_line=b_line, v_side=q["v_side"],
        p_omega=q["omega_p"], p_vd=p["pump_dead_volume"], p_area=q["a_p"],
        p_r=p["pump_pitch_radius"], p_tan=q["tan_amax"], p_idx=p["pump_plate_index"],
        p_gl=gl("pump"),
        m_omega=omega_m, m_vd=p["motor_dead_volume"], m_area=q["a_m"],
        m_r=p["motor_pitch_radius"], m_tan=q["tan_b"], m_idx=p["motor_plate_index"],
        m_gl=gl("motor"), m_drag=q["c_slip"],
        v_charge=p["charge_volume"], **breathing_inputs(p, q))
    n = len(dp)
    return np.ascontiguousarray(np.column_stack(
        [np.broadcast_to(np.asarray(cols[f], float), (n,)) for f in R.RIPPLE_FIELDS]))


def torque_ripple(p, q, coef, parts: bool = False) -> np.ndarray:
    """Torque ripple [%] at steady full stroke and the load pressure (``ripple``).

    Parameters
    ----------
    p, q : dict of str to numpy.ndarray
        The designs' fields and derived quantities (``ripple_inputs``).
    coef : dict
        The coefficients; ``k_line`` and ``k_motor`` are used [-].
    parts : bool
        Also return the ripple's parts (``ripple_beat.RIPPLE_PARTS``: the motor's own, the
        lines'), from the same solve.

    Returns
    -------
    numpy.ndarray, shape (n,), or (n, 3) with ``parts``
        Peak-to-peak over mean of the motor torque, in percent (100 x the ratio of
        ``ripple.ripple_kernel``); with ``parts`` the ripple and its two parts.
    """
    P = ripple_inputs(p, q)
    weights = RB.ripple_weights(coef["k_line"], coef["k_motor"], parts)
    out = np.empty((P.shape[0], len(weights)))
    R.ripple_kernel(P, weights, R.N_STEPS, R.N_PHASE, SMOOTHING.vacuum_floor_pa, Z, out)
    return 100.0 * (out if parts else out[:, 0])


def coefficient_stderr(jac: np.ndarray, residuals: np.ndarray) -> np.ndarray:
    """Standard errors of least-squares coefficients from the Jacobian at the solution:
    cov = s^2 (J^T J)^-1 with s^2 = |r|^2 / (m - n) (Gauss-Newton; a pseudo-inverse for
    a coefficient the data do not determine, which then gets an infinite error).

    Parameters
    ----------
    jac : numpy.ndarray, shape (m, n)
        Jacobian of the residuals at the solution (``least_squares``' ``jac``).
    residuals : numpy.ndarray, shape (m,)
        The residuals there (``least_squares``' ``fun``), in their (scaled) unit.

    Returns
    -------
    numpy.ndarray, shape (n,)
        One standard error per coefficient, in the coefficient's unit; inf for all
        when J^T J is singular or not finite.

    Examples
    --------
    The mean of four values: J = 1, residuals +-1, so s^2 = 4 / (4 - 1) = 4/3,
    J^T J = 4 and the standard error is sqrt((4/3) / 4) = sqrt(1/3) = 0.5774 (the
    standard error of a mean, s / sqrt(m)):

    >>> J = np.array([[1.0], [1.0], [1.0], [1.0]])
    >>> round(float(coefficient_stderr(J, np.array([1.0, -1.0, 1.0, -1.0]))[0]), 4)
    0.5774
    """
    m, n = jac.shape
    s2 = float(residuals @ residuals) / max(m - n, 1)
    jtj = jac.T @ jac
    out = np.full(n, np.inf)
    if not np.all(np.isfinite(jtj)):
        return out
    u, sv, _ = np.linalg.svd(jtj)
    ok = sv > sv.max() * 1e-12 if sv.size and sv.max() > 0 else np.zeros(n, bool)
    if ok.all():
        out = np.sqrt(np.clip(np.diag(np.linalg.inv(jtj)) * s2, 0.0, None))
    return out


OOF_FOLDS = 5
"""Folds of the reduced model's out-of-fold predictions (``MeanValueROM._out_of_fold``):
each refit sees 80 % of the training designs."""


class MeanValueROM(Surrogate):
    """Mean-value reduced model with a handful of fitted physical coefficients.

    The CTQs of MODEL.md 4 from the scenario models of the module docstring (paper
    eq 19 at neutral, the lumped start, the resolved ripple of eq 8, 22, 30-31).

    Parameters
    ----------
    fit_coefficients : bool, default True
        Fit the coefficients of ``COEFFICIENTS`` with least squares
        (False keeps the physical defaults).
    coefficients : dict, optional
        Starting (or, unfitted, final) values; defaults from COEFFICIENTS.
    oof_folds : int, default ``OOF_FOLDS`` (5)
        Folds of the out-of-fold predictions that calibrate the interval
        (``Surrogate.out_of_fold``; 0: none).

    Attributes
    ----------
    coef_ : dict of str to float
        The coefficients used [-].
    base_ : dict of str to float
        ``Params`` values of the fields the designs do not set (nominal, or the
        data set's fixed values), SI.
    fit_report_ : dict
        Per group: the fitted coefficients, their standard errors and 95 % intervals
        (``coefficient_stderr``), those at a bound, the RMS scaled residual before and
        after the fit and the function evaluations.

    Raises
    ------
    ValueError
        On ``fit``: ``coefficients`` names an unknown coefficient.

    Warns
    -----
    RuntimeWarning
        On ``fit``: a coefficient ended at its bound.
    """

    name = "rom"
    supports_std = False
    skips_ctqs = True

    def __init__(self, fit_coefficients: bool = True, coefficients: dict | None = None,
                 oof_folds: int = OOF_FOLDS):
        self.fit_coefficients = fit_coefficients
        self.coefficients = coefficients
        self.oof_folds = oof_folds

    def _coef0(self) -> dict:
        c = default_coefficients()
        c.update(self.coefficients or {})
        unknown = set(c) - set(COEFFICIENTS)
        if unknown:
            raise ValueError(f"unknown ROM coefficients {sorted(unknown)}; known: "
                             f"{sorted(COEFFICIENTS)}")
        return c

    def _fit(self, X, Y):
        self.base_ = Params.nominal().to_dict()
        self.base_.update(dict(self.space_.fixed))
        coef = self._coef0()
        self.fit_report_ = {}
        if self.fit_coefficients:
            p = params_of_designs(self.space_.names, X, self.space_.derived, self.base_)
            q = derived_quantities(p)
            for group, (names, targets) in GROUPS.items():
                cols = [CTQS.index(t) for t in targets]
                scale = np.maximum(Y[:, cols].std(axis=0), 1e-6 * np.abs(Y[:, cols]).mean(axis=0))

                def resid(theta, names=names, cols=cols, scale=scale, group=group):
                    c = dict(coef)
                    c.update(zip(names, theta))
                    pred = self._group(group, p, q, c)
                    return ((pred - Y[:, cols]) / scale).ravel()

                x0 = np.array([coef[k] for k in names])
                lo = np.array([COEFFICIENTS[k][1] for k in names])
                hi = np.array([COEFFICIENTS[k][2] for k in names])
                r0 = resid(x0)
                # the stall/creep switch makes the cost non-smooth: start least_squares
                # from the best of a small grid around the physical defaults
                grid = [np.clip(x0 * np.array(f), lo, hi)
                        for f in itertools.product((0.5, 1.0, 2.0), repeat=len(names))]
                start = min(grid, key=lambda th: float(np.sum(resid(th) ** 2)))
                sol = least_squares(resid, start, bounds=(lo, hi), diff_step=1e-3, x_scale=1.0)
                coef.update(zip(names, (float(v) for v in sol.x)))
                se = coefficient_stderr(sol.jac, sol.fun)
                at_bound = [k for k, a in zip(names, sol.active_mask) if a != 0]
                for k in at_bound:
                    warnings.warn(f"ROM coefficient {k} ({group}) = {coef[k]:.4g} ended at its "
                                  f"bound [{COEFFICIENTS[k][1]:g}, {COEFFICIENTS[k][2]:g}]: "
                                  "the data want a value the physics range excludes",
                                  RuntimeWarning, stacklevel=2)
                self.fit_report_[group] = {
                    "coefficients": {k: coef[k] for k in names},
                    "stderr": {k: float(e) for k, e in zip(names, se)},
                    "ci95": {k: [coef[k] - Z95 * float(e), coef[k] + Z95 * float(e)]
                             for k, e in zip(names, se)},
                    "at_bound": at_bound,
                    "rms_scaled_residual_unfitted": float(np.sqrt(np.mean(r0 ** 2))),
                    "rms_scaled_residual_fitted": float(np.sqrt(np.mean(sol.fun ** 2))),
                    "nfev": int(sol.nfev)}
        self.coef_ = coef
        self.oof_ = self._out_of_fold(X, Y) if self.fit_coefficients else \
            (self._predict(X, False)[0], None)    # nothing fitted: every design is unseen

    def _out_of_fold(self, X, Y):
        """(mean, None): each design predicted by the ROM refitted on the other
        ``oof_folds`` - 1 folds (a seeded shuffle; None below 5 designs per fold or
        with ``oof_folds`` < 2)."""
        k = int(self.oof_folds or 0)
        if k < 2 or len(X) < 5 * k:
            return None
        fold = np.empty(len(X), int)
        fold[np.random.default_rng(0).permutation(len(X))] = np.arange(len(X)) % k
        mean = np.empty_like(Y)
        for g in range(k):
            part = MeanValueROM(True, self.coefficients, oof_folds=0)
            part.space_, part.version_ = self.space_, self.version_
            with warnings.catch_warnings():    # a fold's coefficient at its bound
                warnings.simplefilter("ignore", RuntimeWarning)
                part._fit(X[fold != g], Y[fold != g])
            mean[fold == g] = part._predict(X[fold == g], False)[0]
        return mean, None

    @staticmethod
    def _group(group, p, q, coef, parts: bool = False) -> np.ndarray:
        """The CTQ columns of ``group`` (n, its CTQs) and, with ``parts``, its
        ``ROM_PARTS`` columns after them."""
        if group == "neutral":
            # the steady neutral balance does not depend on the direction the pump came
            # from (``rom_neutral._neutral_kernel``): one solve gives both CTQs
            dp = neutral_balance(p, q, +1, coef)["dp"] / PSI
            return np.column_stack([dp, dp])
        if group == "start":
            out = [starting_torque(p, q, coef)]
            if parts:
                out.append(starting_torque(p, q, coef, relief=False))
            return np.column_stack(out)
        r = torque_ripple(p, q, coef, parts)
        return r if parts else r[:, None]

    def _predict(self, X, return_std, wanted=None):
        """The groups' CTQs; with ``wanted`` (a mask over CTQS) only the groups that give
        a wanted CTQ are computed, the others' columns are NaN."""
        return self.predict_parts(X, wanted)[0], None

    def predict_parts(self, X: np.ndarray, wanted=None, parts: bool = False):
        """(CTQs, parts): ``_predict``'s CTQs (n, 4) in CTQ units and, with ``parts``, the
        ``ROM_PARTS`` (n, 3): the ripple's parts [%] from the same solve and the start
        without its relief [N m] (else None). What a residual learner reads besides the
        CTQs (``hybrid.HybridROM.features``).

        Parameters
        ----------
        X : numpy.ndarray, shape (n, d)
            Designs, columns in ``space_.names`` order, in the parameters' units.
        wanted : numpy.ndarray of bool, shape (4,), optional
            The CTQs to compute (the others NaN); the parts need the start's and the
            ripple's groups, which are computed with them.
        parts : bool
            Compute the ``ROM_PARTS``.

        Returns
        -------
        tuple of numpy.ndarray and (numpy.ndarray or None)
        """
        p = params_of_designs(self.space_.names, X, self.space_.derived, self.base_)
        q = derived_quantities(p)
        out = np.full((len(X), len(CTQS)), np.nan)
        extra = {}
        for g, (_, targets) in GROUPS.items():
            cols = [CTQS.index(t) for t in targets]
            with_parts = parts and g in PART_GROUPS
            if wanted is None or wanted[cols].any() or with_parts:
                val = self._group(g, p, q, self.coef_, with_parts)
                out[:, cols] = val[:, :len(cols)]
                if with_parts:
                    extra[g] = val[:, len(cols):]
        if not parts:
            return out, None
        by_name = {name: extra[g][:, i] for g, names in PART_GROUPS.items()
                   for i, name in enumerate(names)}
        return out, np.column_stack([by_name[name] for name in ROM_PARTS])

    def _save_state(self, path):
        return {"coefficients": self.coef_, "base": self.base_, "fit_report": getattr(self, "fit_report_", {}),
                "coefficient_meaning": {k: v[3] for k, v in COEFFICIENTS.items()}}

    def _load_state(self, state, path):
        self.coef_ = {k: float(v) for k, v in state["coefficients"].items()}
        self.base_ = {k: float(v) for k, v in state["base"].items()}
        self.fit_report_ = state.get("fit_report", {})
