"""The discrete controller representation, the design model, and the linear loop.

Every design (:mod:`sysid.closedloop.pid`, :mod:`sysid.closedloop.statefeedback`) returns a
:class:`Controller`: a discrete state-space law on deviations from the operating point
``(u0, y0)`` of the model it was designed on,

    w[k]    = [r[k] - r0 ; y[k] - y0]                  (reference of the controlled outputs, measurements)
    u[k]    = u0 + Cc xc[k] + Dc w[k]                   (command, before the actuator limits)
    xc[k+1] = Ac xc[k] + Bc w[k] + Aw (u_sat[k] - u[k])

with ``r0 = y0`` of the controlled outputs and ``u_sat`` the command the actuator actually applied
(clipped to the limits). While nothing saturates the last term vanishes and ``(Ac, Bc, Cc, Dc)`` is
the linear controller; under saturation ``Aw`` keeps the controller's states consistent with what
was applied (anti-windup). With ``Aw`` the saturated controller runs as
``xc+ = (Ac - Aw Cc) xc + (Bc - Aw Dc) w + Aw u_sat``, which the designs make stable (the
"observer form" of Astrom & Wittenmark, *Computer-Controlled Systems*, 3rd ed., Prentice Hall,
1997, sec. 9.4).

Sampling convention (the same in :mod:`sysid.closedloop.runner`): a controller whose command does
not depend on the current measurement (``Dc`` zero in its measurement columns, *strictly proper*)
computes ``u[k]`` from past measurements, and ``y[k]`` is then measured with ``u[k]`` applied, as
the discrete model ``y[k] = C x[k] + D u[k]`` says. A controller with measurement feedthrough (PID,
current-estimator observers) samples ``y[k]`` first, while the previous command still acts: for a
strictly proper model (``D = 0``) the two coincide.

:func:`design_model` restricts a model to the channels a controller uses, discretised at its
sample time; :func:`closed_loop` builds the linear loop of a controller and its design model
(reference to measurements and commands), whose poles the designs are checked against.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import scipy.optimize
import scipy.signal
from numpy.typing import ArrayLike, NDArray

from sysid._frozen import lock_fields
from sysid.closedloop import _checks as chk
from sysid.data import _freeze, thaw
from sysid.errors import DimensionError, OptionError
from sysid.models import IdentifiedModel, minimal_realization, statespace

__all__ = ["Controller", "DesignModel", "design_model", "closed_loop", "Model", "Names"]

Array = NDArray[np.float64]
Model = IdentifiedModel | control.StateSpace
Names = Sequence[str] | str | None

#: the time scale [samples] on which a loop sampled at dt acts: it rises in 10-30 samples and
#: settles within about 100 (Astrom & Wittenmark 1997, sec. 7.3, the choice of sampling period);
#: the default design scales (output swings, natural frequency) are taken over this horizon
HORIZON = 100

#: relative accuracy demanded of a pole placement: scipy's place_poles reaches ~1e-12 on
#: well-conditioned problems and ~1e-4 on an 11-state single-output observer; an error beyond
#: 0.1 % means the gain is too ill-conditioned to trust (choose other poles, or lqg)
PLACE_RTOL = 1e-3


class _Channels:
    """Sizes of a record with ``inputs``, ``measured`` and ``controlled`` channel names."""

    __slots__ = ()
    inputs: tuple[str, ...]
    measured: tuple[str, ...]
    controlled: tuple[str, ...]

    @property
    def nu(self) -> int:
        """Number of driven inputs."""
        return len(self.inputs)

    @property
    def nm(self) -> int:
        """Number of measured outputs."""
        return len(self.measured)

    @property
    def nr(self) -> int:
        """Number of controlled outputs (references)."""
        return len(self.controlled)

    @property
    def controlled_index(self) -> tuple[int, ...]:
        """Positions of the controlled outputs among the measured ones."""
        return tuple(self.measured.index(n) for n in self.controlled)


# ---------------------------------------------------------------------------------------------
# the controller
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class Controller(_Channels):
    """A discrete linear controller with anti-windup (module docstring for the equations).

    Parameters
    ----------
    Ac : ndarray, shape (nc, nc)
    Bc : ndarray, shape (nc, nr + nm)
        Columns: references of the controlled outputs, then measurements (deviations).
    Cc : ndarray, shape (nu, nc)
    Dc : ndarray, shape (nu, nr + nm)
    Aw : ndarray, shape (nc, nu)
        Anti-windup gain on ``u_sat - u``; zero for a controller unaware of saturation.
    dt : float
        Sample time [s].
    inputs : tuple of str
        The plant inputs it drives (``nu``).
    measured : tuple of str
        The outputs it measures (``nm``).
    controlled : tuple of str
        The measured outputs that follow a reference (``nr``), a subset of ``measured``.
    u0 : ndarray, shape (nu,)
        Command at the operating point [input units].
    y0 : ndarray, shape (nm,)
        Measurements at the operating point [output units].
    u_limits : ndarray, shape (nu, 2)
        ``[low, high]`` command limits (``-inf, inf`` when unbounded); the runner also applies
        the plant's own input limits.
    kind : str
        ``"pid"``, ``"place"``, ``"lqg"``, ``"2dof"``, ...
    design : mapping
        How it was designed (gains, poles, weights): JSON-ready.
    """

    Ac: Array
    Bc: Array
    Cc: Array
    Dc: Array
    Aw: Array
    dt: float
    inputs: tuple[str, ...]
    measured: tuple[str, ...]
    controlled: tuple[str, ...]
    u0: Array
    y0: Array
    u_limits: Array
    kind: str = "linear"
    design: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        dt = chk.number("dt", self.dt, lo=0.0, lo_open=True)
        inputs, measured, controlled = (tuple(getattr(self, k)) for k in ("inputs", "measured", "controlled"))
        for kind, ns in (("input", inputs), ("measured output", measured), ("controlled output", controlled)):
            if not all(isinstance(n, str) and n for n in ns) or len(set(ns)) != len(ns):
                raise OptionError(f"controller {kind} names {list(ns)} must be distinct non-empty strings")
        if not inputs or not measured:
            raise DimensionError("a controller needs at least one driven input and one measured output")
        missing = [n for n in controlled if n not in measured]
        if missing:
            raise OptionError(
                f"controlled outputs {missing} are not measured; the controller measures {list(measured)}"
            )
        nu, nm, nr = len(inputs), len(measured), len(controlled)
        Ac = np.asarray(self.Ac, dtype=float)
        nc = Ac.shape[0] if Ac.ndim == 2 else 0
        set_(self, "Ac", chk.matrix("Ac", Ac, (nc, nc)))
        set_(self, "Bc", chk.matrix("Bc", self.Bc, (nc, nr + nm)))
        set_(self, "Cc", chk.matrix("Cc", self.Cc, (nu, nc)))
        set_(self, "Dc", chk.matrix("Dc", self.Dc, (nu, nr + nm)))
        set_(self, "Aw", chk.matrix("Aw", self.Aw, (nc, nu)))
        set_(self, "u0", chk.vector("u0", self.u0, nu))
        set_(self, "y0", chk.vector("y0", self.y0, nm))
        set_(self, "u_limits", chk.limits("u_limits", self.u_limits, nu))
        set_(self, "dt", dt)
        set_(self, "inputs", inputs)
        set_(self, "measured", measured)
        set_(self, "controlled", controlled)
        set_(self, "kind", str(self.kind))
        set_(self, "design", _freeze(dict(self.design)))

    # -- sizes and views -------------------------------------------------------------------
    @property
    def nc(self) -> int:
        """Number of controller states."""
        return int(self.Ac.shape[0])

    @property
    def r0(self) -> Array:
        """Reference at the operating point: ``y0`` of the controlled outputs, shape (nr,)."""
        return self.y0[list(self.controlled_index)]

    @property
    def strictly_proper(self) -> bool:
        """Whether the command ignores the current measurement (zero measurement columns of ``Dc``)."""
        return not bool(np.any(self.Dc[:, self.nr :] != 0))

    @property
    def poles(self) -> NDArray[np.complex128]:
        """Eigenvalues of ``Ac`` (the unsaturated controller's poles)."""
        return np.linalg.eigvals(self.Ac) if self.nc else np.zeros(0, dtype=complex)

    def statespace(self) -> control.StateSpace:
        """``(Ac, Bc, Cc, Dc)`` as a discrete StateSpace, inputs ``r:<out>``, ``y:<out>``, outputs ``u:<in>``."""
        return statespace(
            self.Ac,
            self.Bc,
            self.Cc,
            self.Dc,
            self.dt,
            input_names=[f"r:{n}" for n in self.controlled] + [f"y:{n}" for n in self.measured],
            output_names=[f"u:{n}" for n in self.inputs],
            state_names=[f"xc{i}" for i in range(self.nc)],
            name=self.kind,
        )

    def replace(self, **changes: Any) -> Controller:
        """A copy with some fields changed (validated again), e.g. ``u_limits``."""
        fields = {k: getattr(self, k) for k in self.__slots__}
        fields.update(changes)
        fields["design"] = thaw(fields["design"])
        return Controller(**fields)

    def describe(self) -> dict[str, Any]:
        """JSON-ready description: channels, operating point, limits, matrices, poles and design."""
        return {
            "kind": self.kind,
            "dt": self.dt,
            "inputs": list(self.inputs),
            "measured": list(self.measured),
            "controlled": list(self.controlled),
            "u0": self.u0.tolist(),
            "y0": self.y0.tolist(),
            "u_limits": self.u_limits.tolist(),
            "order": self.nc,
            "strictly_proper": self.strictly_proper,
            "poles": [complex(p) for p in self.poles],
            "Ac": self.Ac.tolist(),
            "Bc": self.Bc.tolist(),
            "Cc": self.Cc.tolist(),
            "Dc": self.Dc.tolist(),
            "Aw": self.Aw.tolist(),
            "design": thaw(self.design),
        }

    def start(self) -> _LinearLaw:
        """A fresh runtime state of this law (at the operating point), for the loop runner."""
        return _LinearLaw(self)


class _LinearLaw:
    """Mutable runtime of a :class:`Controller` (one per closed-loop run; not part of the API).

    ``command(t, r, y)`` returns the unsaturated command; ``update(t, r, y, u_applied)`` advances
    the state. With a strictly proper controller ``command`` is called with ``y=None``.
    """

    __slots__ = ("xc", "Ac", "Bcr", "Bcy", "Cc", "Dcr", "Dcy", "Aw", "u0", "y0", "r0", "u", "wr", "wy", "sp")

    def __init__(self, c: Controller) -> None:
        nr = c.nr
        self.Ac, self.Cc, self.Aw = c.Ac, c.Cc, c.Aw
        self.Bcr, self.Bcy = np.ascontiguousarray(c.Bc[:, :nr]), np.ascontiguousarray(c.Bc[:, nr:])
        self.Dcr, self.Dcy = np.ascontiguousarray(c.Dc[:, :nr]), np.ascontiguousarray(c.Dc[:, nr:])
        self.u0, self.y0, self.r0 = c.u0, c.y0, c.r0
        self.xc = np.zeros(c.nc)
        self.sp = c.strictly_proper
        self.u = c.u0.copy()
        self.wr = np.zeros(nr)
        self.wy = np.zeros(c.nm)

    def command(self, t: float, r: Array, y: Array | None) -> Array:
        self.wr = r - self.r0
        u = self.Cc @ self.xc + self.Dcr @ self.wr + self.u0
        if not self.sp:
            self.wy = y - self.y0  # type: ignore[operator]
            u = u + self.Dcy @ self.wy
        self.u = u
        return u

    def update(self, t: float, r: Array, y: Array, u_applied: Array) -> None:
        if self.sp:
            self.wy = y - self.y0
        self.xc = self.Ac @ self.xc + self.Bcr @ self.wr + self.Bcy @ self.wy + self.Aw @ (u_applied - self.u)


# ---------------------------------------------------------------------------------------------
# the design model
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class DesignModel(_Channels):
    """A model restricted to the driven inputs and measured outputs, discrete at the controller's ``dt``.

    ``x[k+1] = A x[k] + B (u[k] - u0)``, ``y[k] - y0 = C x[k] + D (u[k] - u0)`` (driven inputs and
    measured outputs only; other inputs held at their operating values).

    Attributes
    ----------
    A, B, C, D : ndarray, shapes (nx, nx), (nx, nu), (nm, nx), (nm, nu)
    dt : float
    inputs, measured, controlled : tuple of str
    u0, y0 : ndarray, shapes (nu,), (nm,)
    noise : tuple of ndarray or None
        ``(Q, R, S)`` of an identified innovations model restricted to the measured outputs
        (``Q = K Sigma K^T``, ``R = Sigma_mm``, ``S = K Sigma_m``), or None without a noise model.
    """

    A: Array
    B: Array
    C: Array
    D: Array
    dt: float
    inputs: tuple[str, ...]
    measured: tuple[str, ...]
    controlled: tuple[str, ...]
    u0: Array
    y0: Array
    noise: tuple[Array, Array, Array] | None = None

    def __post_init__(self) -> None:
        lock_fields(self)

    @property
    def nx(self) -> int:
        """Number of states."""
        return int(self.A.shape[0])

    @property
    def ic(self) -> list[int]:
        """Positions of the controlled outputs among the measured ones (a list, for indexing)."""
        return list(self.controlled_index)

    @property
    def feedthrough(self) -> bool:
        """Whether ``D`` (driven inputs to measured outputs) is nonzero."""
        return bool(np.any(self.D != 0))

    def freqresp(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """``G(e^{j omega dt})``, shape (len(omega), nm, nu), omega in rad/s."""
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        z = np.exp(1j * w * self.dt)
        if self.nx == 0:
            return np.broadcast_to(self.D, (w.size, self.nm, self.nu)).astype(complex)
        M = z[:, None, None] * np.eye(self.nx) - self.A
        X = np.linalg.solve(M, np.broadcast_to(self.B, (w.size, self.nx, self.nu)).astype(complex))
        return self.C @ X + self.D

    def continuous_poles(self) -> NDArray[np.complex128]:
        """``ln(z) / dt`` of the poles (the continuous-time equivalents) [rad/s]."""
        z = np.linalg.eigvals(self.A) if self.nx else np.zeros(0, dtype=complex)
        with np.errstate(divide="ignore"):
            return np.log(z.astype(complex)) / self.dt

    def natural_frequency(self) -> float:
        """The slowest ``|ln z| / dt`` over the poles a loop sampled at ``dt`` sees as dynamics [rad/s].

        Poles slower than ``1 / (HORIZON dt)`` (integrators, and modes that do not move within the
        loop's time scale of about :data:`HORIZON` samples) are passed over.
        """
        s = np.abs(self.continuous_poles())
        s = s[np.isfinite(s) & (s >= 1.0 / (HORIZON * self.dt))]
        if s.size == 0:
            raise OptionError(
                f"the model has no pole faster than 1/({HORIZON} dt) = {1.0 / (HORIZON * self.dt):.4g} rad/s (only "
                "integrators or very slow modes), so no natural frequency; give the poles or a bandwidth (rad/s)"
            )
        return float(np.min(s))

    def gain(self, *, omega: float | None = None) -> Array:
        """Gain from the driven inputs to the controlled outputs, shape (nr, nu).

        The DC gain ``Cc (I - A)^-1 B + Dcc``; for a model with a pole at ``z = 1`` (an
        integrator) the magnitude ``|G(e^{j omega dt})|`` at ``omega`` (default 1 % of Nyquist).
        """
        ic = self.ic
        if omega is None and not self.integrating:
            G = self.C[ic] @ np.linalg.solve(np.eye(self.nx) - self.A, self.B) + self.D[ic] if self.nx else self.D[ic]
            return np.asarray(G, dtype=float)
        w = 0.01 * math.pi / self.dt if omega is None else omega
        return np.abs(self.freqresp([w])[0][ic])

    @property
    def integrating(self) -> bool:
        """Whether ``I - A`` is singular to working precision (a pole at ``z = 1``)."""
        if self.nx == 0:
            return False
        return bool(np.min(np.abs(np.linalg.eigvals(self.A) - 1.0)) < 1e-9)


def controller_on(
    dm: DesignModel,
    *,
    Ac: ArrayLike,
    Bc: ArrayLike,
    Cc: ArrayLike,
    Dc: ArrayLike,
    Aw: ArrayLike,
    u_limits: ArrayLike | None,
    kind: str,
    design: Mapping[str, Any],
) -> Controller:
    """A :class:`Controller` on the channels, operating point and sample time of ``dm``."""
    return Controller(
        Ac=Ac, Bc=Bc, Cc=Cc, Dc=Dc, Aw=Aw, dt=dm.dt, inputs=dm.inputs, measured=dm.measured,
        controlled=dm.controlled, u0=dm.u0, y0=dm.y0, u_limits=chk.limits("u_limits", u_limits, dm.nu),
        kind=kind, design=design,
    )  # fmt: skip


def _sys_of(model: Model) -> tuple[control.StateSpace, Array, Array, IdentifiedModel | None]:
    if isinstance(model, IdentifiedModel):
        return model.sys, np.asarray(model.u0), np.asarray(model.y0), model
    if isinstance(model, control.StateSpace):
        return model, np.zeros(model.ninputs), np.zeros(model.noutputs), None
    raise OptionError(f"model is a {type(model).__name__}; pass a sysid.models.IdentifiedModel or a control.StateSpace")


def design_model(
    model: Model,
    *,
    inputs: Names = None,
    measured: Names = None,
    controlled: Names = None,
    dt: float | None = None,
    minimal: bool = True,
) -> DesignModel:
    """Restrict a model to the channels a controller uses, discretised at its sample time.

    Parameters
    ----------
    model : IdentifiedModel or control.StateSpace
        Discrete (its ``dt`` is the controller's) or continuous (then ``dt`` is required and the
        model is discretised with a zero-order hold). A StateSpace has the operating point 0.
    inputs : str or sequence of str, optional
        Driven inputs (default: all the model's inputs).
    measured : str or sequence of str, optional
        Measured outputs (default: the controlled ones).
    controlled : str or sequence of str, optional
        Outputs that follow references (default: the measured ones when given, else the model's
        only output).
    dt : float, optional
        Controller sample time [s]; must equal a discrete model's.
    minimal : bool
        Keep only the modes the driven inputs (or the innovations) move and the measured outputs
        see (:func:`_minimal`): a cyclic angle that no measured output depends on, or a channel
        of a larger model that does not reach the measurements, is not designed for. The state
        basis is then the decomposition's, not the model's.

    Raises
    ------
    OptionError
        Unknown channel names, ambiguous defaults, a ``dt`` that differs from the model's.
    """
    if not isinstance(minimal, bool):
        raise OptionError("minimal must be True or False")
    r = _restrict(model, inputs, measured, controlled, minimal=minimal)
    mdt = r.dt
    if dt is not None:
        dt = chk.number("dt", dt, lo=0.0, lo_open=True)
    if mdt > 0:
        if dt is not None and not math.isclose(dt, mdt, rel_tol=1e-9):
            raise OptionError(
                f"dt={dt:g} s differs from the model's sample time {mdt:g} s; design at the model's rate or "
                "resample the model first"
            )
        h = mdt
    else:
        if dt is None:
            raise OptionError("the model is continuous-time; give the controller's sample time dt (s)")
        h = dt
    A, B, C, D = r.A, r.B, r.C, r.D
    if mdt == 0 and A.shape[0]:
        A, B, C, D, _ = scipy.signal.cont2discrete((A, B, C, D), h, method="zoh")
    ident, im, iu, drv, mea, ctl, u0, y0 = r.ident, r.im, r.iu, r.inputs, r.measured, r.controlled, r.u0, r.y0
    noise = None
    if r.K is not None:
        K = r.K
        Sig = np.asarray(ident.noise_cov)  # type: ignore[union-attr]
        Sig = 0.5 * (Sig + Sig.T)
        noise = (K @ Sig @ K.T, Sig[np.ix_(im, im)], K @ Sig[:, im])
    return DesignModel(
        A=np.array(A, order="C"),
        B=np.array(B, order="C"),
        C=np.array(C, order="C"),
        D=np.array(D, order="C"),
        dt=h,
        inputs=drv,
        measured=mea,
        controlled=ctl,
        u0=u0[iu].copy(),
        y0=y0[im].copy(),
        noise=noise,
    )


@dataclass(frozen=True)
class _Restricted:
    """A model's matrices restricted to the chosen channels, in its own time domain."""

    A: Array
    B: Array
    C: Array
    D: Array
    dt: float
    inputs: tuple[str, ...]
    measured: tuple[str, ...]
    controlled: tuple[str, ...]
    iu: list[int]
    im: list[int]
    u0: Array
    y0: Array
    ident: IdentifiedModel | None
    K: Array | None  # innovations gain (nx, ny) of a discrete identified model with a noise model


def _restrict(model: Model, inputs: Names, measured: Names, controlled: Names, *, minimal: bool = True) -> _Restricted:
    """Pick the channels (defaults and checks of :func:`design_model`) and restrict the matrices
    (to a minimal realisation with ``minimal``, see :func:`_minimal`)."""
    sys, u0, y0, ident = _sys_of(model)
    mdt = chk.sample_time(sys)
    ins, outs = tuple(sys.input_labels), tuple(sys.output_labels)
    drv = chk.names("input", inputs, ins, ins)
    if controlled is None:
        if measured is not None:
            ctl = chk.names("measured output", measured, outs, ())
        elif len(outs) == 1:
            ctl = outs
        else:
            raise OptionError(
                f"the model has {len(outs)} outputs ({', '.join(outs)}); choose the controlled one(s) with controlled="
            )
    else:
        ctl = chk.names("controlled output", controlled, outs, ())
    mea = chk.names("measured output", measured, outs, ctl)
    missing = [n for n in ctl if n not in mea]
    if missing:
        raise OptionError(f"controlled outputs {missing} must also be measured (measured={list(mea)})")
    iu = [ins.index(n) for n in drv]
    im = [outs.index(n) for n in mea]
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    nx = A.shape[0] if A.size else 0
    A, B, C, D = A.reshape(nx, nx), B.reshape(nx, -1)[:, iu], C.reshape(len(outs), nx)[im], D[np.ix_(im, iu)]
    K = None
    if ident is not None and mdt > 0 and np.any(np.asarray(ident.noise_cov) != 0):
        K = np.asarray(ident.K, dtype=float)
    if minimal and nx:
        A, B, C, K = _minimal(A, B, C, K, mdt)
    return _Restricted(A, B, C, D, mdt, drv, mea, ctl, iu, im, u0, y0, ident, K)


def _minimal(A: Array, B: Array, C: Array, K: Array | None, dt: float) -> tuple[Array, Array, Array, Array | None]:
    """The modes reachable from ``[B, K]`` and observable from ``C`` (Kalman decomposition).

    :func:`sysid.models.minimal_realization` (balanced block-Krylov staircase; no slycot needed)
    on ``(A, [B, K], C)``, so that the innovations gain is carried into the reduced basis.
    Only stable or marginal modes may be dropped (a cyclic angle, an integrator no output sees):
    an unstable mode that the inputs cannot move or the outputs cannot see is an error, since no
    controller of these channels stabilises it. Unchanged when nothing is removed.
    """
    n, nb = A.shape[0], B.shape[1]
    Bn = B if K is None else np.hstack([B, K])
    sys = control.ss(A, Bn, C, np.zeros((C.shape[0], Bn.shape[1])), dt if dt > 0 else 0)
    red = minimal_realization(sys)
    if red.nstates == n:
        return A, B, C, K
    Am, Bm, Cm = (np.asarray(M, dtype=float) for M in (red.A, red.B, red.C))
    full, kept = np.linalg.eigvals(A), np.linalg.eigvals(Am)
    dist = np.abs(kept[:, None] - full[None, :])
    _, cols = scipy.optimize.linear_sum_assignment(dist)
    removed = np.delete(full, cols)
    margin = np.abs(removed) - 1.0 if dt > 0 else removed.real
    scale = 1.0 if dt > 0 else max(1.0, float(np.max(np.abs(full))))
    if np.any(margin > 1e-9 * scale):
        bad = removed[np.argmax(margin)]
        raise OptionError(
            f"the model has an unstable mode ({'z' if dt > 0 else 's'} = {complex(bad):.6g}) that the driven inputs "
            "cannot move or the measured outputs cannot see; no controller of these channels stabilises it: drive or "
            "measure other channels"
        )
    nm = Am.shape[0] if Am.size else 0  # a channel that is pure feedthrough keeps no state
    Am, Bm = Am.reshape(nm, nm), Bm.reshape(nm, Bn.shape[1])
    return Am, Bm[:, :nb], Cm.reshape(C.shape[0], nm), None if K is None else Bm[:, nb:]


def _siso(dm: DesignModel, what: str) -> None:
    if dm.nu != 1 or dm.nr != 1 or dm.nm != 1:
        raise OptionError(
            f"{what} is single-input single-output: choose one input and one output (inputs=..., controlled=...); "
            f"got inputs {list(dm.inputs)}, measured {list(dm.measured)}"
        )


def _pole_error(got: ArrayLike, want: ArrayLike) -> float:
    """Largest relative distance between two pole sets after optimal matching."""
    g, w = np.asarray(got, dtype=complex), np.asarray(want, dtype=complex)
    if g.size != w.size:
        return math.inf
    if g.size == 0:
        return 0.0
    dist = np.abs(g[:, None] - w[None, :])
    r, c = scipy.optimize.linear_sum_assignment(dist)
    return float(np.max(dist[r, c] / np.maximum(1.0, np.abs(w[c]))))


# ---------------------------------------------------------------------------------------------
# the linear loop
# ---------------------------------------------------------------------------------------------
def closed_loop(model: Model, controller: Controller) -> control.StateSpace:
    """The loop of ``controller`` and its design model, without saturation.

    Inputs: the reference deviations ``r:<out>`` (nr); outputs: the measured-output deviations
    ``y:<out>`` then the command deviations ``u:<in>``. The sampling follows the module's
    convention: with a strictly proper controller ``y[k] = C x[k] + D u[k]``; with measurement
    feedthrough ``y[k]`` is sampled under the previous command (an extra state ``u[k-1]`` when the
    model has feedthrough ``D``). The model is the minimal design model (:func:`design_model`):
    modes the controller's channels neither move nor see are left out (they are stable or
    marginal, and the controller does not change them). Its poles are the loop's: for
    :func:`place` the requested regulator and observer poles.
    """
    if not isinstance(controller, Controller):
        raise OptionError(f"controller must be a Controller, got {type(controller).__name__}")
    dm = design_model(
        model,
        inputs=controller.inputs,
        measured=controller.measured,
        controlled=controller.controlled,
        dt=controller.dt,
    )
    A, B, C, D = dm.A, dm.B, dm.C, dm.D
    nr = controller.nr
    Ac, Cc, Bcr, Bcy = controller.Ac, controller.Cc, controller.Bc[:, :nr], controller.Bc[:, nr:]
    Dcr, Dcy = controller.Dc[:, :nr], controller.Dc[:, nr:]
    n, nc, nu, nm = dm.nx, controller.nc, dm.nu, dm.nm
    Z = np.zeros
    if controller.strictly_proper:
        Acl = np.block([[A, B @ Cc], [Bcy @ C, Ac + Bcy @ D @ Cc]])
        Bcl = np.vstack([B @ Dcr, Bcr + Bcy @ D @ Dcr])
        Ccl = np.block([[C, D @ Cc], [Z((nu, n)), Cc]])
        Dcl = np.vstack([D @ Dcr, Dcr])
    elif not dm.feedthrough:
        Acl = np.block([[A + B @ Dcy @ C, B @ Cc], [Bcy @ C, Ac]])
        Bcl = np.vstack([B @ Dcr, Bcr])
        Ccl = np.block([[C, Z((nm, nc))], [Dcy @ C, Cc]])
        Dcl = np.vstack([Z((nm, nr)), Dcr])
    else:
        Acl = np.block([[A + B @ Dcy @ C, B @ Cc, B @ Dcy @ D], [Bcy @ C, Ac, Bcy @ D], [Dcy @ C, Cc, Dcy @ D]])
        Bcl = np.vstack([B @ Dcr, Bcr, Dcr])
        Ccl = np.block([[C, Z((nm, nc)), D], [Dcy @ C, Cc, Dcy @ D]])
        Dcl = np.vstack([Z((nm, nr)), Dcr])
    return statespace(
        Acl,
        Bcl,
        Ccl,
        Dcl,
        dm.dt,
        input_names=[f"r:{o}" for o in controller.controlled],
        output_names=[f"y:{o}" for o in dm.measured] + [f"u:{i}" for i in dm.inputs],
        name="closed_loop",
    )
