"""PID controllers: the discrete law with anti-windup, and two tuning rules.

- :func:`pid`: parallel PID with a first-order derivative filter, set-point weights and
  back-calculation anti-windup, discretised by backward Euler or Tustin;
- :func:`pid_place`: gains that place the continuous closed-loop poles where the characteristic
  polynomial allows (the servo position loop ``s^3 + (a + b Kd) s^2 + b Kp s + b Ki``);
- :func:`pid_tune`: a loop-shaping default, gain crossover and phase margin on the discrete loop.

References
----------
.. [AW] K. J. Astrom, B. Wittenmark, *Computer-Controlled Systems*, 3rd ed., Prentice Hall, 1997:
   sec. 8.3 (discrete PID, the ``wc dt`` rule of thumb).
.. [AH] K. J. Astrom, T. Hagglund, *Advanced PID Control*, ISA, 2006: sec. 3.3 (derivative filter),
   sec. 3.4 (set-point weighting), sec. 3.5 (back-calculation and the tracking time ``Tt``),
   ch. 6-7 (the ratios ``Ti = 4 Td`` and ``Td / Tf = 10``).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from sysid.closedloop import _checks as chk
from sysid.closedloop.controllers import (
    PLACE_RTOL,
    Array,
    Controller,
    DesignModel,
    Model,
    Names,
    _pole_error,
    _restrict,
    _siso,
    closed_loop,
    controller_on,
    design_model,
)
from sysid.errors import OptionError, SolverError, StabilityWarning

__all__ = ["PIDGains", "pid", "pid_place", "pid_tune"]

Discretization = Literal["backward", "tustin"]

#: the default crossover of :func:`pid_tune` is lowered by this factor until the loop is stable ...
BACKOFF = 1.25
#: ... at most this many times (a factor of about 800)
BACKOFF_STEPS = 30


# ---------------------------------------------------------------------------------------------
# PID
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class PIDGains:
    """Continuous-time parallel PID parameters ``C(s) = Kp + Ki / s + Kd s / (Tf s + 1)``.

    Parameters
    ----------
    Kp : float
        Proportional gain [input unit / output unit].
    Ki : float
        Integral gain [input unit / (output unit s)].
    Kd : float
        Derivative gain [input unit s / output unit].
    Tf : float
        Derivative filter time constant [s], >= 0 (0: no filter).
    """

    Kp: float
    Ki: float = 0.0
    Kd: float = 0.0
    Tf: float = 0.0

    def __post_init__(self) -> None:
        for k in ("Kp", "Ki", "Kd"):
            object.__setattr__(self, k, chk.number(k, getattr(self, k)))
        object.__setattr__(self, "Tf", chk.number("Tf", self.Tf, lo=0.0))

    @property
    def Ti(self) -> float:
        """Integral time ``Kp / Ki`` [s] (inf without integral action)."""
        return math.inf if self.Ki == 0 else self.Kp / self.Ki

    @property
    def Td(self) -> float:
        """Derivative time ``Kd / Kp`` [s]."""
        return math.inf if self.Kp == 0 and self.Kd != 0 else (self.Kd / self.Kp if self.Kp else 0.0)

    def as_dict(self) -> dict[str, float]:
        """``{"Kp", "Ki", "Kd", "Tf"}``."""
        return {"Kp": self.Kp, "Ki": self.Ki, "Kd": self.Kd, "Tf": self.Tf}

    def response(self, s: ArrayLike) -> NDArray[np.complex128]:
        """``C(s)`` at complex frequencies ``s``."""
        s = np.asarray(s, dtype=complex)
        return self.Kp + self.Ki / s + self.Kd * s / (self.Tf * s + 1.0)


def _s_of_z(z: NDArray[np.complex128], h: float, disc: str) -> NDArray[np.complex128]:
    """The substitution that discretises the PID: backward Euler ``(z-1)/(h z)``, Tustin ``2(z-1)/(h(z+1))``."""
    return (z - 1.0) / (h * z) if disc == "backward" else 2.0 * (z - 1.0) / (h * (z + 1.0))


def _pid_matrices(
    g: PIDGains, h: float, disc: str, b: float, c: float, Tt: float | None
) -> tuple[Array, Array, Array, Array, Array, list[str]]:
    """State-space of the discrete PID on ``w = [r~, y~]`` (Ac, Bc, Cc, Dc, Aw, state names).

    The discrete law is ``C(s)`` with ``s`` replaced by the backward-Euler or Tustin map ([AW]
    sec. 8.3), term by term (so ``C_d(z) = C(s(z))`` exactly):

    - integral of ``e = r - y``: ``I[k] = I[k-1] + gI' (e[k] (+ e[k-1]))``; as a state
      ``sI = I[k-1]`` (backward: ``I[k] = sI + Ki h e[k]``) or ``sI = I[k-1] + Ki h/2 e[k-1]``
      (Tustin: ``I[k] = sI + Ki h/2 e[k]``), both ``sI+ = sI + Ki h e[k]``;
    - filtered derivative of ``v = c r - y`` ([AH] sec. 3.3-3.4): ``D[k] = ad D[k-1] + bd (v[k] - v[k-1])``
      with ``ad = Tf/(Tf+h), bd = Kd/(Tf+h)`` (backward) or ``ad = (2Tf-h)/(2Tf+h),
      bd = 2Kd/(2Tf+h)`` (Tustin); as a state ``sD = ad D[k-1] - bd v[k-1]``: ``D[k] = sD + bd v[k]``,
      ``sD+ = ad sD + bd (ad - 1) v[k]``;
    - proportional on ``b r - y`` ([AH] sec. 3.4).

    Back-calculation ([AH] sec. 3.5): ``sI+ += (h / Tt) (u_sat - u)``.
    """
    states: list[str] = []
    diag: list[float] = []
    rows_B: list[list[float]] = []
    C_row: list[float] = []
    aw: list[float] = []
    Dr = g.Kp * b
    Dy = -g.Kp
    if g.Ki != 0.0:
        gI = g.Ki * h if disc == "backward" else 0.5 * g.Ki * h
        states.append("integral")
        diag.append(1.0)
        rows_B.append([g.Ki * h, -g.Ki * h])
        C_row.append(1.0)
        aw.append(0.0 if Tt is None else h / Tt)
        Dr += gI
        Dy -= gI
    if g.Kd != 0.0:
        if disc == "backward":
            ad, bd = g.Tf / (g.Tf + h), g.Kd / (g.Tf + h)
        else:
            ad, bd = (2 * g.Tf - h) / (2 * g.Tf + h), 2 * g.Kd / (2 * g.Tf + h)
        states.append("derivative")
        diag.append(ad)
        rows_B.append([bd * (ad - 1.0) * c, -bd * (ad - 1.0)])
        C_row.append(1.0)
        aw.append(0.0)
        Dr += bd * c
        Dy -= bd
    n = len(states)
    Ac = np.diag(np.array(diag, dtype=float)).reshape(n, n)
    Bc = np.array(rows_B, dtype=float).reshape(n, 2)
    Cc = np.array(C_row, dtype=float).reshape(1, n)
    Dc = np.array([[Dr, Dy]])
    Aw = np.array(aw, dtype=float).reshape(n, 1)
    return Ac, Bc, Cc, Dc, Aw, states


def pid(
    model: Model,
    gains: PIDGains,
    *,
    inputs: Names = None,
    controlled: Names = None,
    dt: float | None = None,
    u_limits: ArrayLike | None = None,
    setpoint_weight: float = 1.0,
    derivative_weight: float = 0.0,
    discretization: Discretization = "backward",
    anti_windup: Literal["back-calculation", "none"] = "back-calculation",
    tracking_time: float | None = None,
) -> Controller:
    """A discrete parallel PID with a derivative filter and back-calculation anti-windup.

    ``u = u0 + Kp (b r - y) + Ki int(r - y) dt + Kd d/dt (c r - y)`` filtered by ``1/(Tf s + 1)``
    ([AH] sec. 3.3-3.4), discretised by ``discretization`` (see :func:`_pid_matrices`).

    Parameters
    ----------
    model : IdentifiedModel or control.StateSpace
        Supplies the channels, the operating point ``(u0, y0)`` and the sample time.
    gains : PIDGains
        E.g. from :func:`pid_place` or :func:`pid_tune`.
    inputs, controlled : str, optional
        The one driven input and the one controlled (and measured) output.
    dt : float, optional
        Sample time [s] (required for a continuous model).
    u_limits : array_like, shape (1, 2) or (2,), optional
        Command limits ``[low, high]`` [input unit].
    setpoint_weight, derivative_weight : float
        ``b`` and ``c`` above (``c = 0``: derivative on the measurement, no kick on steps).
    discretization : {"backward", "tustin"}
        Backward Euler (stable for every ``Tf >= 0``) or Tustin (needs ``Tf > 0`` with a derivative;
        it rings when ``Tf < dt / 2``).
    anti_windup : {"back-calculation", "none"}
    tracking_time : float, optional
        ``Tt`` [s] of the back-calculation; default ``sqrt(Ti Td)`` for a PID and ``Ti`` for a PI
        ([AH] sec. 3.5), never below ``dt`` (``Tt >= dt`` keeps ``1 - dt/Tt`` in ``[0, 1)``).
    """
    if not isinstance(gains, PIDGains):
        raise OptionError(f"gains must be a PIDGains, got {type(gains).__name__}")
    chk.choice("discretization", discretization, ("backward", "tustin"))
    chk.choice("anti_windup", anti_windup, ("back-calculation", "none"))
    b = chk.number("setpoint_weight", setpoint_weight)
    c = chk.number("derivative_weight", derivative_weight)
    dm = design_model(model, inputs=inputs, controlled=controlled, dt=dt)
    _siso(dm, "pid")
    h = dm.dt
    if discretization == "tustin" and gains.Kd != 0 and gains.Tf == 0:
        raise OptionError(
            "a Tustin derivative needs a filter (Tf > 0): with Tf = 0 it has a pole at z = -1; give Tf or use "
            "discretization='backward'"
        )
    Tt: float | None = None
    if anti_windup == "back-calculation" and gains.Ki != 0:
        if tracking_time is None:
            Tt = math.sqrt(abs(gains.Ti * gains.Td)) if gains.Kd != 0 and gains.Kp != 0 else abs(gains.Ti)
            if not math.isfinite(Tt) or Tt == 0:
                Tt = h
            Tt = max(Tt, h)
        else:
            Tt = chk.number("tracking_time", tracking_time, lo=h)
    Ac, Bc, Cc, Dc, Aw, states = _pid_matrices(gains, h, discretization, b, c, Tt)
    return controller_on(
        dm,
        Ac=Ac,
        Bc=Bc,
        Cc=Cc,
        Dc=Dc,
        Aw=Aw,
        u_limits=u_limits,
        kind="pid",
        design={
            "gains": gains.as_dict(),
            "discretization": discretization,
            "setpoint_weight": b,
            "derivative_weight": c,
            "anti_windup": anti_windup,
            "tracking_time": Tt,
            "states": states,
            "feedforward": False,
        },
    )


def _continuous_siso(model: Model, inputs: Names, controlled: Names) -> tuple[Array, Array, Array, Array]:
    """``(A, B, C, D)`` of the SISO channel in continuous time (a discrete model via the inverse ZOH)."""
    r = _restrict(model, inputs, None, controlled)
    if len(r.inputs) != 1 or len(r.controlled) != 1:
        raise OptionError(
            f"pid_place is single-input single-output: choose one input and one output (inputs=..., controlled=...); "
            f"got inputs {list(r.inputs)}, outputs {list(r.controlled)}"
        )
    if r.dt == 0:
        return r.A, r.B, r.C, r.D
    # inverse zero-order hold: expm([[Ac, Bc], [0, 0]] h) = [[A, B], [0, I]]  =>  take the logarithm
    n = r.A.shape[0]
    if n == 0:
        return r.A, r.B, r.C, r.D
    M = np.block([[r.A, r.B], [np.zeros((1, n)), np.eye(1)]])
    L = scipy.linalg.logm(M)
    if np.max(np.abs(np.imag(L))) > 1e-8 * max(1.0, float(np.max(np.abs(L)))):
        raise SolverError(
            "the discrete model has poles on the negative real axis and no continuous equivalent; give a "
            "continuous-time model (e.g. the plant's linearisation)"
        )
    L = np.real(L) / r.dt
    return L[:n, :n], L[:n, n:], r.C, r.D


def pid_place(
    model: Model,
    poles: ArrayLike,
    *,
    inputs: Names = None,
    controlled: Names = None,
    Tf: float = 0.0,
) -> PIDGains:
    """PID gains that give the continuous closed loop the requested poles.

    With ``G(s) = N(s) / P(s)`` (strictly proper, order ``n``) and ``C(s) = Kp + Ki/s + Kd s/(Tf s + 1)``
    the characteristic polynomial of ``1 + C G`` is

        s (Tf s + 1) P(s) + N(s) [(Kp Tf + Kd) s^2 + (Kp + Ki Tf) s + Ki],

    linear in ``(Kp, Ki, Kd)`` for a fixed ``Tf``: ``n + 1`` poles without a filter (``n + 2``
    with), matched by three gains. So the poles can be placed freely for ``n <= 2`` without a
    filter (the servo position loop ``b/(s (s + a))`` gives ``s^3 + (a + b Kd) s^2 + b Kp s + b Ki``)
    or ``n = 1`` with one; a first-order model without a filter gives a PI (two poles).

    Parameters
    ----------
    model : IdentifiedModel or control.StateSpace
        Continuous, or discrete (converted by the inverse zero-order hold, a matrix logarithm).
    poles : array_like of complex
        Closed-loop poles in the s-plane [rad/s], conjugate pairs together.
    inputs, controlled : str, optional
        The one driven input and the one controlled output (defaults: the model's inputs, which
        must then be a single one, and the model's only output).
    Tf : float
        Derivative filter time constant [s] (fixed, not designed).

    Returns
    -------
    PIDGains
        Continuous-time gains; :func:`pid` discretises them, and the discrete loop's poles
        approach ``exp(p dt)`` as ``|p| dt -> 0``.

    Raises
    ------
    OptionError
        A model whose order admits no exact placement, the wrong number of poles, feedthrough.
    SolverError
        The placement equations are singular (a plant zero at a requested pole).
    """
    Tf = chk.number("Tf", Tf, lo=0.0)
    p = chk.poles_closed("poles", poles)
    A, B, C, D = _continuous_siso(model, inputs, controlled)
    n = A.shape[0]
    if np.any(D != 0):
        raise OptionError(
            "pid_place needs a strictly proper model (D = 0); the characteristic polynomial is not monic otherwise"
        )
    if n == 0:
        raise OptionError("pid_place needs a dynamic model (nx >= 1)")
    den = np.real(np.poly(A))
    # numerator: det(sI - A + B C) = det(sI - A) (1 + C (sI - A)^-1 B)  =>  N = poly(A - B C) - poly(A)
    num = np.real(np.poly(A - B @ C)) - den
    num = num[1:]  # degree <= n - 1 (the leading coefficients cancel)
    P0 = np.polymul([1.0, 0.0], np.polymul([Tf, 1.0] if Tf > 0 else [1.0], den))
    basis = {
        "Kp": np.polymul(num, [Tf, 1.0, 0.0]),
        "Ki": np.polymul(num, [Tf, 1.0] if Tf > 0 else [1.0]),
        "Kd": np.polymul(num, [1.0, 0.0, 0.0]),
    }
    m = len(P0) - 1  # closed-loop order
    unknowns = ["Kp", "Ki", "Kd"] if m >= 3 else ["Kp", "Ki"]
    if m > 3:
        raise OptionError(
            f"a PID places at most 3 poles; with this order-{n} model{' and Tf > 0' if Tf > 0 else ''} the loop has "
            f"{m}; use place() or lqg(), or a lower-order model"
        )
    if p.size != m:
        raise OptionError(f"the PID loop on this order-{n} model has {m} poles; {p.size} were given")
    target = Tf * np.real(np.poly(p)) if Tf > 0 else np.real(np.poly(p))

    def pad(c: Array) -> Array:
        return np.concatenate([np.zeros(m + 1 - len(c)), c])

    M = np.column_stack([pad(basis[k]) for k in unknowns])[1:]
    rhs = (pad(target) - pad(P0))[1:]
    if np.linalg.matrix_rank(M) < len(unknowns):
        raise SolverError("the PID placement equations are singular (a plant zero cancels a controller term)")
    theta, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    gains = dict(zip(unknowns, theta.tolist(), strict=True))
    g = PIDGains(gains["Kp"], gains["Ki"], gains.get("Kd", 0.0), Tf)
    P = pad(P0) + sum(gains[k] * pad(basis[k]) for k in unknowns)
    got = np.roots(P)
    err = _pole_error(got, p)
    if err > PLACE_RTOL:
        raise SolverError(
            f"the PID gains give poles {np.round(got, 6).tolist()} off the requested ones by {err:.2e} (relative)"
        )
    return g


def _wrap_deg(a: float) -> float:
    """Angle in degrees wrapped into (-180, 180]."""
    return -((-a + 180.0) % 360.0 - 180.0)


def _low_frequency_sign(dm: DesignModel) -> float:
    """Sign of the plant's gain at low frequency (integrators removed)."""
    if not dm.integrating:
        g = float(dm.gain()[0, 0])
    else:
        w = 1e-3 * dm.natural_frequency() if np.any(np.abs(dm.continuous_poles()) > 1e-9 / dm.dt) else 1e-4 / dm.dt
        Gw = complex(dm.freqresp([w])[0, 0, 0])
        m = int(np.sum(np.abs(np.linalg.eigvals(dm.A) - 1.0) < 1e-9))
        g = float(np.real(Gw * (1j * w) ** m))
    if g == 0 or not math.isfinite(g):
        raise OptionError("the model's low-frequency gain is zero; a PID cannot be tuned on it")
    return 1.0 if g > 0 else -1.0


def pid_tune(
    model: Model,
    *,
    inputs: Names = None,
    controlled: Names = None,
    dt: float | None = None,
    form: Literal["pid", "pi"] = "pid",
    phase_margin: float = 60.0,
    crossover: float | None = None,
    ti_td_ratio: float = 4.0,
    filter_ratio: float = 10.0,
    discretization: Discretization = "backward",
) -> PIDGains:
    """Loop-shaping PID: gain crossover at ``crossover`` with ``phase_margin``, on the discrete loop.

    The controller's phase at the crossover ``wc`` must be ``theta = -180 + PM - arg G(wc)``
    and its gain ``1 / |G(wc)|``. With ``Ti = ti_td_ratio * Td`` and ``Tf = Td / filter_ratio``
    (the classical ratios 4 and 10; [AH] ch. 6-7) the phase of ``C_d(e^{j wc dt}) / Kp`` is a
    one-parameter function of ``Td``, solved on its rising branch (the larger integral action);
    a PI solves for ``Ti``. ``Kp`` then sets the gain. Everything is evaluated on the discrete
    loop (the model's frequency response at ``e^{j w dt}``, the discretised PID), so the sampling
    lag is included.

    Parameters
    ----------
    model : IdentifiedModel or control.StateSpace
        A stable or integrating model: discrete (its ``dt`` is the controller's) or continuous
        (then ``dt`` is required and the model is discretised with a zero-order hold).
    inputs, controlled : str, optional
        The one driven input and the one controlled (and measured) output (defaults: the model's
        inputs, which must then be a single one, and the model's only output).
    dt : float, optional
        Sample time [s] of the PID the gains are tuned for; required for a continuous model, and
        must equal a discrete model's.
    form : {"pid", "pi"}
    phase_margin : float
        Degrees, in (0, 90].
    crossover : float, optional
        Gain crossover [rad/s]. Default: the lowest frequency at which the plant's phase reaches
        ``-180 + PM - phi``, ``phi`` the phase the controller can add there (its largest lead less
        10 degrees for a PID; a 10-degree lag for a PI), capped at ``0.5 / dt`` (the
        ``wc dt <= 0.5`` rule of [AW] sec. 8.3), and lowered by factors of :data:`BACKOFF` until
        the margin is reachable and the design loop stable.
    ti_td_ratio, filter_ratio : float
        ``Ti / Td`` and ``Td / Tf`` (PID only).
    discretization : {"backward", "tustin"}
        The discretisation of the PID assumed in the design (its frequency response and the
        stability check of the loop); give :func:`pid` the same ``dt`` and ``discretization``.

    Returns
    -------
    PIDGains
        Continuous-time gains for :func:`pid`. With an explicit ``crossover``, a
        :class:`StabilityWarning` is issued when the design loop is unstable (a plant with several
        crossovers).

    Raises
    ------
    OptionError
        No gain gives the requested margin at the crossover (the controller would need more lead
        or lag than it has): lower the crossover or the margin. An unstable model.
    """
    chk.choice("form", form, ("pid", "pi"))
    chk.choice("discretization", discretization, ("backward", "tustin"))
    pm = chk.number("phase_margin", phase_margin, lo=0.0, lo_open=True)
    if pm > 90:
        raise OptionError(f"phase_margin={phase_margin!r} must be in (0, 90] degrees")
    alpha = chk.number("ti_td_ratio", ti_td_ratio, lo=0.0, lo_open=True)
    nf = chk.number("filter_ratio", filter_ratio, lo=0.0, lo_open=True)
    dm = design_model(model, inputs=inputs, controlled=controlled, dt=dt)
    _siso(dm, "pid_tune")
    h = dm.dt
    if dm.nx and np.max(np.abs(np.linalg.eigvals(dm.A))) > 1.0 + 1e-9:
        raise OptionError(
            "pid_tune shapes the loop of a stable (or integrating) model; this one is unstable, and the phase margin "
            "alone does not say whether the loop is stable: use pid_place, place or lqg (--controller pole|lqg)"
        )
    sign = _low_frequency_sign(dm)
    w_cap = 0.5 / h

    def bracket(w: float, x: float) -> complex:
        """``C_d / Kp`` at ``w`` for the free parameter ``x`` (Td for a PID, Ti for a PI)."""
        s = complex(_s_of_z(np.array([np.exp(1j * w * h)]), h, discretization)[0])
        if form == "pi":
            return 1.0 + 1.0 / (s * x)
        Td = x
        return 1.0 + 1.0 / (s * alpha * Td) + s * Td / (s * Td / nf + 1.0)

    if crossover is None:
        if form == "pid":
            xs = np.logspace(-3, 3, 4001)
            lead = np.degrees(np.angle(1.0 + 1.0 / (1j * xs * alpha) + 1j * xs / (1j * xs / nf + 1.0)))
            phi = float(np.max(lead)) - 10.0
        else:
            phi = -10.0
        target = -180.0 + pm - phi
        wn = dm.natural_frequency() if np.any(np.abs(dm.continuous_poles()) > 1e-9 / h) else w_cap
        w = np.logspace(math.log10(min(1e-3 * wn, 1e-4 * w_cap)), math.log10(w_cap), 3000)
        ph = np.degrees(np.unwrap(np.angle(sign * dm.freqresp(w)[:, 0, 0])))
        ph -= 360.0 * round(ph[0] / 360.0)  # start the unwrapped phase in (-180, 180]
        below = np.flatnonzero(ph <= target)
        if below.size == 0:
            wc = w_cap
        elif below[0] == 0:
            wc = float(w[0])
        else:
            i = below[0]
            f = (target - ph[i - 1]) / (ph[i] - ph[i - 1])
            wc = float(np.exp(np.log(w[i - 1]) + f * (np.log(w[i]) - np.log(w[i - 1]))))
    else:
        wc = chk.number("crossover", crossover, lo=0.0, lo_open=True)
        if wc >= math.pi / h:
            raise OptionError(f"crossover={wc:g} rad/s must be below the Nyquist frequency {math.pi / h:.6g} rad/s")

    def design(wc: float) -> PIDGains:
        Gc = complex(sign * dm.freqresp([wc])[0, 0, 0])
        theta = _wrap_deg(-180.0 + pm - math.degrees(np.angle(Gc)))
        # the free parameter on a log grid around 1/wc; the rising branch of the phase
        xs = np.logspace(-4, 4, 2001) / wc
        ph = np.array([math.degrees(np.angle(bracket(wc, x))) for x in xs])
        if form == "pid":
            top = int(np.argmax(ph))
            xs, ph = xs[: top + 1], ph[: top + 1]
        cross = np.flatnonzero((ph[:-1] - theta) * (ph[1:] - theta) <= 0)
        if cross.size == 0:
            kind = "lead" if theta > 0 else "lag"
            raise OptionError(
                f"a {form.upper()} cannot give {pm:g} degrees of phase margin at the crossover {wc:.4g} rad/s (it "
                f"would need {theta:.1f} degrees of {kind}, it has {ph.min():.1f}..{ph.max():.1f}); lower the "
                "crossover or the phase margin"
            )
        i = int(cross[0])
        lx = scipy.optimize.brentq(
            lambda lx: math.degrees(np.angle(bracket(wc, math.exp(lx)))) - theta,
            math.log(xs[i]),
            math.log(xs[i + 1]),
            xtol=1e-14,
        )
        x = math.exp(lx)
        Kp = sign / (abs(Gc) * abs(bracket(wc, x)))
        if form == "pi":
            return PIDGains(Kp, Kp / x, 0.0, 0.0)
        return PIDGains(Kp, Kp / (alpha * x), Kp * x, x / nf)

    def largest_pole(g: PIDGains) -> float:
        ctrl = pid(model, g, inputs=dm.inputs, controlled=dm.controlled, dt=h, discretization=discretization)
        cl = np.linalg.eigvals(np.asarray(closed_loop(model, ctrl).A))
        return float(np.max(np.abs(cl))) if cl.size else 0.0

    if crossover is not None:
        g = design(wc)
        top = largest_pole(g)
        if top >= 1.0:
            warnings.warn(
                f"the {form.upper()} tuned for crossover {wc:.4g} rad/s does not stabilise the model (largest "
                f"closed-loop pole |z| = {top:.4g}); choose another crossover",
                StabilityWarning,
                stacklevel=2,
            )
        return g
    # the default crossover: the phase rule's, lowered by factors of BACKOFF until the margin is
    # reachable and the loop stable (a resonance above the crossover can cross 0 dB again)
    last: Exception | None = None
    for _ in range(BACKOFF_STEPS):
        try:
            g = design(wc)
        except OptionError as exc:
            last = exc
        else:
            if largest_pole(g) < 1.0:
                return g
            last = None
        wc /= BACKOFF
    raise OptionError(
        f"no crossover up to the phase rule's gives a stable {form.upper()} loop with {pm:g} degrees of margin"
        + (f" ({last})" if last else "")
        + "; give crossover= or use pid_place, place or lqg (--controller pole|lqg)"
    )
