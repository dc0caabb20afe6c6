"""The seed-system studies of issue 10: load emulation (resistive against direct control) and
dimensional similitude of a full-size and a scaled vehicle through identification.

Load emulation (Alleyne et al., IEEE CSM 2003, the hydraulic load emulator)
-------------------------------------------------------------------------
The rig (:class:`plants.load_emulator.LoadEmulator`) must make its load-loop pressure ``y = P_L``
respond to the *driving signal* ``d`` (the shaft speed that the power train under test imposes)
as the actual machine load would: ``y = G_L d`` (:func:`plants.load_emulator.actual_load_model`).
Its load valve obeys ``y = G_p d + G_a u``: ``G_a`` the actuator (valve current to pressure),
``G_p`` the valve's own passive pressure-flow characteristic. The 1-DOF model-reference loop
feeds the emulation error through ``K``::

    e = G_L d - y,    u = K e.

* **resistive** set-up (this rig: the valve can only dissipate, and its passive path is always
  there): ``y / d = H_res = (G_p + G_a K G_L) / (1 + G_a K) = S G_p + T G_L``;
* **direct** set-up (an active load actuator whose output is the controller's torque, whatever
  the driving signal does): ``y / d = H_dir = G_a K G_L / (1 + G_a K) = T G_L``,

with ``S = 1 / (1 + G_a K)``, ``T = 1 - S``. Where the loop gain is high, ``K G_a >> 1``, both
give ``G_L``; above the loop bandwidth ``T -> 0``, so the direct loop rolls off with the actuator
while the resistive loop falls back to the open-loop plant ``G_p`` (``H_res - G_p = T (G_L -
G_p)``, ``H_res - G_L = S (G_p - G_L)``). :func:`load_emulation_study` shows both on the
identified models and checks the resistive loop on the nonlinear rig.

``K`` is an H-infinity mixed-sensitivity design on the identified actuator (:func:`design_emulator`,
:func:`mixsyn`): ``min || [W1 S; W2 K S; W3 T] ||_inf``. With slycot the generalised plant from
:func:`control.augw` goes to SLICOT's ``SB10AD`` (the routine behind :func:`control.hinfsyn`),
called with a finite initial ``gamma`` and bisection only: control 0.10.2's ``hinfsyn`` passes
``gamma = 1e100`` with the default bisection-then-scan job, which ran for minutes on the
identified actuator (measured). Without slycot, :func:`hinfsyn_riccati` solves the same problem
with scipy: the two Riccati equations of Glover & Doyle (1988) in the general form of Zhou, Doyle
& Glover (*Robust and Optimal Control*, 1996, ch. 17) and a bisection on ``gamma``. The tests
check that both give the same ``gamma``.

Dimensional similitude (the scaled vehicle)
-------------------------------------------
:func:`similitude_study` identifies the full-size car and its 1:10 similar rig vehicle
(:mod:`plants.bicycle`) from PRBS steering records with rig sensor noise (:func:`sysid.subspace.n4sid`),
converts the models to continuous time (:func:`plants.pi_groups.d2c`) and to dimensionless form
(``t* = t U / L``, ``r* = r L / U``, ``a_y* = a_y L / U^2``), and compares their frequency
responses; then sweeps speed and cornering stiffness (ratio fixed) over the same ``Pi3`` values and
compares the dimensionless eigenvalues and the ``Pi3`` they imply.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import control
import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from plants.base import OperatingPoint
from plants.bicycle import (
    Bicycle,
    BicycleParams,
    BicyclePi,
    bicycle_locus,
    bicycle_pi,
    pi3_from_eigenvalues,
    scaled_params,
)
from plants.load_emulator import (
    ActualLoadParams,
    LoadEmulator,
    actual_load_model,
    actual_load_pressure,
)
from plants.pi_groups import d2c, frequency_response, nondimensionalize
from plants.rig import Excitation, Sensor, experiment
from sysid.arx import arx
from sysid.data import Experiment, select
from sysid.errors import DataError, OptionError, SolverError
from sysid.models import IdentifiedModel, scale_states, statespace
from sysid.subspace import n4sid

__all__ = [
    "HinfResult",
    "hinfsyn_riccati",
    "mixsyn",
    "MixsynWeights",
    "load_loop_experiments",
    "load_loop_data",
    "identify_load_loop",
    "EmulationDesign",
    "design_emulator",
    "emulation_response",
    "emulation_operating_point",
    "run_emulation",
    "line_response",
    "LoadEmulationStudy",
    "load_emulation_study",
    "identify_bicycle",
    "dimensionless_identified",
    "SimilitudeStudy",
    "similitude_study",
]

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]
HinfMethod = Literal["auto", "slycot", "riccati"]
Setup = Literal["resistive", "direct"]


def _check_seed(seed: object) -> None:
    if not isinstance(seed, int | np.integer) or isinstance(seed, bool) or seed < 0:
        raise OptionError(f"seed={seed!r} must be a non-negative integer")


def _slycot_available() -> bool:
    try:
        import slycot  # noqa: F401
    except ImportError:
        return False
    return True


# ---------------------------------------------------------------------------------------------
# H-infinity synthesis
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class HinfResult:
    """An H-infinity controller for a generalised plant.

    Attributes
    ----------
    K : control.StateSpace
        Continuous controller, ``u = K y`` (the measurement-to-control convention of
        :func:`control.hinfsyn`).
    gamma : float
        The achieved bound ``||F_l(P, K)||_inf < gamma``.
    method : {"slycot", "riccati"}
    """

    K: control.StateSpace
    gamma: float
    method: str


def _mats(sys: control.StateSpace) -> tuple[Array, Array, Array, Array]:
    return tuple(np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))  # type: ignore[return-value]


def _stable_subspace(H: Array, n: int) -> Array | None:
    """``X = U21 U11^-1`` from the stable invariant subspace of a Hamiltonian, or None.

    None when ``H`` has eigenvalues on (or numerically at) the imaginary axis or ``U11`` is
    singular: then ``X = Ric(H)`` does not exist (Zhou, Doyle & Glover 1996, sec. 13.2).
    """
    ev = np.linalg.eigvals(H)
    scale = 1.0 + float(np.max(np.abs(ev)))
    if np.min(np.abs(ev.real)) <= 1e-10 * scale:
        return None
    T, Z, sdim = scipy.linalg.schur(H, output="real", sort="lhp")
    if sdim != n:
        return None
    U11, U21 = Z[:n, :n], Z[n:, :n]
    if np.linalg.cond(U11) > 1e12:
        return None
    X = np.linalg.solve(U11.T, U21.T).T
    return 0.5 * (X + X.T)


def _hinf_riccati_pair(
    A: Array, B1: Array, B2: Array, C1: Array, C2: Array, D12: Array, D21: Array, gamma: float
) -> tuple[Array, Array] | None:
    """``(X, Y)`` when ``gamma`` is achievable (ZDG 1996, ch. 17, D11 = 0, D12'D12 = I, D21 D21' = I)."""
    n = A.shape[0]
    g2 = gamma**-2
    Ax = A - B2 @ D12.T @ C1
    Ct = (np.eye(D12.shape[0]) - D12 @ D12.T) @ C1  # C1 projected off the range of D12
    Hx = np.block([[Ax, g2 * B1 @ B1.T - B2 @ B2.T], [-Ct.T @ Ct, -Ax.T]])
    X = _stable_subspace(Hx, n)
    if X is None:
        return None
    Ay = A - B1 @ D21.T @ C2
    Bt = B1 @ (np.eye(D21.shape[1]) - D21.T @ D21)  # B1 projected off the row space of D21
    Jy = np.block([[Ay.T, g2 * C1.T @ C1 - C2.T @ C2], [-Bt @ Bt.T, -Ay]])
    Y = _stable_subspace(Jy, n)
    if Y is None:
        return None
    tol = 1e-9 * max(1.0, float(np.max(np.abs(X))), float(np.max(np.abs(Y))))
    if np.min(np.linalg.eigvalsh(X)) < -tol or np.min(np.linalg.eigvalsh(Y)) < -tol:
        return None
    # coupling condition rho(X Y) < gamma^2
    if float(np.max(np.abs(np.linalg.eigvals(X @ Y)))) >= gamma**2:
        return None
    return X, Y


def hinfsyn_riccati(
    P: control.StateSpace, nmeas: int, ncon: int, *, rtol: float = 1e-4, gamma_max: float = 1e8
) -> HinfResult:
    """H-infinity synthesis with scipy only: bisection on ``gamma`` and the central controller.

    The generalised plant ``P`` has inputs ``[w, u]`` (``u`` the last ``ncon``) and outputs
    ``[z, y]`` (``y`` the last ``nmeas``), as for :func:`control.hinfsyn`. Requirements: ``D11 =
    0`` (use strictly proper performance weights on ``w``), ``D12`` full column rank, ``D21``
    full row rank, (A, B2) stabilisable, (C2, A) detectable. After scaling ``u`` and ``y`` so that
    ``D12'D12 = I``, ``D21 D21' = I``, ``gamma`` is achievable iff (Zhou, Doyle & Glover,
    *Robust and Optimal Control*, 1996, ch. 17; Glover & Doyle, Systems & Control Letters 11,
    1988)::

        X = Ric [[A - B2 D12'C1, g^-2 B1B1' - B2B2'], [-C1'(I - D12D12')C1, -(A - B2 D12'C1)']] >= 0
        Y = Ric [[(A - B1 D21'C2)', g^-2 C1'C1 - C2'C2], [-B1(I - D21'D21)B1', -(A - B1 D21'C2)]] >= 0
        rho(X Y) < g^2

    and the central controller is ``K = [[A_hat, -Z L], [F, 0]]`` with ``F = -(D12'C1 + B2'X)``,
    ``L = -(B1 D21' + Y C2')``, ``Z = (I - g^-2 Y X)^-1``,
    ``A_hat = A + g^-2 B1 B1'X + B2 F + Z L (C2 + g^-2 D21 B1'X)``. A non-zero ``D22`` is removed
    first and put back as ``K = K0 (I + D22 K0)^-1``.

    Parameters
    ----------
    P : control.StateSpace
        Continuous generalised plant.
    nmeas, ncon : int
        Numbers of measurements and of control inputs.
    rtol : float
        Relative width of the final ``gamma`` bracket (the controller is built at its upper end).
    gamma_max : float
        Largest ``gamma`` tried before giving up.

    Raises
    ------
    OptionError
        A discrete plant, ``D11 != 0``, rank-deficient ``D12`` or ``D21``.
    SolverError
        No ``gamma <= gamma_max`` is achievable, or the closed loop is not stable.
    """
    if not isinstance(P, control.StateSpace) or not P.isctime():
        raise OptionError("P must be a continuous-time control.StateSpace")
    A, B, C, D = _mats(P)
    # a diagonal state scaling changes neither the problem nor the controller's input-output map,
    # but the Schur-based Riccati solutions need it: control.augw without slycot realises the
    # weights through scipy's tf2ss, with entries from 1e-5 to 1e8 (residuals of 1e2 unscaled)
    A, B, C = _balanced(A, B, C)
    n, m = B.shape
    p = C.shape[0]
    if not (0 < ncon < m and 0 < nmeas < p):
        raise OptionError(f"ncon={ncon} and nmeas={nmeas} must leave disturbance inputs and performance outputs")
    if not (rtol > 0 and math.isfinite(rtol)):
        raise OptionError(f"rtol={rtol!r} must be positive")
    B1, B2 = B[:, : m - ncon], B[:, m - ncon :]
    C1, C2 = C[: p - nmeas], C[p - nmeas :]
    D11, D12 = D[: p - nmeas, : m - ncon], D[: p - nmeas, m - ncon :]
    D21, D22 = D[p - nmeas :, : m - ncon], D[p - nmeas :, m - ncon :]
    if np.max(np.abs(D11), initial=0.0) > 1e-12 * max(1.0, float(np.max(np.abs(D)))):
        raise OptionError("the Riccati H-infinity path needs D11 = 0; make the weights on w strictly proper")
    R12 = D12.T @ D12
    R21 = D21 @ D21.T
    if np.linalg.matrix_rank(R12) < ncon or np.linalg.matrix_rank(R21) < nmeas:
        raise OptionError("D12 must have full column rank and D21 full row rank (weight the control and the noise)")
    Su = np.linalg.inv(scipy.linalg.sqrtm(R12).real)  # u = Su u~: D12'D12 -> I
    Sy = np.linalg.inv(scipy.linalg.sqrtm(R21).real)  # y~ = Sy y: D21 D21' -> I
    B2n, D12n = B2 @ Su, D12 @ Su
    C2n, D21n, D22n = Sy @ C2, Sy @ D21, Sy @ D22 @ Su

    def central(g: float) -> control.StateSpace | None:
        """The central controller at ``g`` if the Riccati pair exists and it stabilises ``P``."""
        pair = _hinf_riccati_pair(A, B1, B2n, C1, C2n, D12n, D21n, g)
        if pair is None:
            return None
        X, Y = pair
        g2 = g**-2
        F = -(D12n.T @ C1 + B2n.T @ X)
        Lm = -(B1 @ D21n.T + Y @ C2n.T)
        M = np.eye(n) - g2 * Y @ X
        if np.linalg.cond(M) > 1e12:  # at the optimum I - Y X / g^2 turns singular (ZDG sec. 16.2)
            return None
        Z = np.linalg.inv(M)
        Ahat = A + g2 * B1 @ B1.T @ X + B2n @ F + Z @ Lm @ (C2n + g2 * D21n @ B1.T @ X)
        Bk, Ck = -Z @ Lm, F
        # D22: K = K0 (I + D22 K0)^-1 (K0 strictly proper)
        Ak = Ahat - Bk @ D22n @ Ck
        Acl = np.block([[A, B2 @ Su @ Ck], [Bk @ Sy @ C2, Ak + Bk @ Sy @ D22 @ Su @ Ck]])
        if not np.all(np.isfinite(Acl)) or np.max(np.linalg.eigvals(Acl).real) >= 0:
            return None  # rounding at a gamma the Hamiltonian tests let through
        return control.ss(Ak, Bk @ Sy, Su @ Ck, np.zeros((ncon, nmeas)))

    # bisection on gamma, a gamma counting as achievable when its central controller exists and
    # stabilises the plant (the Riccati tests alone accept, on some LAPACK builds, gammas a few
    # tens of per cent below the optimum, whose controllers then break down)
    hi = 1.0
    K = central(hi)
    while K is None:
        hi *= 2.0
        if hi > gamma_max:
            raise SolverError(
                f"no H-infinity controller with gamma <= {gamma_max:g}: check stabilisability/detectability of P"
            )
        K = central(hi)
    lo = hi / 2.0
    while lo > 1e-12:
        K_lo = central(lo)
        if K_lo is None:
            break
        hi, lo, K = lo, lo / 2.0, K_lo
    while hi / lo > 1.0 + rtol:
        mid = math.sqrt(hi * lo)
        K_mid = central(mid)
        if K_mid is None:
            lo = mid
        else:
            hi, K = mid, K_mid
    return HinfResult(K=K, gamma=float(hi), method="riccati")


def _hinfsyn_slycot(P: control.StateSpace, nmeas: int, ncon: int, *, rtol: float) -> HinfResult:
    """SLICOT SB10AD (Glover-Doyle formulas; bisection on gamma from a finite start)."""
    from slycot import sb10ad
    from slycot.exceptions import SlycotError

    A, B, C, D = _mats(P)
    n, m = B.shape
    p = C.shape[0]
    gamma0 = 1e3
    for _ in range(6):
        try:
            out = sb10ad(n, m, p, ncon, nmeas, gamma0, A, B, C, D, job=1, gtol=rtol)
        except SlycotError as exc:  # gamma0 not admissible: start higher
            last = exc
            gamma0 *= 1e3
            continue
        gam, Ak, Bk, Ck, Dk = out[:5]
        return HinfResult(K=control.ss(Ak, Bk, Ck, Dk), gamma=float(gam), method="slycot")
    raise SolverError(f"SLICOT SB10AD found no H-infinity controller ({str(last).strip().splitlines()[0]})")


@dataclass(frozen=True)
class MixsynWeights:
    """Mixed-sensitivity weights in frequency normalised by the actuator bandwidth (``s' = s / w_a``).

    ``W1 = w_b / (s' + w_b eps)`` (strictly proper: ``|S| <= gamma (s' + w_b eps) / w_b``, an
    integrator-like low-frequency bound), ``W2 = effort`` (control effort; also makes ``D12`` full
    rank), ``W3 = ((s' + 1/sqrt(M_t)) / (s'/100 + 1))^2`` (``|T| <= gamma M_t`` at low frequency
    and falling as ``1/w'^2`` above the actuator bandwidth ``w' = 1``, up to 100 ``w_a``).

    Attributes
    ----------
    tracking : float
        ``w_b``: the sensitivity bandwidth as a fraction of ``w_a``.
    eps : float
        Low-frequency bound on ``|S|`` (relative).
    effort : float
        ``W2`` relative to the inverse DC gain of the actuator.
    peak : float
        ``M_t``, low-frequency bound on ``|T|``.
    """

    tracking: float = 0.25
    eps: float = 1e-3
    effort: float = 0.1
    peak: float = 1.5

    def __post_init__(self) -> None:
        for k in ("tracking", "eps", "effort", "peak"):
            v = getattr(self, k)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise OptionError(f"weight {k}={v!r} must be a positive number")

    def transfer_functions(self) -> tuple[control.TransferFunction, control.TransferFunction, control.TransferFunction]:
        """``(W1, W2, W3)`` in normalised frequency."""
        wb = self.tracking
        W1 = control.tf([wb], [1.0, wb * self.eps])
        W2 = control.tf([self.effort], [1.0])
        a = 1.0 / math.sqrt(self.peak)
        W3 = control.tf([1.0, 2 * a, a * a], [1e-4, 2e-2, 1.0])
        return W1, W2, W3


def _balanced(A: Array, B: Array, C: Array) -> tuple[Array, Array, Array]:
    """``(T^-1 A T, T^-1 B, C T)`` with the diagonal ``T`` (powers of 2) that balances the system
    matrix ``[[A, B], [C, 0]]``, padded with zeros to a square (LAPACK ``dgebal``; the system
    balancing of SLICOT ``TB01ID``): numerical conditioning only."""
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    k = max(m, p)
    M = np.zeros((n + k, n + k))
    M[:n, :n], M[:n, n : n + m], M[n : n + p, :n] = A, B, C
    _, (s, _) = scipy.linalg.matrix_balance(M, permute=False, separate=True)
    return scale_states(s[:n], A, B, C)


def mixsyn(
    G: control.StateSpace,
    bandwidth: float,
    *,
    weights: MixsynWeights | None = None,
    method: HinfMethod = "auto",
    rtol: float = 1e-4,
) -> tuple[HinfResult, MixsynWeights]:
    """Mixed-sensitivity H-infinity design for a SISO continuous plant ``G``.

    The plant is normalised first (frequency by ``bandwidth``, gain by ``|G(0)|``, states
    balanced), the generalised plant is :func:`control.augw` of the normalised plant and the
    weights of :class:`MixsynWeights`, and the controller is returned in the plant's own units and
    time (``u = K e``, ``e = r - y``).

    Parameters
    ----------
    G : control.StateSpace
        Stable, proper SISO plant (a biproper ``G`` enters the generalised plant as ``D22``).
    bandwidth : float
        The actuator bandwidth ``w_a`` [rad/s] that the weights are relative to.
    weights : MixsynWeights, optional
    method : {"auto", "slycot", "riccati"}
        ``"auto"``: SLICOT when slycot is installed, else :func:`hinfsyn_riccati`.
    rtol : float
        Relative tolerance of the ``gamma`` bisection.
    """
    if method not in ("auto", "slycot", "riccati"):
        raise OptionError(f"unknown H-infinity method {method!r}; use 'auto', 'slycot' or 'riccati'")
    if not isinstance(G, control.StateSpace) or not G.isctime() or G.ninputs != 1 or G.noutputs != 1:
        raise OptionError("G must be a continuous SISO control.StateSpace")
    if not (isinstance(bandwidth, int | float) and math.isfinite(bandwidth) and bandwidth > 0):
        raise OptionError(f"bandwidth={bandwidth!r} must be a positive frequency in rad/s")
    weights = MixsynWeights() if weights is None else weights
    A, B, C, D = _mats(G)
    if A.shape[0] == 0 or np.max(np.linalg.eigvals(A).real) >= 0:
        raise OptionError("G must be a stable dynamic system: the emulator's load loop is")
    g0 = float((C @ np.linalg.solve(-A, B) + D).item())
    if g0 == 0:
        raise OptionError("G has zero DC gain; it cannot be an actuator of the emulated load")
    An, Bn, Cn = _balanced(A / bandwidth, B / bandwidth, C / g0)
    Gn = control.ss(An, Bn, Cn, D / g0)
    W1, W2, W3 = weights.transfer_functions()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # control.augw uses its own deprecated connect()
        P = control.augw(Gn, W1, W2, W3)
    use = method
    if method == "auto":
        use = "slycot" if _slycot_available() else "riccati"
    if use == "slycot":
        if not _slycot_available():
            raise OptionError("method='slycot' needs slycot; install it or use method='riccati'")
        res = _hinfsyn_slycot(P, 1, 1, rtol=rtol)
    else:
        res = hinfsyn_riccati(P, 1, 1, rtol=rtol)
    Ak, Bk, Ck, Dk = _mats(res.K)
    # back to physical time and units: K(s) = K_n(s / w_a) / g0
    K = statespace(
        Ak * bandwidth,
        Bk * bandwidth,
        Ck / g0,
        Dk / g0,
        0,
        input_names=["e"],
        output_names=["u"],
        state_names=[f"k{i + 1}" for i in range(Ak.shape[0])],
        name="K",
    )
    return HinfResult(K=K, gamma=res.gamma, method=res.method), weights


# ---------------------------------------------------------------------------------------------
# identification of the load loop
# ---------------------------------------------------------------------------------------------
#: identification protocol of the load loop: (input, amplitude, PRBS clock [s])
LOAD_LOOP_PROTOCOL: tuple[tuple[str, float, float], ...] = (
    ("u_s", 0.02, 0.02),  # the source: 2 % displacement, 20 ms clock (its band, below the drive resonance)
    ("i", 0.05, 0.002),  # the valve: 50 mA, 2 ms clock (past the relief-valve resonance)
)


def load_loop_experiments(
    plant: LoadEmulator | None = None, *, duration: float = 20.0, seed: int = 0, sensors: dict | None = None
) -> tuple[Experiment, Experiment]:
    """The two identification records of the load loop (:data:`LOAD_LOOP_PROTOCOL`).

    One PRBS on the source with the valve held (the driving signal alone moves ``P_L``: ``G_p``),
    one PRBS on the valve with the source held (``G_a``; ``omega`` still moves a little, and is
    used as measured). Sampled at the rig's ``dt`` through its sensors (default
    :attr:`~plants.load_emulator.LoadEmulator.rig_defaults`); seeds ``seed`` and ``seed + 1``.
    """
    plant = LoadEmulator() if plant is None else plant
    if not isinstance(plant, LoadEmulator):
        raise OptionError(f"plant must be a LoadEmulator, got {type(plant).__name__}")
    _check_seed(seed)
    rd = plant.rig_defaults
    if not (isinstance(duration, int | float) and math.isfinite(duration) and duration >= 100 * rd.dt):
        raise OptionError(f"duration={duration!r} must be at least 100 samples of the rig's dt={rd.dt} s")
    sens = dict(rd.sensors) if sensors is None else sensors
    recs = []
    for k, (name, amp, clock) in enumerate(LOAD_LOOP_PROTOCOL):
        exc = Excitation("prbs", duration, rd.dt, {name: amp}, clock=clock, seed=seed + k)
        recs.append(experiment(plant, exc, sensors=sens))
    return recs[0], recs[1]


def load_loop_data(exp: Experiment) -> Experiment:
    """The load-loop record of a rig experiment: inputs measured ``omega`` and commanded ``i``, output ``P_L``.

    Raises
    ------
    DataError
        The experiment lacks the channels (``omega`` and ``P_L`` outputs, ``i`` input).
    """
    if not isinstance(exp, Experiment):
        raise OptionError(f"exp must be an Experiment, got {type(exp).__name__}")
    for kind, names, need in (("output", exp.output_names, ("omega", "P_L")), ("input", exp.input_names, ("i",))):
        missing = [n for n in need if n not in names]
        if missing:
            raise DataError(f"the experiment has no {kind} {missing}; pass a load_emulator rig record")
    w = exp.y[:, exp.output_names.index("omega")]
    i = exp.u[:, exp.input_names.index("i")]
    P = exp.y[:, exp.output_names.index("P_L")]
    return Experiment(
        u=np.column_stack([w, i]),
        y=P[:, None],
        dt=exp.dt,
        input_names=["omega", "i"],
        output_names=["P_L"],
        input_units=["rad/s", "A"],
        output_units=["Pa"],
        meta={"source": "load_loop_data", "of": dict(exp.meta.get("signal", {}))},
    )


def identify_load_loop(source: Experiment, valve: Experiment, *, order: int = 3) -> IdentifiedModel:
    """ARX model of the load loop ``P_L = G_p omega + G_a i`` from the two protocol records.

    ``G_p`` comes from the source record (the valve held): a SISO least-squares ARX
    ``[order, order, 0]`` from the measured ``omega`` (no delay: the load pressure answers the
    speed within a sample, the relief-valve loop being at 1.4e3 rad/s). ``G_a`` comes from the
    valve record: a two-input IV4 ARX ``[order, [order, order], [0, 1]]`` (``i`` zero-order held,
    one sample of delay; ``omega``, which the valve moves a little through the shaft, as a second
    input), of which the ``i`` column is kept. The two columns are stacked into one model
    (block-diagonal ``A``). Default ``order = 3``: the load loop has three states (``P_L``, the
    main poppet, the pilot).

    Why not one joint model, and why not subspace identification: in a joint fit the valve's
    1 MPa pressure swings dominate the loss and ``G_p`` (tens of kPa) came out 4-8 % low
    (measured); and the measured driving signal is smooth (the drive train low-passes the
    source), so its future is nearly a linear function of its past and the oblique projection of
    the subspace methods is ill-conditioned (n4sid's ``G_p`` was off by a factor of 5).

    Parameters
    ----------
    source, valve : Experiment
        Rig records of :func:`load_loop_experiments` (or their :func:`load_loop_data`).
    order : int
        ARX orders ``na = nb``.

    Returns
    -------
    IdentifiedModel
        Discrete, inputs ``omega`` [rad/s] and ``i`` [A], output ``P_L`` [Pa]; ``u0 = (mean
        omega of the source record, mean i of the valve record)``, ``y0`` the mean ``P_L`` of the
        source record; ``fit = {"source": ..., "valve": ...}``.
    """
    if not (isinstance(order, int) and order >= 1):
        raise OptionError(f"order={order!r} must be a positive integer")
    for r in (source, valve):
        if not isinstance(r, Experiment):
            raise OptionError(f"source and valve must be Experiments (rig records), got {type(r).__name__}")
    src, val = (
        r if (tuple(r.input_names), tuple(r.output_names)) == (("omega", "i"), ("P_L",)) else load_loop_data(r)
        for r in (source, valve)
    )
    if src.dt != val.dt:
        raise DataError(f"the source and valve records have sample times {src.dt} and {val.dt} s; use one rig rate")
    mp = arx(select(src, inputs=["omega"]), order, order, 0, method="ls").model
    ma = arx(val, order, [[order, order]], [[0, 1]], method="iv4").model
    Ap, Bp, Cp, Dp = (np.asarray(m) for m in (mp.A, mp.B, mp.C, mp.D))
    Aa, Ba, Ca, Da = (np.asarray(m) for m in (ma.A, ma.B, ma.C, ma.D))
    n1, n2 = Ap.shape[0], Aa.shape[0]
    A = scipy.linalg.block_diag(Ap, Aa)
    B = np.zeros((n1 + n2, 2))
    B[:n1, 0] = Bp[:, 0]
    B[n1:, 1] = Ba[:, 1]
    sys = statespace(
        A,
        B,
        np.hstack([Cp, Ca]),
        np.array([[Dp[0, 0], Da[0, 1]]]),
        src.dt,
        input_names=["omega", "i"],
        output_names=["P_L"],
        state_names=[f"p{k + 1}" for k in range(n1)] + [f"a{k + 1}" for k in range(n2)],
        name="load_loop",
    )
    return IdentifiedModel(
        sys=sys,
        u0=[float(mp.u0[0]), float(ma.u0[1])],
        y0=[float(mp.y0[0])],
        input_units=("rad/s", "A"),
        output_units=("Pa",),
        method="arx",
        orders={"G_p": dict(mp.orders), "G_a": dict(ma.orders)},
        fit={"source": dict(mp.fit), "valve": dict(ma.fit)},
        provenance={
            "procedure": "sysid.seed_systems.identify_load_loop: G_p by LS ARX on the source record, G_a by IV4 ARX "
            "on the valve record, stacked",
        },
    )


# ---------------------------------------------------------------------------------------------
# emulation design and loops
# ---------------------------------------------------------------------------------------------
def _tustin_d2c(sys: control.StateSpace) -> control.StateSpace:
    """Continuous system with ``G_c(s) = G_d(z)`` at ``z = (1 + s dt/2)/(1 - s dt/2)`` (inverse bilinear map).

    With ``M = (I + A)^-1``, ``alpha = 2/dt``: ``A_c = alpha M (A - I)``, ``B_c = 2 alpha M B``,
    ``C_c = C M``, ``D_c = D - C M B`` (substituting the map into ``C (zI - A)^-1 B + D``). A
    controller designed on ``G_c`` and mapped back with :func:`control.sample_system` ``"tustin"``
    gives a discrete loop whose ``S`` and ``T`` are exactly the design's, frequency-warped.
    """
    A, B, C, D = _mats(sys)
    dt = float(sys.dt)
    n = A.shape[0]
    M = np.linalg.inv(np.eye(n) + A)
    alpha = 2.0 / dt
    return statespace(
        alpha * M @ (A - np.eye(n)),
        2.0 * alpha * M @ B,
        C @ M,
        D - C @ M @ B,
        0,
        input_names=list(sys.input_labels),
        output_names=list(sys.output_labels),
        name=sys.name,
    )


def _bandwidth(sys: control.StateSpace, *, level_db: float = -3.0) -> float:
    """Lowest frequency [rad/s] where ``|G|`` falls ``level_db`` below ``|G(0)|`` (below Nyquist for discrete)."""
    dt = sys.dt
    wmax = math.pi / float(dt) if sys.isdtime(strict=True) else 1e6
    w = np.logspace(-3, math.log10(wmax) - 1e-9, 4000)
    g = np.abs(frequency_response(sys, w)[:, 0, 0])
    below = np.flatnonzero(g < g[0] * 10 ** (level_db / 20))
    if below.size == 0:
        raise OptionError("the actuator model does not roll off below the Nyquist frequency; it cannot be an actuator")
    k = int(below[0])
    if k == 0:
        return float(w[0])
    # log-linear interpolation of the crossing
    t = (math.log(g[k - 1]) - math.log(g[0] * 10 ** (level_db / 20))) / (math.log(g[k - 1]) - math.log(g[k]))
    return float(math.exp(math.log(w[k - 1]) + t * (math.log(w[k]) - math.log(w[k - 1]))))


@dataclass(frozen=True)
class EmulationDesign:
    """A load-emulation controller designed on an identified load-loop model.

    Attributes
    ----------
    model : IdentifiedModel
        The identified discrete load loop (inputs ``omega``, ``i``; output ``P_L``).
    Gp_d, Ga_d : control.StateSpace
        Its two columns: the passive load and the actuator, discrete.
    GL, GL_d : control.StateSpace
        The reference load model, continuous and discretised (Tustin) at the model's ``dt``.
    K, K_d : control.StateSpace
        The controller, continuous (designed on the bilinear-mapped actuator) and its Tustin
        discretisation (run at ``dt``), error [Pa] to current [A].
    hinf : HinfResult
        ``gamma`` and the method (in normalised units).
    weights : MixsynWeights
    omega_a : float
        Identified actuator bandwidth [rad/s] (-3 dB of ``Ga_d``).
    dt : float
    """

    model: IdentifiedModel
    Gp_d: control.StateSpace
    Ga_d: control.StateSpace
    GL: control.StateSpace
    GL_d: control.StateSpace
    K: control.StateSpace
    K_d: control.StateSpace
    hinf: HinfResult
    weights: MixsynWeights
    omega_a: float
    dt: float


def design_emulator(
    model: IdentifiedModel,
    GL: control.StateSpace | None = None,
    *,
    weights: MixsynWeights | None = None,
    method: HinfMethod = "auto",
) -> EmulationDesign:
    """Design the load-emulation controller ``K`` on an identified load-loop model.

    The actuator column ``G_a`` is mapped to continuous time by the inverse bilinear transform,
    ``K`` is the mixed-sensitivity design :func:`mixsyn` with the weights relative to the identified
    actuator bandwidth, and ``K`` is mapped back with Tustin: the discrete loop then has exactly
    the designed ``S`` and ``T`` (frequency-warped by ``tan``, 0.02 % at the actuator bandwidth).

    Parameters
    ----------
    model : IdentifiedModel
        Discrete load-loop model with inputs ``omega`` and ``i`` and output ``P_L``
        (:func:`identify_load_loop`).
    GL : control.StateSpace, optional
        Continuous reference load model ``omega -> P_L`` (default
        :func:`plants.load_emulator.actual_load_model`).
    weights : MixsynWeights, optional
    method : {"auto", "slycot", "riccati"}
    """
    if not isinstance(model, IdentifiedModel):
        raise OptionError(f"model must be an IdentifiedModel, got {type(model).__name__}")
    if model.dt <= 0:
        raise OptionError("the load-loop model must be discrete (identified from sampled data)")
    if tuple(model.input_names) != ("omega", "i") or tuple(model.output_names) != ("P_L",):
        raise OptionError(
            f"the load-loop model must map (omega, i) to P_L, got {model.input_names} -> {model.output_names}"
        )
    GL = actual_load_model() if GL is None else GL
    if not isinstance(GL, control.StateSpace) or not GL.isctime() or (GL.ninputs, GL.noutputs) != (1, 1):
        raise OptionError("GL must be a continuous SISO control.StateSpace (shaft speed to load pressure)")
    sys = model.sys
    dt = model.dt
    A, B, C, D = _mats(sys)
    Gp_d = statespace(A, B[:, :1], C, D[:, :1], dt, input_names=["omega"], output_names=["P_L"], name="Gp")
    Ga_d = statespace(A, B[:, 1:], C, D[:, 1:], dt, input_names=["i"], output_names=["P_L"], name="Ga")
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        raise OptionError("the identified load loop is unstable; identify again (longer records, another order)")
    omega_a = _bandwidth(Ga_d)
    # the bilinear image of the strictly proper G_a is biproper (D_c = -C M B: its gain at the
    # Nyquist frequency, which the map sends to s = infinity); the design keeps it
    Ga_c = _tustin_d2c(Ga_d)
    hinf, w = mixsyn(Ga_c, omega_a, weights=weights, method=method)
    K_d = control.sample_system(hinf.K, dt, method="tustin")
    GL_d = control.sample_system(GL, dt, method="tustin")
    return EmulationDesign(
        model=model,
        Gp_d=Gp_d,
        Ga_d=Ga_d,
        GL=GL,
        GL_d=GL_d,
        K=hinf.K,
        K_d=K_d,
        hinf=hinf,
        weights=w,
        omega_a=omega_a,
        dt=dt,
    )


def emulation_response(design: EmulationDesign, w: ArrayLike, *, setup: Setup = "resistive") -> CArray:
    """The emulator's response ``y / d`` at frequencies ``w`` [rad/s] (discrete loop at ``dt``).

    ``"resistive"``: ``(G_p + G_a K G_L) / (1 + G_a K)``; ``"direct"``: ``G_a K G_L / (1 + G_a K)``
    (module docstring), all discrete, evaluated on ``z = e^{j w dt}``.

    Returns
    -------
    ndarray, shape (len(w),), complex [Pa per rad/s]
    """
    if not isinstance(design, EmulationDesign):
        raise OptionError(f"design must be an EmulationDesign, got {type(design).__name__}")
    if setup not in ("resistive", "direct"):
        raise OptionError(f"unknown set-up {setup!r}; use 'resistive' or 'direct'")
    w = np.asarray(w, dtype=float).ravel()
    Gp = frequency_response(design.Gp_d, w)[:, 0, 0]
    Ga = frequency_response(design.Ga_d, w)[:, 0, 0]
    K = frequency_response(design.K_d, w)[:, 0, 0]
    GL = frequency_response(design.GL_d, w)[:, 0, 0]
    L = Ga * K
    if setup == "resistive":
        return (Gp + L * GL) / (1.0 + L)
    return L * GL / (1.0 + L)


def emulation_operating_point(
    plant: LoadEmulator, load: ActualLoadParams | None = None, *, u_s: float | None = None
) -> OperatingPoint:
    """The rig's operating point that emulates the load's steady torque at the steady shaft speed.

    ``P_L = T_L(omega) / D_g`` (:func:`plants.load_emulator.actual_load_pressure`) is held and the
    valve current solved, at the source command ``u_s`` (default the nominal). A fixed-point
    iteration on ``omega`` (the load torque changes the speed only through leakage) converges in
    a few steps.
    """
    if not isinstance(plant, LoadEmulator):
        raise OptionError(f"plant must be a LoadEmulator, got {type(plant).__name__}")
    u0 = plant.nominal_input.copy()
    if u_s is not None:
        lo, hi = plant.inputs[plant.index("input", "u_s")].limits
        if not (isinstance(u_s, int | float) and lo <= u_s <= hi):
            raise OptionError(f"u_s={u_s!r} must be a displacement command within [{lo:g}, {hi:g}]")
        u0[plant.index("input", "u_s")] = float(u_s)
    op = plant.operating_point(u0)
    for _ in range(20):
        P_ref = float(actual_load_pressure(op.x[plant.index("state", "omega")], load=load, plant_params=plant.params))
        op2 = plant.operating_point(op.u, x_guess=op.x, fix_states={"P_L": P_ref}, free_inputs=["i"])
        if abs(op2.x[plant.index("state", "omega")] - op.x[plant.index("state", "omega")]) < 1e-10:
            return op2
        op = op2
    return op


def run_emulation(
    plant: LoadEmulator,
    design: EmulationDesign,
    u_source: ArrayLike,
    *,
    load: ActualLoadParams | None = None,
    closed: bool = True,
    sensors: dict[str, Sensor] | None = None,
    seed: int = 0,
) -> Experiment:
    """Run the resistive emulation loop on the nonlinear rig, sample by sample at ``design.dt``.

    At each sample the shaft speed and ``P_L`` are measured, the reference model gives
    ``P_ref = P_ref0 + G_L,d (omega - omega0)``, and the valve current is
    ``i = i0 + K_d (P_ref - P_L)`` clipped to the valve's rated ``[0, 1] A`` (the valve can only
    set a pressure between tank and its maximum setting: it dissipates). The source command
    ``u_source`` (N,) drives the power train. ``closed=False`` holds ``i = i0`` (the open-loop
    plant with the same source record). ``sensors`` (default ideal) measure ``omega`` and ``P_L``
    as the rig's :class:`plants.rig.Sensor` models do (noise, bias, drift, quantisation), seeded
    by ``seed``.

    Returns
    -------
    Experiment
        Inputs ``u_s``, ``i`` (applied); outputs ``omega``, ``P_L`` (measured) and ``P_ref``;
        ``meta["saturated"]``: fraction of samples with the current clipped.
    """
    if not isinstance(plant, LoadEmulator):
        raise OptionError(f"plant must be a LoadEmulator, got {type(plant).__name__}")
    if not isinstance(design, EmulationDesign):
        raise OptionError(f"design must be an EmulationDesign, got {type(design).__name__}")
    us = np.asarray(u_source, dtype=float).ravel()
    lo_s, hi_s = plant.inputs[plant.index("input", "u_s")].limits
    if us.size < 2 or not np.all(np.isfinite(us)) or us.min() < lo_s or us.max() > hi_s:
        raise OptionError(f"u_source must be at least 2 finite source commands within [{lo_s:g}, {hi_s:g}]")
    dt = design.dt
    op = emulation_operating_point(plant, load, u_s=float(np.mean(us)))
    iw, iP = plant.index("output", "omega"), plant.index("output", "P_L")
    ji = plant.index("input", "i")
    lo_i, hi_i = plant.inputs[ji].limits
    w0, P0 = float(op.y[iw]), float(op.y[iP])
    i0 = float(op.u[ji])
    AL, BL, CL, DL = _mats(design.GL_d)
    AK, BK, CK, DK = _mats(design.K_d)
    xL = np.zeros(AL.shape[0])
    xK = np.zeros(AK.shape[0])
    _check_seed(seed)
    rng = np.random.default_rng(seed)
    sens = {} if sensors is None else dict(sensors)
    unknown = set(sens) - {"omega", "P_L"}
    if unknown or any(not isinstance(v, Sensor) or v.snr_db is not None for v in sens.values()):
        raise OptionError(
            "sensors must map 'omega' and/or 'P_L' to Sensor objects given by noise_std (an SNR needs the "
            "whole record, which a closed loop does not have in advance)"
        )
    s_w, s_P = sens.get("omega", Sensor()), sens.get("P_L", Sensor())

    def measure(s: Sensor, value: float, t: float) -> float:
        # the rig's sensor model (plants.rig.Sensor), one sample at a time
        m = value + s.bias + s.drift * t + s.noise_std * rng.standard_normal()
        return s.resolution * round(m / s.resolution) if s.resolution > 0 else m

    N = us.size
    U = np.empty((N, 2))
    Y = np.empty((N, 3))
    x = op.x.copy()
    u = op.u.copy()
    sat = 0
    for k in range(N):
        y = plant.output(x, u)
        wm = measure(s_w, float(y[iw]), k * dt)
        Pm = measure(s_P, float(y[iP]), k * dt)
        dw = np.array([wm - w0])
        P_ref = P0 + float((CL @ xL + DL @ dw).item())  # the reference load model G_L,d
        xL = AL @ xL + BL @ dw
        if closed:
            e = np.array([P_ref - Pm])  # emulation error
            v = i0 + float((CK @ xK + DK @ e).item())
            xK = AK @ xK + BK @ e
            i = min(max(v, lo_i), hi_i)
            sat += int(i != v)
        else:
            i = i0
        u = np.array([us[k], i])
        U[k] = u
        Y[k] = (wm, Pm, P_ref)
        x = plant.step(x, u, dt)
    return Experiment(
        u=U,
        y=Y,
        dt=dt,
        input_names=["u_s", "i"],
        output_names=["omega", "P_L", "P_ref"],
        input_units=["1", "A"],
        output_units=["rad/s", "Pa", "Pa"],
        meta={
            "plant": plant.provenance(),
            "setup": "resistive" if closed else "open loop",
            "saturated": sat / N,
            "seed": seed,
            "operating_point": op.as_dict(),
        },
    )


def line_response(d: ArrayLike, y: ArrayLike, dt: float, w: ArrayLike) -> CArray:
    """``Y(w) / D(w)`` from the DFT bins of records spanning a whole number of periods of every ``w``.

    Parameters
    ----------
    d, y : array_like, shape (N,)
        Driving signal and response over an integer number of periods of each line.
    dt : float
        Sample time [s].
    w : array_like
        Line frequencies [rad/s]; each must fall on a DFT bin ``2 pi k / (N dt)``.
    """
    d = np.asarray(d, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if d.shape != y.shape or d.size < 4:
        raise DataError(f"d and y must be equally long records, got {d.shape} and {y.shape}")
    N = d.size
    kk = np.asarray(w, dtype=float).ravel() * N * dt / (2 * math.pi)
    k = np.round(kk).astype(int)
    if np.any(np.abs(kk - k) > 1e-6) or np.any(k <= 0) or np.any(k >= N // 2):
        raise OptionError("every line frequency must be a DFT bin of the record (a whole number of periods)")
    D = np.fft.rfft(d - d.mean())[k]
    Yf = np.fft.rfft(y - y.mean())[k]
    return Yf / D


# ---------------------------------------------------------------------------------------------
# the load-emulation study
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LoadEmulationStudy:
    """Resistive against direct emulation, on the identified models and on the nonlinear rig.

    Attributes
    ----------
    design : EmulationDesign
    w : ndarray, shape (M,)
        Frequency grid [rad/s] of the figures (to 0.9 of Nyquist).
    GL, Gp, Ga, H_resistive, H_direct : ndarray, shape (M,), complex
        Reference load, identified passive load and actuator, and the two emulation responses
        (Pa per rad/s; ``Ga`` in Pa/A).
    hf_frequency : float
        ``10 omega_a`` [rad/s].
    hf_resistive_error : float
        ``|H_res - G_p| / |G_p|`` there.
    hf_direct_ratio : float
        ``|H_dir| / |G_L|`` there.
    lf_band : float
        ``omega_b / 10`` [rad/s]: a decade below the design's sensitivity bandwidth.
    lf_tracking_error : float
        ``max |H_res - G_L| / |G_L|`` for ``w <= lf_band``.
    rig_lines : ndarray
        Multisine line frequencies of the nonlinear check [rad/s].
    rig_resistive, rig_open_loop : ndarray, complex
        ``P_L / omega`` measured on the nonlinear rig with the loop closed and open.
    rig_lf_tracking_error, rig_hf_resistive_error : float
        On the rig: ``|H_res - G_L| / |G_L|`` at the lowest line and ``|H_res - G_p| / |G_p|`` at
        the line nearest ``10 omega_a``.
    identification_fit : mapping
        Fit of the load-loop model on its estimation records.
    """

    design: EmulationDesign
    w: Array
    GL: CArray
    Gp: CArray
    Ga: CArray
    H_resistive: CArray
    H_direct: CArray
    hf_frequency: float
    hf_resistive_error: float
    hf_direct_ratio: float
    lf_band: float
    lf_tracking_error: float
    rig_lines: Array
    rig_resistive: CArray
    rig_open_loop: CArray
    rig_lf_tracking_error: float
    rig_hf_resistive_error: float
    identification_fit: dict[str, Any] = field(default_factory=dict)

    def figures(self) -> dict[str, Any]:
        """The scalar results, JSON-ready."""
        return {
            "actuator_bandwidth_rad_s": self.design.omega_a,
            "gamma": self.design.hinf.gamma,
            "hinf_method": self.design.hinf.method,
            "hf_frequency_rad_s": self.hf_frequency,
            "hf_resistive_error": self.hf_resistive_error,
            "hf_direct_ratio": self.hf_direct_ratio,
            "lf_band_rad_s": self.lf_band,
            "lf_tracking_error": self.lf_tracking_error,
            "rig_lf_tracking_error": self.rig_lf_tracking_error,
            "rig_hf_resistive_error": self.rig_hf_resistive_error,
        }


def _odd_bin(f: float, base: float) -> int:
    """The odd multiple of ``base`` nearest ``f`` (odd lines: even-order distortion misses them)."""
    return int(2 * round((f / base - 1) / 2) + 1)


def _multisine(lines_k: Sequence[int], amps: Sequence[float], N: int, seed: int) -> Array:
    """Sum of sines on DFT bins ``k`` of an ``N``-sample period, random phases (unit sample time)."""
    rng = np.random.default_rng(seed)
    n = np.arange(N)
    out = np.zeros(N)
    for k, a in zip(lines_k, amps, strict=True):
        out += a * np.sin(2 * math.pi * k * n / N + rng.uniform(0, 2 * math.pi))
    return out


def load_emulation_study(
    plant: LoadEmulator | None = None,
    load: ActualLoadParams | None = None,
    *,
    seed: int = 0,
    method: HinfMethod = "auto",
    weights: MixsynWeights | None = None,
    duration: float = 20.0,
    rig_check: bool = True,
) -> LoadEmulationStudy:
    """Identify the load loop, design ``K``, and compare the resistive and direct set-ups.

    1. Identification records (:func:`load_loop_experiments`, rig sensors) and the ARX model
       (:func:`identify_load_loop`).
    2. ``K`` (:func:`design_emulator`) against the reference load ``G_L`` of ``load``.
    3. The two set-ups' responses on the identified models (:func:`emulation_response`).
    4. With ``rig_check``: the resistive loop and the open-loop rig under the same source
       multisine (lines at 0.5 rad/s, 1.5, 10.5, near ``omega_a`` and near ``10 omega_a``; ideal
       sensors, so that the lines at high frequency, where the drive train passes little of the
       source, are not buried in sensor noise), ``P_L / omega`` at the lines.
    """
    plant = LoadEmulator() if plant is None else plant
    if not isinstance(plant, LoadEmulator):
        raise OptionError(f"plant must be a LoadEmulator, got {type(plant).__name__}")
    _check_seed(seed)
    GL = actual_load_model(load, plant.params)
    r1, r2 = load_loop_experiments(plant, duration=duration, seed=seed)
    model = identify_load_loop(r1, r2)
    design = design_emulator(model, GL, weights=weights, method=method)
    dt = design.dt
    w = np.logspace(-1, math.log10(0.9 * math.pi / dt), 300)
    Gp = frequency_response(design.Gp_d, w)[:, 0, 0]
    Ga = frequency_response(design.Ga_d, w)[:, 0, 0]
    GLw = frequency_response(GL, w)[:, 0, 0]
    Hr = emulation_response(design, w, setup="resistive")
    Hd = emulation_response(design, w, setup="direct")
    w_hf = 10.0 * design.omega_a
    if w_hf >= math.pi / dt:
        raise OptionError("a decade above the actuator bandwidth lies beyond Nyquist; sample the rig faster")
    wh = np.array([w_hf])
    gp_h = frequency_response(design.Gp_d, wh)[0, 0, 0]
    gl_h = frequency_response(GL, wh)[0, 0, 0]
    hr_h = emulation_response(design, wh, setup="resistive")[0]
    hd_h = emulation_response(design, wh, setup="direct")[0]
    lf_band = design.weights.tracking * design.omega_a / 10.0
    wl = np.logspace(-2, math.log10(lf_band), 50)
    lf_err = float(
        np.max(
            np.abs(emulation_response(design, wl) - frequency_response(GL, wl)[:, 0, 0])
            / np.abs(frequency_response(GL, wl)[:, 0, 0])
        )
    )
    lines = np.zeros(0)
    rig_res = rig_ol = np.zeros(0, dtype=complex)
    rig_lf = rig_hf = math.nan
    if rig_check:
        period = 4 * math.pi  # base line 0.5 rad/s
        Np = int(round(period / dt))
        base = 2 * math.pi / (Np * dt)
        ks = sorted({1, 3, *(_odd_bin(f, base) for f in (10.5, design.omega_a, w_hf))})
        amps = [0.004 if base * k < 0.5 * design.omega_a else 0.02 for k in ks]
        settle = int(round(3.0 / dt))
        u0 = plant.nominal_input[plant.index("input", "u_s")]
        ms = _multisine(ks, amps, Np, seed)
        us = u0 + np.concatenate([ms[-settle:], ms])
        runs = []
        for closed in (True, False):
            e = run_emulation(plant, design, us, load=load, closed=closed)
            runs.append(e.y[settle:])
        lines = base * np.array(ks, dtype=float)
        rig_res = line_response(runs[0][:, 0], runs[0][:, 1], dt, lines)
        rig_ol = line_response(runs[1][:, 0], runs[1][:, 1], dt, lines)
        gl_lines = frequency_response(GL, lines)[:, 0, 0]
        rig_lf = float(abs(rig_res[0] - gl_lines[0]) / abs(gl_lines[0]))
        j = int(np.argmin(np.abs(lines - w_hf)))
        rig_hf = float(abs(rig_res[j] - rig_ol[j]) / abs(rig_ol[j]))
    return LoadEmulationStudy(
        design=design,
        w=w,
        GL=GLw,
        Gp=Gp,
        Ga=Ga,
        H_resistive=Hr,
        H_direct=Hd,
        hf_frequency=float(w_hf),
        hf_resistive_error=float(abs(hr_h - gp_h) / abs(gp_h)),
        hf_direct_ratio=float(abs(hd_h) / abs(gl_h)),
        lf_band=float(lf_band),
        lf_tracking_error=lf_err,
        rig_lines=lines,
        rig_resistive=rig_res,
        rig_open_loop=rig_ol,
        rig_lf_tracking_error=rig_lf,
        rig_hf_resistive_error=rig_hf,
        identification_fit=dict(model.fit),
    )


# ---------------------------------------------------------------------------------------------
# dimensional similitude through identification
# ---------------------------------------------------------------------------------------------
#: identified outputs: yaw rate and lateral acceleration (the gyro and accelerometer of a rig car)
BICYCLE_OUTPUTS: tuple[str, ...] = ("r", "a_y")


def identify_bicycle(
    plant: Bicycle,
    *,
    seed: int = 0,
    amplitude: float | None = None,
    duration_factor: float = 1.0,
    clock_factor: float = 1.0,
) -> IdentifiedModel:
    """Second-order n4sid model (``delta_f -> r, a_y``) of a bicycle from a PRBS rig record.

    The record follows the plant's rig settings (fixed in dimensionless time, with its sensor
    noise), its length and PRBS clock multiplied by ``duration_factor`` and ``clock_factor``;
    ``amplitude`` [rad] defaults to the rig's. ``a_y`` answers the steering at once, so ``D`` is
    estimated (``feedthrough=True``).
    """
    if not isinstance(plant, Bicycle):
        raise OptionError(f"plant must be a Bicycle, got {type(plant).__name__}")
    for k, v in (("duration_factor", duration_factor), ("clock_factor", clock_factor)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise OptionError(f"{k}={v!r} must be a positive number")
    _check_seed(seed)
    if amplitude is not None and not (isinstance(amplitude, int | float) and 0 < amplitude < 0.6):
        raise OptionError(f"amplitude={amplitude!r} must be a steering angle in (0, 0.6) rad")
    rd = plant.rig_defaults
    amp = dict(rd.amplitude) if amplitude is None else {"delta_f": float(amplitude)}
    exc = Excitation(
        "prbs",
        round(rd.duration * duration_factor / rd.dt) * rd.dt,
        rd.dt,
        amp,
        clock=rd.clock * clock_factor,
        seed=seed,
    )
    e = experiment(plant, exc, sensors=dict(rd.sensors), check_dt=False)
    return n4sid(select(e, inputs=["delta_f"], outputs=list(BICYCLE_OUTPUTS)), 2, feedthrough=True)


def dimensionless_identified(model: IdentifiedModel, plant: Bicycle) -> control.StateSpace:
    """An identified bicycle model in continuous dimensionless form (``t* = t U/L``, ``r L/U``, ``a_y L/U^2``)."""
    if not isinstance(model, IdentifiedModel) or not isinstance(plant, Bicycle):
        raise OptionError("pass an IdentifiedModel and the Bicycle it was identified on")
    sc = plant.dimensionless_scales()
    missing = [o for o in model.output_names if o not in sc]
    if missing:
        raise OptionError(f"outputs {missing} have no dimensionless scale; use outputs among {sorted(sc)}")
    return nondimensionalize(d2c(model.sys), plant.time_scale(), output_scales=[sc[o] for o in model.output_names])


@dataclass(frozen=True)
class SimilitudeStudy:
    """Full-size against scaled vehicle, and the speed and stiffness loci, from identified models.

    Attributes
    ----------
    full, scaled : BicycleParams
    pi_full, pi_scaled : BicyclePi
    w_star : ndarray, shape (M,)
        Dimensionless frequencies ``w L / U``.
    G_full, G_scaled, G_theory : ndarray, shape (M, 2), complex
        Dimensionless responses ``delta_f -> (r*, a_y*)``: identified full-size, identified scaled,
        and the dimensionless model of the groups.
    similitude_error : ndarray, shape (2,)
        ``max_w |G_scaled - G_full| / |G_full|`` per output.
    theory_error : ndarray, shape (2,)
        ``max_w |G_full - G_theory| / |G_theory|`` per output.
    pi3 : ndarray, shape (K,)
        The ``Pi3`` values of the sweeps.
    lam_speed, lam_stiffness, lam_theory : ndarray, shape (K, 2), complex
        Dimensionless eigenvalues of the identified speed-sweep and stiffness-sweep models, and of
        the locus.
    pi3_speed, pi3_stiffness : ndarray, shape (K,)
        ``Pi3`` implied by the identified eigenvalues (:func:`plants.bicycle.pi3_from_eigenvalues`).
    speeds, stiffnesses : ndarray, shape (K,)
        The sweeps' ``U`` [m/s] and ``C_af`` [N/rad].
    """

    full: BicycleParams
    scaled: BicycleParams
    pi_full: BicyclePi
    pi_scaled: BicyclePi
    w_star: Array
    G_full: CArray
    G_scaled: CArray
    G_theory: CArray
    similitude_error: Array
    theory_error: Array
    pi3: Array
    lam_speed: CArray
    lam_stiffness: CArray
    lam_theory: CArray
    pi3_speed: Array
    pi3_stiffness: Array
    speeds: Array
    stiffnesses: Array

    def figures(self) -> dict[str, Any]:
        """The scalar results, JSON-ready."""
        return {
            "similitude_error": dict(zip(BICYCLE_OUTPUTS, self.similitude_error.tolist(), strict=True)),
            "theory_error": dict(zip(BICYCLE_OUTPUTS, self.theory_error.tolist(), strict=True)),
            "locus_pi3_deviation": float(np.max(np.abs(self.pi3_speed - self.pi3_stiffness) / self.pi3)),
            "locus_eigenvalue_deviation": float(
                np.max(np.abs(self.lam_speed - self.lam_stiffness) / np.abs(self.lam_theory))
            ),
        }


def _sorted_eig(A: Array) -> CArray:
    lam = np.linalg.eigvals(A)
    return lam[np.lexsort((lam.real, lam.imag))]


#: the locus experiments' steering: the front-tyre utilisation C_af delta / (mu F_zf) of 0.5 deg on
#: the reference car at every point (delta ~ 1 / C_af). The dimensionless nonlinear models of two
#: points with equal Pi3 are then the same up to a scaling of states and input, so the tyre's
#: describing-function loss (about 2 % of Pi3 at this level) is common to both sweeps and only the
#: noise separates them. PRBS: 2x the rig clock (power where |lambda*| = 0.7 ... 2.6 lies), 3x its
#: length.
LOCUS_STEER = math.radians(0.5)
LOCUS_CLOCK_FACTOR = 2.0
LOCUS_DURATION_FACTOR = 3.0


def similitude_study(
    full: BicycleParams | None = None,
    scaled: BicycleParams | None = None,
    *,
    pi3: Sequence[float] = (0.3, 0.5, 0.8, 1.2),
    seed: int = 0,
    w_star: ArrayLike | None = None,
) -> SimilitudeStudy:
    """Identify a full-size and a scaled vehicle and the speed and stiffness sweeps; compare dimensionlessly.

    Parameters
    ----------
    full : BicycleParams, optional
        The full-size car (default :class:`plants.bicycle.BicycleParams`).
    scaled : BicycleParams, optional
        Its similar rig vehicle (default :func:`plants.bicycle.scaled_params` of ``full``).
    pi3 : sequence of float
        ``Pi3`` values of both sweeps: speed ``U = sqrt(C_af L / (m Pi3))`` at the car's
        stiffnesses, and stiffness ``C_af = Pi3 m U^2 / L`` (``C_ar / C_af`` fixed) at its speed.
    seed : int
        Seeds of the records (each record gets its own, derived from this).
    w_star : array_like, optional
        Dimensionless frequencies of the comparison (default 40 points over 0.03 ... 5).
    """
    _check_seed(seed)
    full = BicycleParams() if full is None else full
    if not isinstance(full, BicycleParams):
        raise OptionError(f"full must be BicycleParams, got {type(full).__name__}")
    scaled = scaled_params(full) if scaled is None else scaled
    if not isinstance(scaled, BicycleParams):
        raise OptionError(f"scaled must be BicycleParams, got {type(scaled).__name__}")
    pf, ps = bicycle_pi(full), bicycle_pi(scaled)
    if not np.allclose(pf.as_tuple()[:5], ps.as_tuple()[:5], rtol=1e-9):
        raise OptionError(
            f"the scaled vehicle's groups {ps.as_tuple()} differ from the full-size car's {pf.as_tuple()}"
        )
    p3 = np.asarray(pi3, dtype=float).ravel()
    if p3.size < 2 or not np.all(np.isfinite(p3) & (p3 > 0)):
        raise OptionError("pi3 must hold at least two finite positive values")
    ws = (
        np.logspace(math.log10(0.03), math.log10(5.0), 40)
        if w_star is None
        else np.asarray(w_star, dtype=float).ravel()
    )
    car, rig = Bicycle(full), Bicycle(scaled)
    nyq = min(math.pi / (c.rig_defaults.dt / c.time_scale()) for c in (car, rig))
    if ws.size == 0 or not np.all(np.isfinite(ws) & (ws > 0) & (ws < nyq)):
        raise OptionError(f"w_star must hold positive dimensionless frequencies below the rigs' Nyquist {nyq:.4g}")
    Gf = frequency_response(dimensionless_identified(identify_bicycle(car, seed=seed), car), ws)[:, :, 0]
    Gs = frequency_response(dimensionless_identified(identify_bicycle(rig, seed=seed + 1), rig), ws)[:, :, 0]
    Gt = frequency_response(car.dimensionless_model(), ws)[:, 1:, 0]  # outputs r*, a_y*
    sim_err = np.max(np.abs(Gs - Gf) / np.abs(Gf), axis=0)
    th_err = np.max(np.abs(Gf - Gt) / np.abs(Gt), axis=0)
    lam_u, lam_c, p3_u, p3_c, speeds, stiff = [], [], [], [], [], []
    for k, v in enumerate(p3):
        by_speed = dataclasses.replace(full, U=math.sqrt(full.C_af * full.L / (full.m * v)))
        C_af = v * full.m * full.U**2 / full.L
        by_stiff = dataclasses.replace(full, C_af=C_af, C_ar=C_af * pf.ratio)
        speeds.append(by_speed.U)
        stiff.append(C_af)
        for params, lams, p3s, s in ((by_speed, lam_u, p3_u, 100 + k), (by_stiff, lam_c, p3_c, 200 + k)):
            pl = Bicycle(params)
            m = identify_bicycle(
                pl,
                seed=seed + s,
                amplitude=LOCUS_STEER * full.C_af / params.C_af,
                duration_factor=LOCUS_DURATION_FACTOR,
                clock_factor=LOCUS_CLOCK_FACTOR,
            )
            lam = _sorted_eig(np.asarray(d2c(m.sys).A)) * pl.time_scale()
            lams.append(lam)
            p3s.append(pi3_from_eigenvalues(lam, pf))
    return SimilitudeStudy(
        full=full,
        scaled=scaled,
        pi_full=pf,
        pi_scaled=ps,
        w_star=ws,
        G_full=Gf,
        G_scaled=Gs,
        G_theory=Gt,
        similitude_error=sim_err,
        theory_error=th_err,
        pi3=p3,
        lam_speed=np.array(lam_u),
        lam_stiffness=np.array(lam_c),
        lam_theory=bicycle_locus(pf, p3),
        pi3_speed=np.array(p3_u),
        pi3_stiffness=np.array(p3_c),
        speeds=np.array(speeds),
        stiffnesses=np.array(stiff),
    )
