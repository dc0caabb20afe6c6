"""Skyhook (inertial damper) emulation on the quarter car, recast as position tracking (PLANTS.md sec. 5).

The ideal inertial damper holds the body to the sky, ``ms zs'' = -ks (zs - zu) - b zs'``, so the
body follows the wheel as ``Zs/Zu = ks / (ms s^2 + b s + ks)`` (:func:`ideal_transmissibility`).
The CSM 2003 article recasts it as deflection tracking: the deflection that does this is
``d_ref = G_ref(s) a_u`` with ``G_ref(s) = -(s + 2 zeta wn) / (s (s^2 + 2 zeta wn s + wn^2))``
(:func:`plants.quarter_car.skyhook_reference`, article eq. 4), computed from the measured wheel
acceleration; an inner loop makes the actuator's deflection track it.

The inner loop (:func:`skyhook_controller`) is designed on the *identified* actuator model
(valve current to deflection, wheel acceleration and force, :func:`skyhook_records`):

    i = W_ff(s) a_u + PID(s) (d_ref - d) - Kpf HP(s) F / A

- ``W_ff = (1 + s/a) s G_ref(s) / Kv``: the inverse of the actuator as a velocity source behind
  the spool lag, ``d = Kv a / (s (s + a)) i`` (PLANTS.md R4; ``Kv`` [(m/s)/A] and the spool pole
  ``a`` fitted to the identified model, :func:`velocity_source`), applied to ``d_ref`` (proper:
  ``G_ref`` has relative degree 2);
- ``PID(s) = Kp (1 + 1 / (Ti s) + Td s / (tau s + 1))`` on the tracking error (``tau = 2 ms``,
  ``Ti = 2 s``: the integral only holds the mean deflection against the valve's flow-gain
  asymmetry);
- dynamic pressure feedback ``HP(s) = s / (s + w_hp)``: it damps the emulated wheel hop and the
  oil column (PLANTS.md: without it every simple inner loop is unstable) without the static
  compliance of plain pressure feedback, which would fight the steady forces the emulation needs.

The gains are chosen on the identified model (:func:`design_skyhook`): among a small grid, the
one whose emulation stays within 10 % of the ideal up to the highest frequency, subject to a
damping ratio of at least :data:`MIN_DAMPING` for actuator gains from 0.8 to 1.2 (the valve's
flow gain ``sqrt(Ps - sgn(xv) pL)`` moves by about that over the loads the road causes). The
integrator of ``G_ref`` leaks at :data:`LEAK` (a high-pass at 0.003 Hz: measured accelerations
integrate noise and bias into a drifting reference otherwise).

This linear design emulates the damper to about 1 Hz, with the rig's sensors too. To 15 Hz the
actuator's force must be right to 1.8 %, which takes the car's physics identified grey-box and a
predictive inner loop on it, with a Kalman filter for the state: :mod:`sysid.closedloop.skyhook_mpc`
(15 Hz with ideal sensors, 12.5 Hz with the rig's).

The emulation is judged on the nonlinear plant (:func:`emulation_run`, :func:`transmissibility`)
by the transmissibility of the emulated damper, body over wheel motion, against the ideal one,
from a periodic multisine road (:func:`road_multisine`): discrete Fourier coefficients of the
interval-mean accelerations (velocity differences of the states, which no held-input jump
disturbs), averaged over the periods after the first. Of the two transmissibilities one could
compare, body over road and body over wheel, only the second is the damper's: the article's
ideal car (PLANTS.md Fig. 9, the sky damper's reaction not on the wheel) is not what any
suspension actuator can realise (a perfect emulation puts ``b zs'`` on the wheel), and the two
cars differ by up to 32 % at the wheel hop, which no emulation could remove.

Sampling the road: a held road height is the interval mean (exact tyre impulse), but a wheel
accelerometer at ``t_k`` sees the instantaneous height; the runner is told both
(``disturbance_at_samples``). Measuring the mean instead biases ``a_u`` by ``kt vr dt / (2 mu)``,
26 % of ``a_u`` at 1 Hz, and the emulation built on it is 30 % off at low frequency.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from plants.base import Plant
from plants.rig import Sensor
from sysid._frozen import lock
from sysid._lti import check_int
from sysid.closedloop import _checks as chk
from sysid.closedloop.controllers import Controller, Model, _sys_of, design_model
from sysid.closedloop.runner import LoopRun, _check_law, simulate_plant
from sysid.data import Experiment, _freeze
from sysid.errors import DataError, DimensionError, OptionError, SolverError
from sysid.models import tf_to_ss

__all__ = [
    "LEAK",
    "MIN_DAMPING",
    "MEASURED",
    "ideal_transmissibility",
    "RoadExcitation",
    "road_multisine",
    "road_record",
    "skyhook_records",
    "identify_actuator",
    "velocity_source",
    "SkyhookGains",
    "skyhook_controller",
    "SkyhookDesign",
    "design_skyhook",
    "emulation_run",
    "Transmissibility",
    "transmissibility",
]

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]

#: leak of the G_ref integrator [rad/s] (module docstring)
LEAK = 0.02
#: damping ratio the inner loop must keep for actuator gains 0.8 ... 1.2
MIN_DAMPING = 0.03
#: actuator gain factors of the robustness check
GAIN_FACTORS = (0.8, 1.0, 1.2)
#: what the emulation measures
MEASURED = ("d", "a_u", "F")
#: derivative filter time constant of the PD [s]
TAU = 2e-3
#: integral time of the tracking PID [s]: holds the mean deflection against the valve's flow-gain
#: asymmetry (the deflection creeps by millimetres per second otherwise), far below the body mode
TI = 2.0
#: the gain grid of design_skyhook: Kp [A/m], Td [s], Kpf [A/Pa]
GRID = {"kp": (5.0, 10.0, 20.0), "td": (0.0, 5e-3), "kpf": (3e-9, 1e-8, 3e-8)}
#: corner of the dynamic pressure feedback's high-pass [rad/s]
W_HP = 2.0
#: frequencies [Hz] at which design_skyhook evaluates the emulation on the model
DESIGN_FREQS = np.array([0.25, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 7.0, 10.0, 15.0])
DESIGN_FREQS.setflags(write=False)


def _car(plant: Plant) -> Any:
    if getattr(plant, "name", None) != "quarter_car":
        raise OptionError(f"the skyhook emulation is the quarter car's; got {getattr(plant, 'name', plant)!r}")
    return plant.params


def ideal_transmissibility(plant: Plant, f: ArrayLike, *, zeta: float = 0.7) -> CArray:
    """``Zs/Zu = ks / (ms s^2 + b s + ks)`` of the ideal inertial damper at ``f`` [Hz], ``b = 2 zeta sqrt(ms ks)``."""
    p = _car(plant)
    z = chk.number("zeta", zeta, lo=0.0, lo_open=True)
    try:
        fa = np.asarray(f, dtype=float)
    except (TypeError, ValueError):
        raise OptionError(f"frequencies {f!r} must be numbers [Hz]") from None
    if not np.all(np.isfinite(fa)) or np.any(fa < 0):
        raise OptionError(f"frequencies must be finite and >= 0 Hz; got {fa.tolist()}")
    s = 2j * math.pi * fa
    b = 2.0 * z * math.sqrt(p.ms * p.ks)
    return p.ks / (p.ms * s * s + b * s + p.ks)


# ---------------------------------------------------------------------------------------------
# roads and records
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class RoadExcitation:
    """A road: velocities, held heights (interval means) and heights at the sampling instants.

    Attributes
    ----------
    vr, zr, zr_at_samples : ndarray, shape (N,)
        [m/s], [m], [m].
    dt : float
    period : int
        Samples per period (0: not periodic).
    lines : ndarray
        Excited frequencies [Hz] (periodic roads).
    """

    vr: Array
    zr: Array
    zr_at_samples: Array
    dt: float
    period: int = 0
    lines: Array = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        arrs = {}
        for n in ("vr", "zr", "zr_at_samples", "lines"):
            try:
                a = np.array(getattr(self, n), dtype=float)
            except (TypeError, ValueError):
                raise DataError(f"road {n} must be an array of numbers") from None
            if a.ndim != 1:
                raise DimensionError(f"road {n} has shape {a.shape} but should be 1-D")
            if not np.all(np.isfinite(a)):
                raise DataError(f"road {n} has non-finite entries")
            arrs[n] = a
        N = arrs["vr"].size
        if N == 0 or arrs["zr"].size != N or arrs["zr_at_samples"].size != N:
            raise DimensionError(
                f"road vr, zr, zr_at_samples have {N}, {arrs['zr'].size}, {arrs['zr_at_samples'].size} samples; "
                "give the same non-zero number"
            )
        for n, a in arrs.items():
            set_(self, n, lock(a))
        set_(self, "dt", chk.number("dt", self.dt, lo=0.0, lo_open=True))
        if isinstance(self.period, bool) or not isinstance(self.period, int | np.integer) or self.period < 0:
            raise OptionError(f"period={self.period!r} must be a non-negative integer (samples)")
        set_(self, "period", int(self.period))

    @property
    def N(self) -> int:
        return int(self.vr.size)

    def disturbance(self) -> tuple[dict[str, Array], dict[str, Array]]:
        """``(disturbance, disturbance_at_samples)`` for :func:`~sysid.closedloop.runner.simulate_plant`."""
        return {"vr": self.vr, "zr": self.zr}, {"zr": self.zr_at_samples}


def _road(vr: Array, dt: float, period: int = 0, lines: Array | None = None) -> RoadExcitation:
    from plants.quarter_car import road_height

    zr = road_height(vr, dt)
    at = zr - 0.5 * dt * vr  # zr(t_k): the interval mean less half the interval's rise
    return RoadExcitation(vr, zr, at, dt, period, np.zeros(0) if lines is None else lines)


def road_multisine(
    *,
    dt: float = 1e-3,
    period: float = 4.0,
    periods: int = 6,
    f_max: float = 20.0,
    amplitude: float = 0.02,
    seed: int = 0,
) -> RoadExcitation:
    """A periodic road-velocity multisine: every line ``k / period`` up to ``f_max``, random phases, peak ``amplitude``.

    Parameters
    ----------
    dt : float
        Sample time [s].
    period : float
        [s]; the frequency resolution is ``1 / period``.
    periods : int
        Number of periods (the first is discarded as transient by :func:`transmissibility`).
    f_max : float
        Highest line [Hz], below Nyquist.
    amplitude : float
        Peak road velocity [m/s] (PLANTS.md's road test: +/- 2 cm/s).
    seed : int
        Seed of the phases.
    """
    h = chk.number("dt", dt, lo=0.0, lo_open=True)
    T = chk.number("period", period, lo=0.0, lo_open=True)
    fm = chk.number("f_max", f_max, lo=0.0, lo_open=True)
    amp = chk.number("amplitude", amplitude, lo=0.0, lo_open=True)
    if isinstance(periods, bool) or not isinstance(periods, int) or periods < 2:
        raise OptionError(f"periods={periods!r} must be an integer >= 2")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise OptionError(f"seed={seed!r} must be a non-negative integer")
    n = int(round(T / h))
    if fm >= 0.5 / h or fm < 1.0 / T:
        raise OptionError(f"f_max={fm:g} Hz must lie between 1/period = {1.0 / T:g} Hz and Nyquist {0.5 / h:g} Hz")
    k = np.arange(1, int(math.floor(fm * n * h + 1e-9)) + 1)
    ph = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi, k.size)
    t = h * np.arange(n)
    v = np.cos(2.0 * math.pi * np.outer(t, k / (n * h)) + ph).sum(axis=1)
    v = amp * v / float(np.max(np.abs(v)))
    return _road(np.tile(v, periods), h, n, k / (n * h))


def road_record(
    plant: Plant, *, duration: float = 10.0, amplitude: float = 0.02, clock: float = 0.02, seed: int = 1
) -> Experiment:
    """A road-velocity PRBS record of the quarter car (valve centred), sampled as a rig samples it.

    The plant is integrated under the interval-mean heights (:func:`plants.quarter_car.road_height`)
    and its outputs are taken at the sampling instants with the instantaneous heights, through the
    rig's sensors (module docstring). Inputs ``i, zr, vr`` (``zr`` the instantaneous height),
    outputs as the plant's.
    """
    from sysid import signals

    _car(plant)
    rd = plant.rig_defaults
    dt = rd.dt
    N = int(round(chk.number("duration", duration, lo=0.0, lo_open=True) / dt))
    amp = chk.number("amplitude", amplitude, lo=0.0, lo_open=True)
    c = max(1, int(round(chk.number("clock", clock, lo=0.0, lo_open=True) / dt)))
    road = _road(amp * signals.prbs(N, 1, clock=c, seed=seed)[:, 0], dt)
    U = np.zeros((N, plant.nu))
    U[:, plant.index("input", "zr")] = road.zr
    U[:, plant.index("input", "vr")] = road.vr
    x0 = plant.operating_point(U[0]).x
    X = plant.simulate(x0, U, dt)[:-1]
    Um = U.copy()
    Um[:, plant.index("input", "zr")] = road.zr_at_samples
    Y = plant.outputs_of(X, Um)
    rng = np.random.default_rng(seed)
    t = dt * np.arange(N)
    Ym = np.column_stack([rd.sensors.get(n, Sensor()).apply(Y[:, j], t, rng) for j, n in enumerate(plant.output_names)])
    return Experiment(
        u=Um, y=Ym, dt=dt, input_names=plant.input_names, output_names=plant.output_names,
        input_units=plant.input_units, output_units=plant.output_units, x_true=X, state_names=plant.state_names,
        state_units=plant.state_units,
        meta={"plant": plant.provenance(), "signal": {"kind": "prbs", "vr": amp, "clock": c * dt, "seed": seed},
              "road": "integrated under interval-mean heights; measured with the instantaneous ones"},
    )  # fmt: skip


def skyhook_records(plant: Plant, *, seed: int = 0) -> list[Experiment]:
    """The two records the emulation's actuator model is identified from: the standard valve PRBS
    (:func:`plants.standard.standard_experiment`) and a road PRBS (:func:`road_record`)."""
    from plants.standard import standard_experiment

    _car(plant)
    check_int("seed", seed, 0)
    return [standard_experiment(plant, "prbs", seed=seed), road_record(plant, seed=seed + 1)]


def identify_actuator(plant: Plant, *, seed: int = 0, order: int = 8) -> Any:
    """The identified actuator model of the emulation: ``i, vr -> d, a_s, a_u, F`` by
    :func:`sysid.closedloop.cases.identify` on :func:`skyhook_records` (order 8: the six states,
    the road integrator and one for the valve's response beyond its first-order lag)."""
    from sysid.closedloop.cases import identify

    records = skyhook_records(plant, seed=seed)
    return identify(plant, inputs=("i", "vr"), outputs=("d", "a_s", "a_u", "F"), order=order, record=records)


def velocity_source(model: Model, *, input: str = "i", output: str = "d") -> tuple[float, float]:
    """``(Kv, a)`` of ``d = Kv a / (s (s + a)) i`` fitted to a model's ``input -> output`` response.

    Least squares of ``j w G(e^{j w dt}) (1 + j w / a) = Kv`` over 40 frequencies from 3 to 12 and
    from 40 to 120 rad/s (either side of the locked-car mode at 23 rad/s, which the deflection's
    zeros nearly cancel, and below the 52 Hz oil column), solved for ``a`` by a 1-D search and
    for ``Kv`` linearly.
    """
    import scipy.optimize

    dm = design_model(model, inputs=input, measured=output, controlled=output)
    w = np.concatenate([np.geomspace(3.0, 12.0, 20), np.geomspace(40.0, 120.0, 20)])
    H = 1j * w * dm.freqresp(w)[:, 0, 0]

    def fit(a: float) -> tuple[float, float]:
        z = H * (1.0 + 1j * w / a)
        Kv = float(np.mean(z.real))
        return float(np.sum(np.abs(z - Kv) ** 2) / np.sum(np.abs(z) ** 2)), Kv

    res = scipy.optimize.minimize_scalar(lambda la: fit(math.exp(la))[0], bounds=(math.log(10.0), math.log(2e3)),
                                         method="bounded", options={"xatol": 1e-6})  # fmt: skip
    a = math.exp(float(res.x))
    err, Kv = fit(a)
    if not (Kv > 0 and err < 0.05):
        raise SolverError(
            f"the model's {input} -> {output} response is not an integrator with a first-order lag (relative "
            f"misfit {err:.2g}); identify the valve-to-deflection response again"
        )
    return Kv, a


# ---------------------------------------------------------------------------------------------
# the controller
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class SkyhookGains:
    """The inner loop's gains: ``Kp`` [A/m], ``Td`` [s], ``Kpf`` [A/Pa], ``w_hp`` [rad/s]."""

    kp: float
    td: float
    kpf: float
    w_hp: float = W_HP

    def __post_init__(self) -> None:
        for n in ("kp", "td", "kpf"):
            chk.number(n, getattr(self, n), lo=0.0)
        chk.number("w_hp", self.w_hp, lo=0.0, lo_open=True)


def _gref(plant: Plant, zeta: float, leak: float) -> control.TransferFunction:
    from plants.quarter_car import skyhook_reference

    g = skyhook_reference(_car(plant), zeta=zeta)
    A = np.array(g.A, dtype=float)
    A[0, 0] = -leak  # xi' = -leak xi + xi_dot: the integrator leaks (module docstring)
    return control.ss2tf(control.ss(A, g.B, g.C, g.D))


def _paths(gains: SkyhookGains, Kv: float, a: float, area: float) -> tuple[Any, Any, Any]:
    """The inner loop ``i = K_ref d_ref + K_d d + K_F F`` in continuous time (module docstring):
    ``K_ref = (1 + s/a) s / Kv + PID``, ``K_d = -PID``, ``K_F = -(Kpf / A) s / (s + w_hp)``."""
    s = control.tf("s")
    PD = gains.kp * (1 + 1 / (TI * s) + gains.td * s / (TAU * s + 1))
    Kref = control.minreal((1 + s / a) * s / Kv + PD, verbose=False)
    return Kref, -PD, -gains.kpf / area * s / (s + gains.w_hp)


def skyhook_controller(
    model: Model,
    plant: Plant,
    gains: SkyhookGains,
    *,
    zeta: float = 0.7,
    leak: float = LEAK,
    velocity: tuple[float, float] | None = None,
    u_limits: ArrayLike | None = None,
) -> Controller:
    """The emulation controller (module docstring) as a discrete :class:`Controller`.

    Built in continuous time and discretised by Tustin at the model's ``dt``; it measures
    :data:`MEASURED`, drives ``i`` and nominally controls ``d`` (its reference input is unused:
    ``d_ref`` comes from ``a_u``).

    Parameters
    ----------
    model : IdentifiedModel or control.StateSpace
        Discrete, with input ``i`` and outputs ``d, a_u, F`` (operating point and ``dt``; and the
        velocity source, :func:`velocity_source`, unless given).
    plant : Plant
        The quarter car (``ms, ks`` of ``G_ref``; piston area ``A``).
    gains : SkyhookGains
    zeta : float
        Skyhook damping ratio.
    leak : float
        Leak of the ``G_ref`` integrator [rad/s].
    velocity : (float, float), optional
        ``(Kv, a)``; default fitted to the model.
    u_limits : array_like, shape (1, 2), optional
    """
    p = _car(plant)
    if not isinstance(gains, SkyhookGains):
        raise OptionError(f"gains must be SkyhookGains, got {type(gains).__name__}")
    lk = chk.number("leak", leak, lo=0.0, lo_open=True)
    dm = design_model(model, inputs="i", measured=MEASURED, controlled="d", minimal=False)
    if velocity is None:
        Kv, a = velocity_source(model)
    else:
        kv, pole = chk.items("velocity", velocity, "a pair (Kv, a): (m/s)/A and the spool pole [rad/s]", n=2)
        Kv = chk.number("velocity Kv", kv, lo=0.0, lo_open=True)
        a = chk.number("velocity spool pole a", pole, lo=0.0, lo_open=True)
    G = _gref(plant, zeta, lk)
    Kref, Kd_, KF = _paths(gains, Kv, a, p.A)
    K = control.tf([[Kd_.num[0][0], (Kref * G).num[0][0], KF.num[0][0]]],
                   [[Kd_.den[0][0], (Kref * G).den[0][0], KF.den[0][0]]])  # fmt: skip
    Kd = control.c2d(tf_to_ss(K), dm.dt, "tustin")
    Ak, Bk, Ck, Dk = (np.asarray(M, dtype=float) for M in (Kd.A, Kd.B, Kd.C, Kd.D))
    nk = Ak.shape[0]
    lim = plant.input_limits[[plant.index("input", "i")]] if u_limits is None else u_limits
    # G_ref integrates the wheel acceleration about its physical zero: a wheel on a road has no mean
    # acceleration, while the identified model's operating value is a record mean (8e-3 m/s^2 on the
    # standard records) that G_ref would integrate into a reference drifting by millimetres a second
    y0 = np.array(dm.y0, dtype=float)
    y0[MEASURED.index("a_u")] = 0.0
    return Controller(
        Ac=Ak, Bc=np.hstack([np.zeros((nk, 1)), Bk]), Cc=Ck, Dc=np.hstack([np.zeros((1, 1)), Dk]),
        Aw=np.zeros((nk, 1)), dt=dm.dt, inputs=("i",), measured=MEASURED, controlled=("d",), u0=dm.u0, y0=y0,
        u_limits=chk.limits("u_limits", lim, 1), kind="skyhook",
        design={"kp": gains.kp, "td": gains.td, "kpf": gains.kpf, "w_hp": gains.w_hp, "tau": TAU, "Kv": Kv,
                "spool_pole": a, "zeta": zeta, "leak": lk, "discretization": "tustin"},
    )  # fmt: skip


def _closed(model: Model, ctrl: Controller, gain: float) -> tuple[Array, Array, Array]:
    """The loop of ``ctrl`` and ``model`` with the actuator gain scaled: ``(A, B_vr, C)`` (outputs of the model)."""
    sys, _, _, _ = _sys_of(model)
    ins, outs = list(sys.input_labels), list(sys.output_labels)
    A, B, C = (np.asarray(M, dtype=float) for M in (sys.A, sys.B, sys.C))
    D = np.asarray(sys.D, dtype=float)
    Bi = gain * B[:, [ins.index("i")]]
    Bv = B[:, [ins.index("vr")]] if "vr" in ins else np.zeros((A.shape[0], 1))
    Dv = D[:, [ins.index("vr")]] if "vr" in ins else np.zeros((C.shape[0], 1))
    im = [outs.index(n) for n in MEASURED]
    Cm, Dm = C[im], Dv[im]
    Ak, Bk, Ck, Dk = ctrl.Ac, ctrl.Bc[:, 1:], ctrl.Cc, ctrl.Dc[:, 1:]
    Acl = np.block([[A + Bi @ Dk @ Cm, Bi @ Ck], [Bk @ Cm, Ak]])
    Bcl = np.vstack([Bv + Bi @ Dk @ Dm, Bk @ Dm])
    Ccl = np.hstack([C + D[:, [ins.index("i")]] * gain @ Dk @ Cm, D[:, [ins.index("i")]] * gain @ Ck])
    return Acl, Bcl, Ccl


def _damping(Acl: Array, dt: float) -> float:
    """Smallest damping ratio of the loop's modes faster than 1 rad/s (``-Re s / |s|``, ``s = ln z / dt``)."""
    z = np.linalg.eigvals(Acl).astype(complex)
    with np.errstate(divide="ignore"):
        s = np.log(z) / dt
    s = s[np.isfinite(s) & (np.abs(s) > 1.0)]
    return float(np.min(-s.real / np.abs(s))) if s.size else math.inf


@dataclass(frozen=True, eq=False)
class SkyhookDesign:
    """:func:`design_skyhook`'s choice: the controller, its gains and what the model predicts.

    Attributes
    ----------
    controller : Controller
    gains : SkyhookGains
    damping : mapping gain factor -> float
        Smallest damping ratio of the loop with the model's actuator gain scaled.
    frequencies : ndarray
        [Hz]
    predicted_error : ndarray
        ``|T / T_ideal - 1|`` on the model [fraction], at ``frequencies``.
    band : float
        Highest design frequency up to which the predicted error stays below 10 % [Hz] (0: none).
    candidates : tuple of dict
        Every grid point: gains, damping, band, feasible.
    """

    controller: Controller
    gains: SkyhookGains
    damping: Mapping[float, float]
    frequencies: Array
    predicted_error: Array
    band: float
    candidates: tuple[Mapping[str, Any], ...]

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "damping", MappingProxyType({float(k): float(v) for k, v in dict(self.damping).items()}))
        set_(self, "frequencies", lock(np.array(self.frequencies, dtype=float)))
        set_(self, "predicted_error", lock(np.array(self.predicted_error, dtype=float)))
        set_(self, "candidates", tuple(_freeze(dict(c)) for c in self.candidates))


def _grid(grid: Mapping[str, Sequence[float]] | None) -> dict[str, tuple[float, ...]]:
    """The gain grid of :func:`design_skyhook`: :data:`GRID` with the given entries replaced."""
    if grid is None:
        return dict(GRID)
    if not isinstance(grid, Mapping):
        raise OptionError(f"grid must be a mapping of {', '.join(GRID)} to gain values, got {type(grid).__name__}")
    unknown = [k for k in grid if k not in GRID]
    if unknown:
        raise OptionError(f"unknown grid key(s) {unknown}; the grid has {', '.join(GRID)}")
    out = dict(GRID)
    for k, v in grid.items():
        vals = chk.items(f"grid[{k!r}]", v, "a non-empty sequence of numbers", min_len=1)
        out[k] = tuple(chk.number(f"grid {k}", x, lo=0.0) for x in vals)
    return out


def _band(f: Array, err: Array, level: float = 0.1) -> float:
    bad = np.flatnonzero(~(err < level))
    if bad.size == 0:
        return float(f[-1])
    return float(f[bad[0] - 1]) if bad[0] > 0 else 0.0


def design_skyhook(
    model: Model,
    plant: Plant,
    *,
    zeta: float = 0.7,
    grid: Mapping[str, Sequence[float]] | None = None,
    min_damping: float = MIN_DAMPING,
    u_limits: ArrayLike | None = None,
) -> SkyhookDesign:
    """Choose the inner loop's gains on the identified model (module docstring).

    ``model`` must have inputs ``i`` and ``vr`` and outputs ``d, a_s, a_u, F``
    (:func:`identify_actuator`): the emulation's transmissibility on the model is the ratio of the
    loop's responses of ``a_s`` and ``a_u`` to the road. Among ``grid`` (default :data:`GRID`),
    the gains whose loop keeps ``min_damping`` for every factor of :data:`GAIN_FACTORS` and
    emulate within 10 % up to the highest frequency of :data:`DESIGN_FREQS` (ties: the smaller
    mean error below it) are chosen.

    Raises
    ------
    SolverError
        No candidate keeps the damping.
    """
    sys, _, _, _ = _sys_of(model)
    missing = [n for n in ("d", "a_u", "F") if n not in sys.output_labels]
    missing += [] if "i" in sys.input_labels else ["i"]
    if missing:
        raise OptionError(
            f"the emulation's design model needs the input i and the outputs d, a_u, F; it lacks {missing}"
        )
    missing = ([] if "vr" in sys.input_labels else ["vr"]) + [n for n in ("a_s",) if n not in sys.output_labels]
    if missing:
        raise OptionError(
            f"the emulation's design model needs the road input vr and the output a_s too (identify_actuator); it "
            f"lacks {missing}"
        )
    md = chk.number("min_damping", min_damping, lo=0.0)
    g = _grid(grid)
    velocity = velocity_source(model)
    p = _car(plant)
    f = DESIGN_FREQS
    dt = chk.sample_time(sys)
    # the valve channels of the model, d and F per ampere, at z = exp(j w dt)
    dm = design_model(model, inputs="i", measured=("d", "F"), controlled="d", minimal=False)
    H = dm.freqresp(2.0 * math.pi * f)
    Gd, GF = H[:, 0, 0], H[:, 1, 0]
    z = np.exp(2j * math.pi * f * dt)
    w_t = 2.0 / dt * (z - 1.0) / (z + 1.0)  # the Tustin map's continuous frequency
    G = _gref(plant, zeta, LEAK)
    amp = np.abs(w_t**2 * _tf_at(G, w_t) / ideal_transmissibility(plant, f, zeta=zeta))
    best: tuple[tuple[float, float], SkyhookGains, Controller, dict[float, float], Array] | None = None
    cands = []
    for kp in g["kp"]:
        for td in g["td"]:
            for kpf in g["kpf"]:
                gains = SkyhookGains(kp, td, kpf)
                c = skyhook_controller(model, plant, gains, zeta=zeta, velocity=velocity, u_limits=u_limits)
                damp = {k: _damping(_closed(model, c, k)[0], dt) for k in GAIN_FACTORS}
                Kref, Kd_, KF = (_tf_at(t, w_t) for t in _paths(gains, *velocity, p.A))
                Td = Gd * Kref / (1.0 - Kd_ * Gd - KF * GF)  # d / d_ref with the road held
                err = amp * np.abs(Td - 1.0)
                band = _band(f, err)
                ok = min(damp.values()) >= md
                cands.append(
                    {"kp": kp, "td": td, "kpf": kpf, "damping": min(damp.values()), "band": band, "feasible": ok}
                )
                below = err[f <= band] if band > 0 else err[:1]
                key = (band, -float(np.mean(below)))
                if ok and (best is None or key > best[0]):
                    best = (key, gains, c, damp, err)
    if best is None:
        raise SolverError(
            f"no gains of the grid keep a damping ratio of {md:g} for actuator gains {GAIN_FACTORS}; widen the grid"
        )
    _, gains, c, damp, err = best
    return SkyhookDesign(c, gains, damp, f, err, _band(f, err), tuple(cands))


def _tf_at(tf: Any, s: CArray) -> CArray:
    """A SISO transfer function at complex frequencies ``s``."""
    return np.polyval(np.asarray(tf.num[0][0], dtype=float), s) / np.polyval(np.asarray(tf.den[0][0], dtype=float), s)


# ---------------------------------------------------------------------------------------------
# the emulation on the nonlinear plant
# ---------------------------------------------------------------------------------------------
def emulation_run(
    plant: Plant,
    controller: Controller,
    road: RoadExcitation,
    *,
    sensors: Mapping[str, Sensor] | Sensor | None = None,
    seed: int = 0,
) -> LoopRun:
    """Run the emulation controller on the nonlinear quarter car over ``road``.

    The reference is the controller's ``r0`` throughout (it is unused); the road enters as a
    disturbance on ``zr, vr`` (held at interval means, measured at the instants); the car starts
    at rest on the road's first height.
    """
    _car(plant)
    _check_law(controller)
    if not isinstance(road, RoadExcitation):
        raise OptionError(f"road must be a RoadExcitation, got {type(road).__name__}")
    if abs(road.dt - controller.dt) > 1e-12 * controller.dt:
        raise OptionError(f"the road is sampled at {road.dt:g} s but the controller at {controller.dt:g} s")
    dist, at = road.disturbance()
    x0 = plant.operating_point(np.array([0.0, road.zr[0], 0.0])).x
    ref = np.full((road.N, 1), float(controller.r0[0]))
    return simulate_plant(plant, controller, ref, x0=x0, disturbance=dist, disturbance_at_samples=at,
                          sensors=sensors, seed=seed)  # fmt: skip


@dataclass(frozen=True, slots=True, eq=False)
class Transmissibility:
    """The emulated damper's transmissibility against the ideal.

    Attributes
    ----------
    frequencies : ndarray, shape (n,)
        [Hz], the road's lines.
    measured, ideal : ndarray of complex, shape (n,)
        ``Zs/Zu`` of the run and of the ideal inertial damper.
    error : ndarray, shape (n,)
        ``|measured / ideal - 1|`` [fraction].
    """

    frequencies: Array
    measured: CArray
    ideal: CArray
    error: Array

    def __post_init__(self) -> None:
        for n in ("frequencies", "measured", "ideal", "error"):
            object.__setattr__(self, n, lock(np.array(getattr(self, n))))

    def band(self, level: float = 0.1) -> float:
        """Highest line up to which the error stays below ``level`` [Hz] (0 when the first line fails)."""
        return _band(self.frequencies, self.error, chk.number("level", level, lo=0.0, lo_open=True))

    def max_error(self, f_max: float) -> float:
        """Largest error over the lines up to ``f_max`` [Hz] [fraction]."""
        sel = self.frequencies <= chk.number("f_max", f_max, lo=0.0, lo_open=True)
        if not np.any(sel):
            raise OptionError(f"no line at or below {f_max:g} Hz (the first is {self.frequencies[0]:g} Hz)")
        return float(np.max(self.error[sel]))

    def summary(self) -> dict[str, Any]:
        return {
            "frequencies": self.frequencies.tolist(),
            "error": self.error.tolist(),
            "band_10pct": self.band(0.1),
        }


def transmissibility(run: LoopRun, road: RoadExcitation, plant: Plant, *, zeta: float = 0.7) -> Transmissibility:
    """``Zs/Zu`` of an emulation run over a periodic road (:func:`road_multisine`), against the ideal.

    The interval-mean accelerations ``(v[k+1] - v[k]) / dt`` of the body and the wheel (states
    ``vs``, ``vu``) are split into the road's periods; the first is discarded and the discrete
    Fourier coefficients at the road's lines averaged over the rest; their ratio is ``As/Au =
    Zs/Zu``. (Both accelerations are averaged over the same interval, so the ratio carries no
    sampling error of its own.)
    """
    if not isinstance(run, LoopRun) or not run.completed:
        raise OptionError("transmissibility needs a completed LoopRun (the emulation stopped or diverged)")
    if not isinstance(road, RoadExcitation):
        raise OptionError(f"road must be a RoadExcitation, got {type(road).__name__}")
    if road.period <= 0 or road.lines.size == 0 or run.n != road.N:
        raise OptionError("transmissibility needs a periodic road (road_multisine) of the run's length")
    _car(plant)
    if "vr" not in run.input_names or not {"vs", "vu"} <= set(run.state_names):
        raise OptionError("transmissibility needs a run of the quarter car (input vr, states vs and vu)")
    vr = run.u[:, run.input_names.index("vr")]
    tol = 1e-9 * max(float(np.max(np.abs(road.vr))), 1e-300)
    if abs(run.dt - road.dt) > 1e-12 * road.dt or float(np.max(np.abs(vr - road.vr))) > tol:
        raise OptionError(
            "the run was not made over this road (its road velocity vr differs); pass the road the run was made with"
        )
    iv, iu = run.state_names.index("vs"), run.state_names.index("vu")
    n = road.period
    P = road.N // n
    # interval-mean accelerations; the last interval (no following sample) repeats its neighbour
    acc = np.diff(run.x[:, [iv, iu]], axis=0, append=run.x[-1:, [iv, iu]] + np.diff(run.x[-2:, [iv, iu]], axis=0))
    acc = acc / run.dt
    X = np.fft.rfft(acc[: P * n].reshape(P, n, 2)[1:], axis=1).mean(axis=0)
    k = np.round(road.lines * n * road.dt).astype(int)
    T = X[k, 0] / X[k, 1]
    ideal = ideal_transmissibility(plant, road.lines, zeta=zeta)
    err = np.abs(T / ideal - 1.0)
    return Transmissibility(road.lines, T, ideal, err)
