"""State feedback with an observer: pole placement, LQG, and two degrees of freedom.

- :func:`place`: pole placement of state feedback with integral action and an observer;
- :func:`lqg`: discrete LQR with integral action and a steady-state Kalman filter;
- :func:`two_dof`: a reference prefilter and a static model-inverse feedforward around any feedback;
- :func:`bessel_poles`: the default well-damped pole pattern.

The observer-based controllers share one assembly (:func:`_observer_controller`): a prediction or
current estimator running on the applied (saturated) command, integrators of the tracking errors
with back-calculation, an optional reference feedforward.

References
----------
.. [AW] K. J. Astrom, B. Wittenmark, *Computer-Controlled Systems*, 3rd ed., Prentice Hall, 1997:
   sec. 7.3 (choice of the sampling period), sec. 9.4 (windup, the observer form of a state-space
   controller).
.. [AH] K. J. Astrom, T. Hagglund, *Advanced PID Control*, ISA, 2006: sec. 3.5 (the tracking time).
.. [FPW] G. F. Franklin, J. D. Powell, M. Workman, *Digital Control of Dynamic Systems*, 3rd ed.,
   Addison-Wesley, 1998: sec. 8.2 (prediction and current estimators), sec. 8.4 (reference input
   ``Nx, Nu``), sec. 8.5 (integral control), sec. 9.3-9.4 (LQR, Kalman filter, LQG).
.. [FPE] G. F. Franklin, J. D. Powell, A. Emami-Naeini, *Feedback Control of Dynamic Systems*,
   Pearson: ch. 7 (prototype Bessel pole locations; Bryson's rule for LQR weights).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np
import scipy.linalg
import scipy.linalg.lapack
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from sysid.closedloop import _checks as chk
from sysid.closedloop.controllers import (
    HORIZON,
    PLACE_RTOL,
    Array,
    Controller,
    DesignModel,
    Model,
    Names,
    _pole_error,
    controller_on,
    design_model,
)
from sysid.data import thaw
from sysid.errors import OptionError, SolverError
from sysid.models import balance, scale_states, state_scaling

__all__ = ["bessel_poles", "place", "lqg", "two_dof"]

Estimator = Literal["auto", "current", "predictor"]

#: default pole placement keeps the model's stable modes faster than this many bandwidths
KEEP_FACTOR = 2.0


# ---------------------------------------------------------------------------------------------
# state feedback with an observer
# ---------------------------------------------------------------------------------------------
def bessel_poles(order: int, bandwidth: float, *, dt: float | None = None) -> NDArray[np.complex128]:
    """Prototype Bessel poles of ``order`` with a -3 dB bandwidth ``bandwidth`` [rad/s].

    A well-damped pattern (step response overshoot below 1 %) used as the default closed-loop
    poles ([FPE] ch. 7); ``scipy.signal.besselap(order, norm="mag")`` scaled by ``bandwidth``.
    With ``dt``, the z-plane poles ``exp(s dt)``.
    """
    if isinstance(order, bool) or not isinstance(order, int | np.integer) or not 1 <= order <= 25:
        raise OptionError(f"order={order!r} must be an integer in 1..25")
    wb = chk.number("bandwidth", bandwidth, lo=0.0, lo_open=True)
    s = scipy.signal.besselap(int(order), norm="mag")[1] * wb
    s = s[np.lexsort((s.imag, s.real))]
    if dt is None:
        return s.astype(complex)
    return np.exp(s * chk.number("dt", dt, lo=0.0, lo_open=True))


def _place(A: Array, B: Array, poles: NDArray[np.complex128], what: str) -> Array:
    """``K`` with ``eig(A - B K) = poles`` (scipy's place_poles), checked.

    Placed in balanced coordinates ``x = T xb`` (:func:`sysid.models.state_scaling`; ``K = Kb T^-1``). A
    rank-deficient ``B`` (redundant inputs, or for an observer collinear measurements) is reduced
    first: with ``B = U_r S_r V_r^T`` (SVD, rank ``r``) the placement is done for ``B_r = U_r S_r``
    and ``K = V_r K_r`` (the minimum-norm gain with ``B K = B_r K_r``).
    """
    Ab, T = balance(A)
    Bb = B / T[:, None]
    U, sv, Vt = np.linalg.svd(Bb, full_matrices=False)
    r = int(np.sum(sv > sv[0] * max(B.shape) * np.finfo(float).eps)) if sv.size and sv[0] > 0 else 0
    if r == 0:
        raise SolverError(f"cannot place the {what} poles: the input matrix is zero")
    Br = U[:, :r] * sv[:r]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", UserWarning)
            res = scipy.signal.place_poles(Ab, Br, poles, method="YT", maxiter=100, rtol=1e-10)
    except (ValueError, np.linalg.LinAlgError, UserWarning) as exc:
        raise SolverError(
            f"cannot place the {what} poles ({exc}); check controllability/observability or choose other poles"
        ) from None
    K = (Vt[:r].T @ np.asarray(res.gain_matrix, dtype=float)) / T[None, :]
    err = _pole_error(np.linalg.eigvals(A - B @ K), poles)
    if err > PLACE_RTOL:
        raise SolverError(
            f"the {what} poles were placed with a relative error of {err:.2e}; choose better-conditioned poles"
        )
    return K


def _augment(dm: DesignModel, integral: bool) -> tuple[Array, Array]:
    """The regulator's model: with integral action ``z[k+1] = z[k] + dt (r - yc)`` ([FPW] sec. 8.5)."""
    if not integral:
        return dm.A, dm.B
    n, nr, h, ic = dm.nx, dm.nr, dm.dt, dm.ic
    Aa = np.block([[dm.A, np.zeros((n, nr))], [-h * dm.C[ic], np.eye(nr)]])
    Ba = np.vstack([dm.B, -h * dm.D[ic]])
    return Aa, Ba


def _reference_gains(dm: DesignModel) -> tuple[Array, Array]:
    """``(Nx, Nu)`` with ``[[A - I, B], [Cc, Dcc]] [Nx; Nu] = [0; I]`` ([FPW] sec. 8.4): the state and
    command that hold the controlled outputs at a constant reference (the static model inverse)."""
    n, nu, nr, ic = dm.nx, dm.nu, dm.nr, dm.ic
    M = np.block([[dm.A - np.eye(n), dm.B], [dm.C[ic], dm.D[ic]]])
    rhs = np.vstack([np.zeros((n, nr)), np.eye(nr)])
    if nu == nr:
        # the test on M equilibrated by rows and columns (LAPACK dgeequ; info > 0: a zero row or
        # column): raw, the units (Pa beside m) alone made cond(M) 4e18 for the servo's position
        # loop, against 5.9
        r, c, *_, info = scipy.linalg.lapack.dgeequ(M)
        if info != 0 or np.linalg.cond(M * r[:, None] * c[None, :]) > 1e12:
            raise OptionError(
                "the model cannot hold the controlled outputs at a constant reference (a transmission zero at "
                "z = 1, or a static gain of zero); use feedforward=False"
            )
        N = np.linalg.solve(M, rhs)
    else:
        N, *_ = np.linalg.lstsq(M, rhs, rcond=None)
        if np.max(np.abs(M @ N - rhs)) > 1e-8:
            raise OptionError(
                "the driven inputs cannot hold every controlled output at its reference; control fewer outputs"
            )
    return N[:n], N[n:]


def _dlqr(A: Array, B: Array, Q: Array, R: Array) -> tuple[Array, NDArray[np.complex128]]:
    """The discrete LQR gain in balanced coordinates, checked: ``(K, eig(A - B K))``.

    With ``x = T xb`` (:func:`sysid.models.state_scaling`) the problem is ``(T^-1 A T, T^-1 B, T Q T, R)`` and
    ``K = Kb T^-1``. The Riccati equation is solved by :func:`scipy.linalg.solve_discrete_are`,
    which also balances its symplectic pencil (``balanced=True``), and
    ``Kb = (R + Bb' P Bb)^-1 Bb' P Ab`` ([FPW] sec. 9.2). ``control.dlqr`` (SLICOT SB02OD, or
    python-control's absolute symmetry test on ``Q``) succeeded or failed with the units of the
    inputs and of the states it was given: the servo's current-to-velocity loop in SI units, the
    vapour-compression loop after balancing. Failures and accuracy warnings become a SolverError.
    """
    Ab, Tb = balance(A)
    Bb, Qb = B / Tb[:, None], Q * np.outer(Tb, Tb)
    Qb, Rs = 0.5 * (Qb + Qb.T), 0.5 * (R + R.T)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            P = scipy.linalg.solve_discrete_are(Ab, Bb, Qb, Rs)
            Kb = np.linalg.solve(Rs + Bb.T @ P @ Bb, Bb.T @ P @ Ab)
        if not np.all(np.isfinite(Kb)):
            raise np.linalg.LinAlgError("non-finite gain")
    except (ValueError, ArithmeticError, RuntimeError, np.linalg.LinAlgError, Warning) as exc:
        msg = " ".join(str(exc).split())
        raise SolverError(
            f"the LQR Riccati equation has no reliable stabilising solution ({msg}); check that the model is "
            "stabilisable and its states not scaled by orders of magnitude apart"
        ) from None
    K = np.asarray(Kb, dtype=float) / Tb[None, :]
    poles = np.linalg.eigvals(A - B @ K)
    if np.max(np.abs(poles)) >= 1.0:
        raise SolverError(f"the LQR gain does not stabilise the model (largest pole |z| = {np.max(np.abs(poles)):.6g})")
    return K, poles


def _time_constants(poles: ArrayLike, h: float) -> tuple[float, float]:
    """Fastest and slowest ``-dt / ln|z|`` over the stable poles [s] (``dt`` for poles at 0)."""
    z = np.abs(np.asarray(poles, dtype=complex))
    z = z[z < 1]
    if z.size == 0:
        return h, h
    with np.errstate(divide="ignore"):
        tau = np.where(z > 0, -h / np.log(np.where(z > 0, z, 0.5)), h)
    return max(h, float(np.min(tau))), max(h, float(np.max(tau)))


def _tracking_time(poles: ArrayLike, h: float) -> float:
    """Back-calculation time of the observer-based designs: the geometric mean of the fastest and the
    slowest regulator time constants (the analogue of [AH]'s ``sqrt(Ti Td)``), at least ``dt``."""
    fast, slow = _time_constants(poles, h)
    return max(h, math.sqrt(fast * slow))


def _observer_controller(
    dm: DesignModel,
    *,
    Kx: Array,
    Kz: Array | None,
    K: Array,
    L: Array,
    feedforward: bool,
    anti_windup: str,
    tracking_time: float | None,
    regulator_poles: ArrayLike,
    u_limits: ArrayLike | None,
    kind: str,
    design: Mapping[str, Any],
) -> Controller:
    """Assemble the observer-based controller on ``w = [r~; y~]`` with states ``[xp; z]``.

    ::

        e   = y~ - C xp - D u_sat                       (innovation; D = 0 when L != 0)
        xf  = xp + L e                                  (current estimate; L = 0: the predictor)
        u~  = -Kx (xf - Nx r~) + Nu r~ - Kz z
        xp+ = A xp + B u_sat + K e                      ([FPW] sec. 8.2; the saturation-aware observer)
        z+  = z + dt (r~ - yc~) + G (u_sat - u)         (integral action, back-calculation G)

    so that ``Aw = [B - K D; G]`` with ``G = -(dt / Tt) pinv(Kz)``: under saturation the integrator
    states decay with ``1 - dt/Tt`` and the observer runs on the applied command ([AW] sec. 9.4).
    """
    n, nu, nm, nr, h = dm.nx, dm.nu, dm.nm, dm.nr, dm.dt
    A, B, C, D = dm.A, dm.B, dm.C, dm.D
    integral = Kz is not None
    nz = nr if integral else 0
    if feedforward:
        Nx, Nu = _reference_gains(dm)
        Kr = Kx @ Nx + Nu
    else:
        Kr = np.zeros((nu, nr))
    ILC = np.eye(n) - L @ C
    # output map u~ = Cc [xp; z] + Dc [r~; y~]
    Cc = np.hstack([-Kx @ ILC, -Kz if integral else np.zeros((nu, 0))])
    Dc = np.hstack([Kr, -Kx @ L])
    BKD = B - K @ D
    S = np.zeros((nr, nm))
    S[np.arange(nr), dm.ic] = 1.0
    # xp+ = (A - K C) xp + K y~ + (B - K D) u_sat,  u_sat = u + (u_sat - u)
    Ac = np.zeros((n + nz, n + nz))
    Ac[:n, :n] = A - K @ C + BKD @ Cc[:, :n]
    Ac[:n, n:] = BKD @ Cc[:, n:]
    Bc = np.zeros((n + nz, nr + nm))
    Bc[:n, :nr] = BKD @ Dc[:, :nr]
    Bc[:n, nr:] = K + BKD @ Dc[:, nr:]
    Aw = np.zeros((n + nz, nu))
    Tt = None
    if integral:
        Ac[n:, n:] = np.eye(nr)
        Bc[n:, :nr] = h * np.eye(nr)
        Bc[n:, nr:] = -h * S
    if anti_windup == "observer":
        Aw[:n] = BKD
        if integral:
            Tt = (
                _tracking_time(regulator_poles, h)
                if tracking_time is None
                else chk.number("tracking_time", tracking_time, lo=h)
            )
            Aw[n:] = -(h / Tt) * np.linalg.pinv(Kz)  # type: ignore[arg-type]
    return controller_on(
        dm,
        Ac=Ac,
        Bc=Bc,
        Cc=Cc,
        Dc=Dc,
        Aw=Aw,
        u_limits=u_limits,
        kind=kind,
        design={
            **design,
            "Kx": Kx.tolist(),
            "Kz": None if Kz is None else Kz.tolist(),
            "observer_gain": K.tolist(),
            "filter_gain": L.tolist(),
            "integral": integral,
            "feedforward": feedforward,
            "anti_windup": anti_windup,
            "tracking_time": Tt,
        },
    )


def _estimator_kind(dm: DesignModel, estimator: str) -> str:
    chk.choice("estimator", estimator, ("auto", "current", "predictor"))
    if estimator == "auto":
        return "predictor" if dm.feedthrough else "current"
    if estimator == "current" and dm.feedthrough:
        raise OptionError(
            "a current estimator needs D = 0 from the driven inputs to the measured outputs (the command would "
            "depend on itself); use estimator='predictor'"
        )
    return estimator


def _state_design_checks(dm: DesignModel, integral: bool, what: str) -> None:
    if dm.nx == 0:
        raise OptionError(f"{what} needs a dynamic model (nx >= 1)")
    if dm.nr > dm.nu:
        raise OptionError(
            f"{what} tracks at most as many outputs as it drives inputs: {dm.nr} controlled outputs, {dm.nu} inputs"
        )
    if not isinstance(integral, bool):
        raise OptionError("integral must be True or False")


def place(
    model: Model,
    poles: ArrayLike | None = None,
    *,
    observer_poles: ArrayLike | None = None,
    bandwidth: float | None = None,
    observer_speedup: float = 3.0,
    inputs: Names = None,
    measured: Names = None,
    controlled: Names = None,
    dt: float | None = None,
    integral: bool = True,
    feedforward: bool = False,
    estimator: Estimator = "auto",
    anti_windup: Literal["observer", "none"] = "observer",
    tracking_time: float | None = None,
    u_limits: ArrayLike | None = None,
) -> Controller:
    """Pole placement: state feedback (with integral action) on a discretised model, and an observer.

    The regulator gain places ``eig(Aa - Ba Ka)`` (``Aa, Ba`` the model augmented with the
    integrators of the tracking errors, [FPW] sec. 8.5) with :func:`scipy.signal.place_poles`; the
    observer gain places the estimation error's poles: ``eig(A - L C A)`` for the current
    estimator, ``eig(A - K C)`` for the predictor ([FPW] sec. 8.2). By the separation principle the
    loop with the design model has exactly the union of both sets (see :func:`closed_loop`).

    Parameters
    ----------
    model : IdentifiedModel or control.StateSpace
        The design model: discrete (its ``dt`` is the controller's) or continuous (then ``dt`` is
        required and the model is discretised with a zero-order hold). It is restricted to the
        chosen channels and their minimal realisation (:func:`design_model`); a StateSpace has the
        operating point 0.
    poles : array_like of complex, optional
        Regulator poles in the z-plane, ``nx + nr`` of them with integral action (``nx`` without).
        Default: the model's stable poles faster than :data:`KEEP_FACTOR` times ``bandwidth``
        stay, the others and the integrators go to Bessel poles (:func:`bessel_poles`) at
        ``bandwidth``.
    observer_poles : array_like of complex, optional
        ``nx`` z-plane poles. Default: the kept fast poles ``observer_speedup`` times faster along
        their rays (``z^speedup``), and Bessel poles at ``observer_speedup`` times the fastest moved
        regulator pole's ``|ln z| / dt`` for the rest ([FPW] sec. 8.2: estimators 2 to 6 times
        faster). With explicit ``poles`` every pole counts as moved.
    bandwidth : float, optional
        [rad/s] of the default poles; default the model's slowest natural frequency
        (:meth:`DesignModel.natural_frequency`).
    observer_speedup : float
        How many times faster than the regulator the default observer poles are (> 0; see
        ``observer_poles``). Unused with explicit ``observer_poles``.
    inputs : str or sequence of str, optional
        Driven inputs (default: all the model's inputs); at least as many as controlled outputs.
    measured : str or sequence of str, optional
        Outputs the observer measures (default: the controlled ones).
    controlled : str or sequence of str, optional
        Outputs that follow references, a subset of ``measured`` (default: the measured ones when
        given, else the model's only output).
    dt : float, optional
        Controller sample time [s]; required for a continuous model, and must equal a discrete
        model's.
    integral : bool
        Integral action on the tracking errors (offset-free tracking under model error).
    feedforward : bool
        Reference feedforward ``u~ = -Kx (xf - Nx r~) + Nu r~`` ([FPW] sec. 8.4): a faster
        response, but with integral action the reference then also drives the integrators, which
        adds a zero and overshoot (about 35 % on a Bessel design). Default: the reference enters
        through the integrators only, and the response follows the regulator poles.
    estimator : {"auto", "current", "predictor"}
        ``"auto"``: the current estimator unless the model has feedthrough ``D``.
    anti_windup : {"observer", "none"}
        ``"observer"``: the observer runs on the applied (saturated) command and the integrators
        use back-calculation with ``tracking_time`` (default :func:`_tracking_time`).
    tracking_time : float, optional
        Back-calculation time constant ``Tt`` [s] of the integrators, ``>= dt`` (under saturation
        they decay with ``1 - dt/Tt`` per sample). Default :func:`_tracking_time`: the geometric
        mean of the fastest and the slowest regulator time constants. Used only with
        ``integral=True`` and ``anti_windup="observer"``.
    u_limits : array_like, shape (nu, 2) (or (2,) for one input), optional
        ``[low, high]`` command limits per driven input [input units, absolute] (default
        unbounded), stored in the controller: the runner clips the command to them (and to the
        plant's own limits) and the anti-windup acts on the clipped command. The pole placement
        itself does not depend on them.

    Returns
    -------
    Controller
        ``kind="place"``; ``design`` holds the gains, the regulator and observer poles and the
        estimator.
    """
    dm = design_model(model, inputs=inputs, measured=measured, controlled=controlled, dt=dt)
    _state_design_checks(dm, integral, "place")
    chk.choice("anti_windup", anti_windup, ("observer", "none"))
    if not isinstance(feedforward, bool):
        raise OptionError("feedforward must be True or False")
    est = _estimator_kind(dm, estimator)
    h, n, nr = dm.dt, dm.nx, dm.nr
    m = n + (nr if integral else 0)
    kept = np.zeros(0, dtype=complex)
    if poles is None:
        wb = dm.natural_frequency() if bandwidth is None else chk.number("bandwidth", bandwidth, lo=0.0, lo_open=True)
        # the model's own stable modes well beyond the bandwidth stay where they are (moving a fast
        # valve or pressure mode down to the bandwidth needs large gains and ill-conditioned
        # placements); the rest and the integrators get the Bessel pattern at the bandwidth
        z = np.linalg.eigvals(dm.A)
        s_ = dm.continuous_poles()
        fast = np.isfinite(s_) & (s_.real < 0) & (np.abs(s_) > KEEP_FACTOR * wb)
        kept = z[fast]
        preg = np.concatenate([kept, bessel_poles(m - kept.size, wb, dt=h)])
    else:
        if bandwidth is not None:
            raise OptionError("give either poles or bandwidth, not both")
        preg = chk.poles_closed("poles", poles)
        if preg.size != m:
            raise OptionError(
                f"{m} regulator poles are needed ({n} states{f' + {nr} integrator(s)' if integral else ''}); "
                f"{preg.size} given"
            )
    if np.any(np.abs(preg) >= 1.0):
        raise OptionError("regulator poles must lie inside the unit circle (|z| < 1): they are z-plane poles")
    Aa, Ba = _augment(dm, integral)
    Ka = _place(Aa, Ba, preg, "regulator")
    if observer_poles is None:
        speed = chk.number("observer_speedup", observer_speedup, lo=0.0, lo_open=True)
        moved = preg[kept.size :]
        wmax = float(np.max(np.abs(np.log(moved.astype(complex))))) / h
        # everything observer_speedup times faster: the kept modes along their own rays (same damping)
        fast_obs = np.exp(speed * np.log(kept.astype(complex)))
        pobs = (
            np.concatenate([fast_obs, bessel_poles(n - kept.size, speed * wmax, dt=h)]) if n > kept.size else fast_obs
        )
    else:
        pobs = chk.poles_closed("observer_poles", observer_poles)
        if pobs.size != n:
            raise OptionError(f"{n} observer poles are needed (one per model state); {pobs.size} given")
        if np.any(np.abs(pobs) >= 1.0):
            raise OptionError("observer poles must lie inside the unit circle (|z| < 1)")
    if est == "current":
        L = _place(dm.A.T, (dm.C @ dm.A).T, pobs, "observer (current estimator: eig(A - L C A))").T
        K = dm.A @ L
    else:
        K = _place(dm.A.T, dm.C.T, pobs, "observer (predictor: eig(A - K C))").T
        L = np.zeros((n, dm.nm))
    Kx, Kz = Ka[:, :n], (Ka[:, n:] if integral else None)
    return _observer_controller(
        dm,
        Kx=Kx,
        Kz=Kz,
        K=K,
        L=L,
        feedforward=feedforward,
        anti_windup=anti_windup,
        tracking_time=tracking_time,
        regulator_poles=preg,
        u_limits=u_limits,
        kind="place",
        design={
            "regulator_poles": [complex(p) for p in preg],
            "observer_poles": [complex(p) for p in pobs],
            "estimator": est,
        },
    )


def _bryson_scales(dm: DesignModel, u_limits: ArrayLike | None) -> tuple[Array, Array, Array]:
    """Bryson's-rule scales ([FPE] ch. 7): the largest command deviation per input ``us`` (the
    distance from ``u0`` to the nearer finite limit, else 1), and the largest output deviations
    those command steps cause within :data:`HORIZON` samples (``sum_j max_k |S_ij[k]| us_j``,
    ``S`` the step response), for the controlled and for the measured outputs.

    The horizon keeps the scale meaningful for integrating and slow plants, whose static gain is
    infinite or far larger than anything a loop sampled at ``dt`` ever sees.
    """
    lim = chk.limits("u_limits", u_limits, dm.nu)
    room = np.minimum(dm.u0 - lim[:, 0], lim[:, 1] - dm.u0)
    us = np.where(np.isfinite(room) & (room > 0), room, 1.0)
    peak = np.abs(dm.D).copy()
    Sk = dm.D.copy()
    x = np.zeros((dm.nx, dm.nu))
    for _ in range(HORIZON):  # step response S[k] = C sum_{j<k} A^j B + D
        x = dm.A @ x + dm.B
        Sk = dm.C @ x + dm.D
        peak = np.maximum(peak, np.abs(Sk))
    ym = peak @ us
    if np.any(ym == 0) or not np.all(np.isfinite(ym)):
        raise OptionError(
            f"an output does not respond to the driven inputs within {HORIZON} samples; give Q (and W, V) explicitly"
        )
    return us, ym[dm.ic], ym


def lqg(
    model: Model,
    *,
    Q: ArrayLike | None = None,
    R: ArrayLike | None = None,
    Qi: ArrayLike | None = None,
    W: ArrayLike | None = None,
    V: ArrayLike | None = None,
    input_weight: float = 1.0,
    inputs: Names = None,
    measured: Names = None,
    controlled: Names = None,
    dt: float | None = None,
    integral: bool = True,
    feedforward: bool = False,
    estimator: Estimator = "auto",
    anti_windup: Literal["observer", "none"] = "observer",
    tracking_time: float | None = None,
    u_limits: ArrayLike | None = None,
) -> Controller:
    """LQG: discrete LQR with integral action (:func:`_dlqr`) and a steady-state Kalman filter.

    The regulator minimises ``sum x^T Q x + z^T Qi z + u~^T R u~`` on the model augmented with the
    integrators of the tracking errors ([FPW] sec. 8.5, 9.3); the estimator is the steady-state
    Kalman filter of :func:`estimators.kalman.steady_state` ([FPW] sec. 9.4) for process noise
    ``W`` and measurement noise ``V``.

    Default weights (Bryson's rule, [FPE] ch. 7), from :func:`_bryson_scales` (largest command
    deviations ``us``, the controlled-output swings they cause within 100 samples ``ys``):
    ``Q = Cc^T diag(1/ys^2) Cc``, ``R = input_weight diag(1/us^2)``,
    ``Qi = diag(1/(ys T)^2)`` with ``T`` the slowest time constant of the LQR loop without
    integrators (an error held for ``T`` costs as much as the error itself). For a SISO loop the
    design does not depend on ``us``.

    Default noise: the identified model's own innovations model when it has one (``Q = K Sigma
    K^T``, ``R = Sigma``, ``S = K Sigma``: the filter is then the model's predictor), else an
    input disturbance of 10 % of ``us`` (``W = B diag((0.1 us)^2) B^T``) and a measurement
    noise of 1 % of the measured outputs' swings.

    Parameters
    ----------
    Q, R, Qi : array_like, optional
        Shapes (nx, nx), (nu, nu), (nr, nr).
    W, V : array_like, optional
        Shapes (nx, nx), (nm, nm); give both or neither.
    input_weight : float
        ``rho > 0`` in the default ``R = rho diag(1/us^2)``: larger is gentler on the inputs.
        Unused with an explicit ``R``.
    u_limits : array_like, shape (nu, 2) (or (2,) for one input), optional
        As for :func:`place`, and they also set the scales ``us`` of the default weights and noise:
        the distance from ``u0`` to the nearer finite limit, else 1.
    Other parameters as :func:`place`.

    Returns
    -------
    Controller
        ``kind="lqg"``; ``design`` holds the gains, the weights, the noise covariances and the poles.

    Raises
    ------
    SolverError
        A Riccati equation without a stabilising solution (an uncontrollable or unobservable
        unstable mode).
    """
    from estimators.kalman import LinearGaussianModel, steady_state

    dm = design_model(model, inputs=inputs, measured=measured, controlled=controlled, dt=dt)
    _state_design_checks(dm, integral, "lqg")
    chk.choice("anti_windup", anti_windup, ("observer", "none"))
    if not isinstance(feedforward, bool):
        raise OptionError("feedforward must be True or False")
    est = _estimator_kind(dm, estimator)
    rho = chk.number("input_weight", input_weight, lo=0.0, lo_open=True)
    n, nu, nm, nr = dm.nx, dm.nu, dm.nm, dm.nr
    us, ys, ym = _bryson_scales(dm, u_limits)
    ic = dm.ic
    Qx = dm.C[ic].T @ np.diag(1.0 / ys**2) @ dm.C[ic] if Q is None else chk.matrix("Q", Q, (n, n))
    Rm = rho * np.diag(1.0 / us**2) if R is None else chk.matrix("R", R, (nu, nu))
    if integral:
        if Qi is None:
            # the integrators' weight: an error held for the regulator's slowest time constant T
            # costs as much as the error itself (T from the LQR without integral action)
            _, p0 = _dlqr(dm.A, dm.B, Qx, Rm)
            T = _time_constants(p0, dm.dt)[1]
            Qz = np.diag(1.0 / (ys * T) ** 2)
        else:
            Qz = chk.matrix("Qi", Qi, (nr, nr))
        Qa = scipy.linalg.block_diag(Qx, Qz)
    else:
        if Qi is not None:
            raise OptionError("Qi weights the integrators; it needs integral=True")
        Qa = Qx
    for name, M in (("Q", Qa), ("R", Rm)):
        if not np.allclose(M, M.T, rtol=1e-10, atol=0.0):
            raise OptionError(f"{name} must be symmetric")
    if np.min(np.linalg.eigvalsh(0.5 * (Qa + Qa.T))) < -1e-12 * max(1.0, np.max(np.abs(Qa))):
        raise OptionError("Q and Qi must be positive semidefinite")
    if np.min(np.linalg.eigvalsh(0.5 * (Rm + Rm.T))) <= 0:
        raise OptionError("R must be positive definite")
    Aa, Ba = _augment(dm, integral)
    Ka, preg = _dlqr(Aa, Ba, Qa, Rm)
    if (W is None) != (V is None):
        raise OptionError("W and V go together (process and measurement noise covariances); give both or neither")
    if W is not None:
        Wm, Vm, Sm = chk.matrix("W", W, (n, n)), chk.matrix("V", V, (nm, nm)), None
        noise = "given"
    elif dm.noise is not None:
        Wm, Vm, Sm = dm.noise
        noise = "model"
    else:
        Wm = dm.B @ np.diag((0.1 * us) ** 2) @ dm.B.T
        Vm = np.diag((0.01 * ym) ** 2)
        Sm = None
        noise = "default"
    # the filter in balanced coordinates x = T xb too: K = T Kb, L = T Lb
    Tk = state_scaling(dm.A)
    Ab, Bb, Cb = scale_states(Tk, dm.A, dm.B, dm.C)
    lg = LinearGaussianModel(
        A=Ab, B=Bb, C=Cb, D=dm.D, Q=Wm / np.outer(Tk, Tk), R=Vm,
        S_cross=None if Sm is None else Sm / Tk[:, None], dt=dm.dt,
    )  # fmt: skip
    ss = steady_state(lg)
    K = Tk[:, None] * np.asarray(ss.K)
    L = Tk[:, None] * np.asarray(ss.L) if est == "current" else np.zeros((n, nm))
    Kx, Kz = Ka[:, :n], (Ka[:, n:] if integral else None)
    est_poles = np.linalg.eigvals(dm.A - K @ dm.C)
    return _observer_controller(
        dm,
        Kx=Kx,
        Kz=Kz,
        K=K,
        L=L,
        feedforward=feedforward,
        anti_windup=anti_windup,
        tracking_time=tracking_time,
        regulator_poles=preg,
        u_limits=u_limits,
        kind="lqg",
        design={
            "Q": Qx.tolist(),
            "R": Rm.tolist(),
            "Qi": Qa[n:, n:].tolist() if integral else None,
            "W": np.asarray(Wm).tolist(),
            "V": np.asarray(Vm).tolist(),
            "noise": noise,
            "regulator_poles": [complex(p) for p in preg],
            "observer_poles": [complex(p) for p in est_poles],
            "estimator": est,
        },
    )


# ---------------------------------------------------------------------------------------------
# two degrees of freedom
# ---------------------------------------------------------------------------------------------
def two_dof(
    feedback: Controller,
    model: Model | None = None,
    *,
    feedforward: Literal["static", "none"] = "static",
    prefilter_time: float | None = None,
) -> Controller:
    """Feedforward plus feedback: a reference prefilter and a static model-inverse feedforward.

    ::

        rf[k] = a rf[k-1] + (1 - a) r~[k],   a = exp(-dt / Tp)        (first-order prefilter, ZOH pole)
        u     = u_feedback(rf, y) + Kff rf,  Kff = pinv(G0)            (G0: DC gain, controlled <- driven)

    The prefilter slows the reference the feedback sees (less overshoot, less saturation); the
    feedforward supplies the steady command at once so the feedback only corrects the model
    error. The anti-windup of ``feedback`` is kept (the prefilter is not in the loop).

    Parameters
    ----------
    feedback : Controller
    model : IdentifiedModel or control.StateSpace, optional
        The design model; needed for ``feedforward="static"``.
    feedforward : {"static", "none"}
        ``"static"`` is refused for a feedback that already feeds the reference forward (the
        observer designs with ``feedforward=True``).
    prefilter_time : float, optional
        ``Tp`` [s]; no prefilter when None.
    """
    if not isinstance(feedback, Controller):
        raise OptionError(f"feedback must be a Controller, got {type(feedback).__name__}")
    chk.choice("feedforward", feedforward, ("static", "none"))
    if feedforward == "none" and prefilter_time is None:
        raise OptionError(
            "two_dof without feedforward and without a prefilter adds nothing; give prefilter_time or "
            "feedforward='static'"
        )
    h, nu, nm, nr, nc = feedback.dt, feedback.nu, feedback.nm, feedback.nr, feedback.nc
    Kff = np.zeros((nu, nr))
    if feedforward == "static":
        if feedback.design.get("feedforward"):
            raise OptionError(
                f"the {feedback.kind} controller already feeds the reference forward; use feedforward='none'"
            )
        if model is None:
            raise OptionError("static feedforward needs the design model (the model inverse of its static gain)")
        dm = design_model(
            model, inputs=feedback.inputs, measured=feedback.measured, controlled=feedback.controlled, dt=h
        )
        if dm.integrating:
            raise OptionError(
                "the model integrates: its static inverse is zero; use a prefilter or an observer design with "
                "feedforward"
            )
        Kff = np.linalg.pinv(dm.gain())
    npf = 0 if prefilter_time is None else nr
    a = 0.0
    if prefilter_time is not None:
        Tp = chk.number("prefilter_time", prefilter_time, lo=0.0, lo_open=True)
        a = math.exp(-h / Tp)
    # feedback's inputs w' = [rf~; y~] = Ms s + Mw w (s = rf[k-1] the prefilter state)
    Ms = np.vstack([a * np.eye(npf), np.zeros((nm, npf))]) if npf else np.zeros((nr + nm, 0))
    Mw = np.eye(nr + nm)
    if npf:
        Mw[:nr, :nr] = (1.0 - a) * np.eye(nr)
    Af, Bf, Cf, Df, Awf = feedback.Ac, feedback.Bc, feedback.Cc, feedback.Dc, feedback.Aw
    # rf~ = Er (Ms s + Mw w): the first nr entries of w'
    Er = np.hstack([np.eye(nr), np.zeros((nr, nm))])
    Ac = np.zeros((npf + nc, npf + nc))
    Bc = np.zeros((npf + nc, nr + nm))
    if npf:
        Ac[:npf, :npf] = a * np.eye(nr)
        Bc[:npf, :nr] = (1.0 - a) * np.eye(nr)
    Ac[npf:, :npf] = Bf @ Ms
    Ac[npf:, npf:] = Af
    Bc[npf:] = Bf @ Mw
    Cc = np.hstack([Df @ Ms + Kff @ Er @ Ms, Cf])
    Dc = Df @ Mw + Kff @ Er @ Mw
    Aw = np.vstack([np.zeros((npf, nu)), Awf])
    return Controller(
        Ac=Ac,
        Bc=Bc,
        Cc=Cc,
        Dc=Dc,
        Aw=Aw,
        dt=h,
        inputs=feedback.inputs,
        measured=feedback.measured,
        controlled=feedback.controlled,
        u0=feedback.u0,
        y0=feedback.y0,
        u_limits=feedback.u_limits,
        kind=f"2dof-{feedback.kind}",
        design={
            "feedback": thaw(feedback.design),
            "feedback_kind": feedback.kind,
            "static_feedforward": Kff.tolist(),
            "prefilter_time": prefilter_time,
            "feedforward": True if feedforward == "static" else bool(feedback.design.get("feedforward")),
        },
    )
