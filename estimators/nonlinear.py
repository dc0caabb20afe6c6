"""Nonlinear state estimation: extended and unscented Kalman filters.

The model (:class:`NonlinearModel`) has additive Gaussian noise::

    x[k+1] = F(x[k], u[k]) + w[k],   y[k] = h(x[k], u[k]) + v[k],   w ~ N(0, Q), v ~ N(0, R)

where the one-sample map ``F`` is either given (``time="discrete"``: ``f`` *is* ``F``) or obtained
from a continuous right-hand side ``dx/dt = f(x, u)`` by ``nsub`` classical Runge-Kutta steps under
a zero-order-hold input (``time="continuous"``; Hairer, Norsett & Wanner, *Solving Ordinary
Differential Equations I*, 2nd ed. 1993, Table 1.2). ``Q`` is the covariance of the noise over one
sample in both cases.

Functions have the signatures of :mod:`plants._integrate`, so that a compiled plant's right-hand
side and output map can be used as they are::

    f(x, u, p, out)        # writes F(x, u) (discrete) or dx/dt (continuous) into out, shape (nx,)
    h(x, u, p, out)        # writes y into out, shape (ny,)
    f_jacobian(x, u, p, J) # optional: d f / d x into J, shape (nx, nx) (of the rhs when continuous)
    h_jacobian(x, u, p, J) # optional: d h / d x into J, shape (ny, nx)

with ``p`` the model's parameter vector. Missing Jacobians are central finite differences with
steps ``eps^(1/3) max(|x_j|, scale_j)`` (Nocedal & Wright, *Numerical Optimization*, 2nd ed. 2006,
sec. 8.1). A continuous model with ``f_jacobian`` gets the exact derivative of its Runge-Kutta map
(the tangent of every stage, chain rule through the scheme).

- :func:`extended_kalman_filter`: the EKF with a Joseph-form update. When every function is
  compiled with numba (``@numba.njit``), a compiled loop runs it (``backend="fast"``, >= 1e5
  samples/s for nx = 6: bench/bench_estimation.py); ``backend="filterpy"`` runs
  :class:`filterpy.kalman.ExtendedKalmanFilter`, the reference, with any Python functions.
- :func:`unscented_kalman_filter`: filterpy's :class:`~filterpy.kalman.UnscentedKalmanFilter` with
  :class:`~filterpy.kalman.MerweScaledSigmaPoints`, covariances symmetrised after every step, and
  a recovery where a Cholesky factorisation fails (the covariance is replaced by the nearest
  positive definite matrix, :func:`nearest_spd`; counted in ``FilterResult.spd_repairs``).

Input noise. A rig's process disturbance is often white noise added to an input and held over
each sample (``plants.rig.run_experiment(disturbance=...)``): ``x[k+1] = F(x[k], u[k] + d[k])``
with ``d ~ N(0, Qu)``. :class:`NonlinearModel` takes ``Qu`` as ``input_noise``; both filters then
use the process noise ``Q_k = Q + G_k Qu G_k^T`` of sample ``k``, with ``G_k = dF/du`` at the
filtered estimate (the first-order propagation of a non-additive noise, ``P^- = F P F^T + L Q
L^T`` with ``L = dF/dw``: Simon, *Optimal State Estimation*, 2006, sec. 13.2; exact for a map
linear in ``u``). ``G_k`` is taken by
central differences in the noisy inputs (steps ``eps^(1/3) max(|u_j|, input_scale_j)``), or from
``f_input_jacobian`` for a discrete map.

Measured outputs. ``h`` may compute more outputs than are measured (a plant's output map):
``h_outputs`` is how many it writes and ``measured`` which of them the data hold, in order.

Smoothing (``smooth=True``). The Rauch-Tung-Striebel pass ``G_k = C_k P_pred[k+1]^-1``,
``x_s[k] = x_f[k] + G_k (x_s[k+1] - x_pred[k+1])``, ``P_s[k] = P_f[k] + G_k (P_s[k+1] -
P_pred[k+1]) G_k^T``, where ``C_k`` is the cross-covariance of ``x_k`` and ``x_{k+1}`` given
``y_0..y_k``: ``P_f[k] F_k^T`` for the EKF (the extended RTS smoother, Sarkka, *Bayesian Filtering
and Smoothing*, 2013, Algorithm 9.1) and the sigma-point cross-covariance ``sum_i Wc_i (X_i -
x_f[k]) (F(X_i) - x_pred[k+1])^T`` for the UKF (the unscented RTS smoother: Sarkka, IEEE TAC
53(3), 2008; 2013, Algorithm 9.3).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import scipy.linalg
from numba import boolean, float64, int64, njit, types, void
from numba.core.errors import NumbaError
from numba.core.types.function_type import WrapperAddressProtocol
from numba.core.typing.templates import Signature
from numba.extending import is_jitted
from numpy.typing import ArrayLike, NDArray

from estimators.kalman import (
    _M,
    _T,
    _V,
    FilterResult,
    _check_truth,
    _covariance,
    _finish,
    _float_array,
    _gains,
    _joseph_workspace,
    _names,
    _propagate_cov,
    _rts_kernel,
    _Run,
    _signals,
    _update_step,
    _vector,
    _writable,
)
from sysid._frozen import lock
from sysid.data import Experiment
from sysid.errors import DataError, DimensionError, OptionError, SolverError

try:  # numba's own lookup of a first-class function's address (what it does on every call)
    from numba.experimental.function_type import _get_wrapper_address
except ImportError:  # pragma: no cover - another numba: the dispatchers are passed as they are
    _get_wrapper_address = None

__all__ = [
    "STEP_SIG",
    "JACOBIAN_SIG",
    "NonlinearModel",
    "extended_kalman_filter",
    "unscented_kalman_filter",
    "nearest_spd",
]

Array = NDArray[np.float64]

#: ``f(x, u, p, out) -> None`` (the signature of plants._integrate.RHS_SIG)
STEP_SIG = void(float64[::1], float64[::1], float64[::1], float64[::1])
#: ``jac(x, u, p, J) -> None`` with ``J`` of shape (n_out, nx)
JACOBIAN_SIG = void(float64[::1], float64[::1], float64[::1], float64[:, ::1])
_STEP = types.FunctionType(STEP_SIG)
_JAC = types.FunctionType(JACOBIAN_SIG)

#: relative step of the central differences: the cube root of the machine epsilon balances the
#: truncation error O(h^2) against rounding O(eps / h) (Nocedal & Wright 2006, sec. 8.1)
FD_REL = float(np.finfo(np.float64).eps ** (1.0 / 3.0))


@njit(JACOBIAN_SIG, cache=True)
def _no_jacobian(x, u, p, J):  # pragma: no cover - compiled placeholder for a missing Jacobian
    J[:, :] = np.nan


@dataclass(frozen=True, slots=True, eq=False, kw_only=True)
class NonlinearModel:
    """A nonlinear state-space model with additive Gaussian noise (see the module docstring).

    Parameters
    ----------
    f, h : callable
        ``f(x, u, p, out)`` and ``h(x, u, p, out)``, writing into ``out``.
    nx, nu, ny : int
        Numbers of states (>= 1), inputs (>= 0) and outputs (>= 1).
    Q : array_like, shape (nx, nx)
        Process noise covariance over one sample (positive semidefinite).
    R : array_like, shape (ny, ny)
        Measurement noise covariance (positive definite).
    dt : float
        Sample time [s].
    params : array_like, shape (np,), optional
        The parameter vector ``p`` passed to every function.
    f_jacobian, h_jacobian : callable, optional
        ``d f/d x`` and ``d h/d x`` (see the module docstring); finite differences otherwise.
    time : {"discrete", "continuous"}
        Whether ``f`` is the one-sample map or the right-hand side ``dx/dt``.
    nsub : int
        Runge-Kutta steps per sample (continuous time), >= 1.
    state_scale : array_like, shape (nx,), optional
        Typical size of each state (finite-difference steps), > 0; ones by default.
    state_names, input_names, output_names : sequence of str, optional
        ``output_names`` names the measured outputs.
    input_noise : array_like, shape (nu, nu), optional
        Covariance ``Qu`` of a white disturbance added to the inputs and held over each sample
        [input units^2] (module docstring, "Input noise"); positive semidefinite. None: no input
        noise (``Q`` alone).
    input_scale : array_like, shape (nu,), optional
        Typical size of each input (finite-difference steps of ``dF/du``), > 0; ones by default.
    f_input_jacobian : callable, optional
        ``f_input_jacobian(x, u, p, G)`` writes ``dF/du`` into ``G`` (nx, nu); discrete time only
        (a continuous model's input derivative through the Runge-Kutta map is taken by central
        differences).
    h_outputs : int, optional
        Number of values ``h`` writes (default ``ny``); ``h_jacobian`` then writes
        ``(h_outputs, nx)``.
    measured : sequence of int, optional
        Which of ``h``'s outputs are measured, in the order of the data's columns (default all,
        in order); ``ny`` must equal its length.
    """

    f: Callable[..., None]
    h: Callable[..., None]
    nx: int
    nu: int
    ny: int
    Q: Array
    R: Array
    dt: float
    params: Array | None = None
    f_jacobian: Callable[..., None] | None = None
    h_jacobian: Callable[..., None] | None = None
    time: Literal["discrete", "continuous"] = "discrete"
    nsub: int = 1
    state_scale: Array | None = None
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    input_noise: Array | None = None
    input_scale: Array | None = None
    f_input_jacobian: Callable[..., None] | None = None
    h_outputs: int | None = None
    measured: tuple[int, ...] | None = None
    compiled: bool = field(init=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("nx", "nu", "ny"):
            v = getattr(self, name)
            if not isinstance(v, int | np.integer) or isinstance(v, bool) or v < (0 if name == "nu" else 1):
                raise DimensionError(f"{name}={v!r} must be an integer >= {0 if name == 'nu' else 1}")
        for name in ("f", "h", "f_jacobian", "h_jacobian", "f_input_jacobian"):
            v = getattr(self, name)
            if not (callable(v) or (v is None and name.endswith("jacobian"))):
                raise DataError(f"{name} is a {type(v).__name__}, not a function {name}(x, u, p, out)")
        if self.time not in ("discrete", "continuous"):
            raise OptionError(f"unknown time {self.time!r}; use 'discrete' or 'continuous'")
        if not isinstance(self.nsub, int | np.integer) or isinstance(self.nsub, bool) or self.nsub < 1:
            raise OptionError(f"nsub={self.nsub!r} must be an integer >= 1")
        try:
            dt = float(self.dt)
        except (TypeError, ValueError):
            raise DataError(f"dt={self.dt!r} is not a number; give the sample time in seconds") from None
        if not (math.isfinite(dt) and dt > 0):
            raise DataError(f"dt={self.dt!r} is not a positive sample time in seconds")
        nx, ny = int(self.nx), int(self.ny)
        p = np.zeros(0) if self.params is None else _float_array("params", self.params).ravel()
        if not np.all(np.isfinite(p)):
            raise DataError("params has non-finite entries")
        scale = np.ones(nx) if self.state_scale is None else _vector("state_scale", self.state_scale, nx)
        if np.any(scale <= 0):
            raise DataError("state_scale must be positive (the typical size of each state)")
        Q = _covariance("Q", self.Q, nx)
        R = _covariance("R", self.R, ny, definite=True)
        nu = int(self.nu)
        Qu = None if self.input_noise is None else _covariance("input_noise", self.input_noise, nu)
        uscale = np.ones(nu) if self.input_scale is None else _vector("input_scale", self.input_scale, nu)
        if np.any(uscale <= 0):
            raise DataError("input_scale must be positive (the typical size of each input)")
        if self.f_input_jacobian is not None and self.time == "continuous":
            raise OptionError(
                "f_input_jacobian is for discrete maps; a continuous model's dF/du through the Runge-Kutta "
                "map is taken by central differences, so leave it out"
            )
        nh = ny if self.h_outputs is None else self.h_outputs
        if not isinstance(nh, int | np.integer) or isinstance(nh, bool) or nh < 1:
            raise DimensionError(f"h_outputs={self.h_outputs!r} must be an integer >= 1")
        nh = int(nh)
        if self.measured is None:
            if nh != ny:
                raise DimensionError(
                    f"h writes {nh} outputs but ny={ny}; say which are measured with measured=(indices)"
                )
            meas = tuple(range(ny))
        else:
            try:
                meas = tuple(int(i) for i in self.measured)
            except (TypeError, ValueError):
                raise DataError(f"measured={self.measured!r} must be a sequence of output indices") from None
            if len(meas) != ny:
                raise DimensionError(f"measured has {len(meas)} indices but ny={ny}")
            if len(set(meas)) != len(meas) or any(not 0 <= i < nh for i in meas):
                raise DataError(f"measured={list(meas)} must be distinct indices into h's {nh} outputs (0 .. {nh - 1})")
        lock((p, scale, Q, R, Qu, uscale))
        fns = [v for v in (self.f, self.h, self.f_jacobian, self.h_jacobian, self.f_input_jacobian) if v is not None]
        for k, v in (
            ("nx", nx),
            ("nu", int(self.nu)),
            ("ny", ny),
            ("dt", dt),
            ("params", p),
            ("state_scale", scale),
            ("Q", Q),
            ("R", R),
            ("nsub", int(self.nsub)),
            ("state_names", _names("state", self.state_names, nx, "x")),
            ("input_names", _names("input", self.input_names, nu, "u")),
            ("output_names", _names("output", self.output_names, ny, "y")),
            ("input_noise", Qu),
            ("input_scale", uscale),
            ("h_outputs", nh),
            ("measured", meas),
            ("compiled", all(is_jitted(v) for v in fns)),
        ):
            set_(self, k, v)

    def with_noise(self, *, Q: ArrayLike, R: ArrayLike, input_noise: ArrayLike | None = None) -> NonlinearModel:
        """A copy with other noise covariances (no input noise unless given), validated again."""
        return dataclasses.replace(self, Q=Q, R=R, input_noise=input_noise)

    @property
    def noisy_inputs(self) -> tuple[int, ...]:
        """Indices of the inputs with a non-zero input-noise variance."""
        if self.input_noise is None:
            return ()
        return tuple(int(i) for i in np.flatnonzero(np.diag(self.input_noise) > 0))


# ---------------------------------------------------------------------------------------------
# compiled one-sample map, Jacobians and the EKF loop
# ---------------------------------------------------------------------------------------------
@njit(void(_STEP, float64, int64, _V, _V, _V, _V, _M), cache=True)
def _rk4(g, dt, nsub, x, u, p, out, w):  # pragma: no cover - compiled
    """``out`` = ``nsub`` classical RK4 steps of ``dx/dt = g(x, u)`` over ``dt`` from ``x``.

    ``x += h/6 (k1 + 2 k2 + 2 k3 + k4)`` (Hairer, Norsett & Wanner 1993, Table 1.2); ``w`` is a
    work array of at least 5 rows of ``n`` (k1 .. k4 and the stage state). The operations are
    those of ``plants._integrate``'s interval, in the same order, so that a compiled plant's map
    here is its simulation to the last bit (estimators may not import that module: CONTRIBUTING's
    layers).
    """
    n = x.size
    h = dt / nsub
    k1, k2, k3, k4, xt = w[0], w[1], w[2], w[3], w[4]
    for i in range(n):
        out[i] = x[i]
    for _ in range(nsub):
        g(out, u, p, k1)
        for i in range(n):
            xt[i] = out[i] + 0.5 * h * k1[i]
        g(xt, u, p, k2)
        for i in range(n):
            xt[i] = out[i] + 0.5 * h * k2[i]
        g(xt, u, p, k3)
        for i in range(n):
            xt[i] = out[i] + h * k3[i]
        g(xt, u, p, k4)
        for i in range(n):
            out[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(void(_STEP, _JAC, boolean, boolean, float64, int64, _V, _V, _V, _V, _M, _M, _T), cache=True)
def _map(g, gj, want_jac, continuous, dt, nsub, x, u, p, out, J, wv, wm):  # pragma: no cover - compiled
    """``out = G(x, u)`` and, with ``want_jac``, ``J = dG/dx`` (exact, through ``gj``).

    ``G`` is ``g`` itself (discrete) or ``nsub`` RK4 steps of ``dx/dt = g`` over ``dt``
    (continuous, :func:`_rk4`), whose derivative is propagated stage by stage (chain rule): with
    ``Phi`` the derivative of the current state with respect to ``x``, a stage at ``xs = x_n + c h
    k`` has ``d k_s = g_x(xs) (Phi + c h d k)``, and ``Phi <- Phi + h/6 (dk1 + 2 dk2 + 2 dk3 +
    dk4)``. ``wv`` (6, n) and ``wm`` (7, n, n) are work arrays.
    """
    n = x.size
    if not continuous:
        g(x, u, p, out)
        if want_jac:
            gj(x, u, p, J)
        return
    if not want_jac:
        _rk4(g, dt, nsub, x, u, p, out, wv)
        return
    h = dt / nsub
    xc, xs, k1, k2, k3, k4 = wv[0], wv[1], wv[2], wv[3], wv[4], wv[5]
    Phi, Ps, D1, D2, D3, D4, Jg = wm[0], wm[1], wm[2], wm[3], wm[4], wm[5], wm[6]
    xc[:] = x
    for i in range(n):
        for j in range(n):
            Phi[i, j] = 1.0 if i == j else 0.0
    for _ in range(nsub):
        for s in range(4):
            ks = k1 if s == 0 else (k2 if s == 1 else (k3 if s == 2 else k4))
            Ds = D1 if s == 0 else (D2 if s == 1 else (D3 if s == 2 else D4))
            kp = k1 if s == 1 else (k2 if s == 2 else k3)
            Dp = D1 if s == 1 else (D2 if s == 2 else D3)
            c = 0.0 if s == 0 else (0.5 if s < 3 else 1.0)
            for i in range(n):
                xs[i] = xc[i] + c * h * kp[i] if s > 0 else xc[i]
            g(xs, u, p, ks)
            gj(xs, u, p, Jg)
            for i in range(n):
                for j in range(n):
                    Ps[i, j] = Phi[i, j] + c * h * Dp[i, j] if s > 0 else Phi[i, j]
            for i in range(n):
                for j in range(n):
                    t = 0.0
                    for m in range(n):
                        t += Jg[i, m] * Ps[m, j]
                    Ds[i, j] = t
        for i in range(n):
            xc[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        for i in range(n):
            for j in range(n):
                Phi[i, j] += h / 6.0 * (D1[i, j] + 2.0 * D2[i, j] + 2.0 * D3[i, j] + D4[i, j])
    out[:] = xc
    J[:, :] = Phi


@njit(void(_STEP, _JAC, boolean, float64, int64, _V, _V, _V, _V, int64, float64, _V, _V, _M, _M, _T), cache=True)
def _central(g, gj, continuous, dt, nsub, xa, ua, p, v, j, scale_j, op, om, J, wv, wm):  # pragma: no cover
    """Column ``j`` of ``J`` by a central difference of ``G(xa, ua)`` in ``v[j]``, where ``v`` is
    ``xa`` or ``ua`` itself (perturbed in place and restored); step ``FD_REL max(|v_j|, scale_j)``
    (module docstring). ``op, om`` are work vectors of ``G``'s size."""
    vj = v[j]
    step = FD_REL * max(abs(vj), scale_j)
    v[j] = vj + step
    hi = v[j]
    _map(g, gj, False, continuous, dt, nsub, xa, ua, p, op, J, wv, wm)
    v[j] = vj - step
    lo = v[j]
    _map(g, gj, False, continuous, dt, nsub, xa, ua, p, om, J, wv, wm)
    v[j] = vj
    for i in range(op.size):
        J[i, j] = (op[i] - om[i]) / (hi - lo)


@njit(void(_STEP, _JAC, boolean, float64, int64, _V, _V, _V, _V, _V, _M, _M, _T, _V, _V, _V), cache=True)
def _map_fd(g, gj, continuous, dt, nsub, x, u, p, scale, out, J, wv, wm, xq, op, om):  # pragma: no cover
    """``out = G(x, u)`` and ``J = dG/dx`` by central differences (module docstring); ``gj`` is not
    called (it is passed, not named, so that the compiled code can be cached)."""
    _map(g, gj, False, continuous, dt, nsub, x, u, p, out, J, wv, wm)
    xq[:] = x
    for j in range(x.size):
        _central(g, gj, continuous, dt, nsub, xq, u, p, xq, j, scale[j], op, om, J, wv, wm)


@njit(cache=True)
def _input_gain(g, gi, has_gi, continuous, dt, nsub, x, u, p, uscale, noisy, G, wv, wm, uq, op, om):  # pragma: no cover
    """``G = dF/du`` at ``(x, u)`` in the columns of the noisy inputs (zero elsewhere).

    From ``gi`` (a discrete map's input Jacobian) when given, else by central differences with
    steps ``FD_REL max(|u_j|, uscale_j)`` (module docstring, "Input noise"). ``uq`` is a work copy
    of ``u``, ``op, om`` work vectors of ``nx``.
    """
    G[:, :] = 0.0
    if has_gi:
        gi(x, u, p, G)
        return
    uq[:] = u
    for m in range(noisy.size):
        j = noisy[m]
        _central(g, gi, continuous, dt, nsub, x, uq, p, uq, j, uscale[j], op, om, G, wv, wm)


@njit(cache=True)
def _process_noise(Q, G, Qu, noisy, Qk):  # pragma: no cover - compiled
    """``Qk = Q + G Qu G^T`` over the noisy inputs (module docstring, "Input noise"), symmetric."""
    n = Q.shape[0]
    for i in range(n):
        for j in range(i, n):
            s = Q[i, j]
            for a in range(noisy.size):
                ja = noisy[a]
                ga = G[i, ja]
                if ga == 0.0:
                    continue
                for b in range(noisy.size):
                    jb = noisy[b]
                    s += ga * Qu[ja, jb] * G[j, jb]
            Qk[i, j] = s
            Qk[j, i] = s


@njit(cache=True)
def _measure(h, hj, has_hj, jac, dt, x, u, p, scale, meas, hf, Hf, hx, Hm, wv, wm, xq, op, om):  # pragma: no cover
    """The measured outputs ``hx = h(x, u)[meas]`` and, with ``jac``, their Jacobian ``Hm`` (from
    ``hj`` or by central differences); ``hf (nh,)``, ``Hf (nh, nx)``, ``op, om (nh,)`` are work."""
    if not jac or has_hj:
        _map(h, hj, jac, False, dt, 1, x, u, p, hf, Hf, wv, wm)
    else:
        _map_fd(h, hj, False, dt, 1, x, u, p, scale, hf, Hf, wv, wm, xq, op, om)
    for i in range(meas.size):
        hx[i] = hf[meas[i]]
        if jac:
            for j in range(x.size):
                Hm[i, j] = Hf[meas[i], j]


_I = int64[::1]


@njit(
    void(_STEP, _JAC, boolean, boolean, boolean, float64, int64, _V, _V, _V, _V, _V, _M),
    cache=True,
)
def _eval_map(g, gj, has_j, want_jac, continuous, dt, nsub, x, u, p, scale, out, J):  # pragma: no cover
    """``out = G(x, u)`` (and ``J = dG/dx``) for Python callers: one compiled call per point."""
    n = x.size
    wv = np.zeros((6, n))
    wm = np.zeros((7, n, n))
    if want_jac and not has_j:
        m = out.size
        _map_fd(g, gj, continuous, dt, nsub, x, u, p, scale, out, J, wv, wm, np.empty(n), np.empty(m), np.empty(m))
    else:
        _map(g, gj, want_jac, continuous, dt, nsub, x, u, p, out, J, wv, wm)


@njit(void(_STEP, _JAC, boolean, boolean, float64, int64, _V, _V, _V, _V, _I, _M), cache=True)
def _eval_input_gain(g, gi, has_gi, continuous, dt, nsub, x, u, p, uscale, noisy, G):  # pragma: no cover
    """:func:`_input_gain` for Python callers."""
    n = x.size
    _input_gain(
        g, gi, has_gi, continuous, dt, nsub, x, u, p, uscale, noisy, G,
        np.zeros((6, n)), np.zeros((7, n, n)), np.empty(u.size), np.empty(n), np.empty(n),
    )  # fmt: skip


# fmt: off
@njit(
    int64(
        _STEP, _STEP, _JAC, _JAC, _JAC,  # f, h, f_jacobian, h_jacobian, f_input_jacobian
        boolean, boolean, boolean, boolean, boolean,  # has_fj, has_hj, has_gi, continuous, store_F
        float64, int64, int64,  # dt, nsub, nh
        _V, _V, _V, _I, _I,  # p, state scale, input scale, noisy inputs, measured outputs
        _M, _M, _V, _M, _M, _M, _M,  # U, Z, x0, P0, Q, Qu, R
        _M, _T, _M, _T, _M, _T, _V, _V, _T,  # xp, Pp, xf, Pf, E, S, nis, logdet, F
    ),
    cache=True,
)
def _ekf_kernel(
    f, h, fj, hj, gi,
    has_fj, has_hj, has_gi, continuous, store_F,
    dt, nsub, nh,
    p, scale, uscale, noisy, meas,
    U, Z, x0, P0, Q, Qu, R,
    xp, Pp, xf, Pf, E, S, nis, logdet, Fs,
):  # pragma: no cover - compiled
    # fmt: on
    """EKF over a record; returns -1, or the sample where it failed (S indefinite, non-finite state).

    Per sample (filterpy's ExtendedKalmanFilter.update then predict): ``H = dh/dx`` at the
    prediction, ``e = z - h(x, u)`` (measured outputs), Joseph update; ``F = dG/dx`` at the
    estimate, ``x = G(xf, u)``, ``P = F Pf F^T + Q_k`` with ``Q_k = Q + G_u Qu G_u^T`` (module
    docstring, "Input noise"). With ``store_F`` every ``F`` is kept in ``Fs`` (the smoother's).
    """
    N, ny = Z.shape
    nx = x0.size
    nu = U.shape[1]
    x = x0.copy()
    P = P0.copy()
    e = np.empty(ny)
    hx = np.empty(ny)
    Hm = np.empty((ny, nx))
    hf = np.empty(nh)
    Hf = np.empty((nh, nx))
    Fm = np.empty((nx, nx))
    Gu = np.zeros((nx, nu))
    Qk = Q.copy()
    ws = _joseph_workspace(nx, ny)
    T = np.empty((nx, nx))
    xk = np.empty(nx)
    Pk = np.empty((nx, nx))
    xq = np.empty(nx)
    uq = np.empty(nu)
    opx, omx = np.empty(nx), np.empty(nx)
    opy, omy = np.empty(nh), np.empty(nh)
    wv = np.zeros((6, nx))
    wm = np.zeros((7, nx, nx))
    out = (xp, Pp, xf, Pf, E, S, nis, logdet)
    noise = noisy.size > 0
    for k in range(N):
        uk = U[k]
        _measure(h, hj, has_hj, True, dt, x, uk, p, scale, meas, hf, Hf, hx, Hm, wv, wm, xq, opy, omy)
        for i in range(ny):
            e[i] = Z[k, i] - hx[i]
        if not _update_step(k, x, P, e, Hm, R, xk, Pk, ws, out):
            return k
        if noise:
            _input_gain(f, gi, has_gi, continuous, dt, nsub, xk, uk, p, uscale, noisy, Gu, wv, wm, uq, opx, omx)
            _process_noise(Q, Gu, Qu, noisy, Qk)
        if has_fj:
            _map(f, fj, True, continuous, dt, nsub, xk, uk, p, x, Fm, wv, wm)
        else:
            _map_fd(f, fj, continuous, dt, nsub, xk, uk, p, scale, x, Fm, wv, wm, xq, opx, omx)
        if store_F:
            Fs[k] = Fm
        _propagate_cov(Fm, Pk, Qk, P, T)
        for i in range(nx):
            if not np.isfinite(x[i]):
                return k
    return -1


# ---------------------------------------------------------------------------------------------
# the same maps in Python (the filterpy backends; any Python function)
# ---------------------------------------------------------------------------------------------
def _py_map(
    model: NonlinearModel,
    which: Literal["f", "h"],
    x: Array,
    u: Array,
    want_jac: bool,
    p: Array | None = None,
):
    """Python mirror of :func:`_map`/:func:`_map_fd`: ``(G(x, u), dG/dx or None)``.

    For ``which="h"`` the result holds the measured outputs only (``model.measured``).
    ``p`` is a writable copy of the parameters (compiled functions with an explicit signature
    refuse read-only arrays); one is made when it is not given.
    """
    g = model.f if which == "f" else model.h
    gj = model.f_jacobian if which == "f" else model.h_jacobian
    continuous = which == "f" and model.time == "continuous"
    n_out = model.nx if which == "f" else model.h_outputs
    if p is None:
        p = _writable(model.params)

    def G(xv: Array, jac: bool) -> tuple[Array, Array | None]:
        out = np.empty(n_out)
        if not continuous:
            g(xv, u, p, out)
            if jac:
                J = np.empty((n_out, model.nx))
                gj(xv, u, p, J)  # type: ignore[misc]
                return out, J
            return out, None
        hstep = model.dt / model.nsub
        xc = np.array(xv, dtype=np.float64)
        Phi = np.eye(model.nx) if jac else None
        Jg = np.empty((model.nx, model.nx))
        for _ in range(model.nsub):
            ks, Ds = [], []
            for s, c in enumerate((0.0, 0.5, 0.5, 1.0)):
                xs = xc + c * hstep * ks[-1] if s else xc.copy()
                k = np.empty(model.nx)
                g(xs, u, p, k)
                ks.append(k)
                if jac:
                    gj(xs, u, p, Jg)  # type: ignore[misc]
                    Ds.append(Jg @ (Phi + c * hstep * Ds[-1] if s else Phi))
            xc = xc + hstep / 6.0 * (ks[0] + 2.0 * ks[1] + 2.0 * ks[2] + ks[3])
            if jac:
                Phi = Phi + hstep / 6.0 * (Ds[0] + 2.0 * Ds[1] + 2.0 * Ds[2] + Ds[3])
        return xc, Phi

    if not want_jac or gj is not None:
        y, J = G(np.ascontiguousarray(x, dtype=np.float64), want_jac)
    else:
        y, _ = G(np.ascontiguousarray(x, dtype=np.float64), False)
        J = np.empty((n_out, model.nx))
        xq = np.array(x, dtype=np.float64)
        for j in range(model.nx):
            step = FD_REL * max(abs(x[j]), model.state_scale[j])
            xq[j] = x[j] + step
            hi = xq[j]
            op, _ = G(xq.copy(), False)
            xq[j] = x[j] - step
            lo = xq[j]
            om, _ = G(xq.copy(), False)
            xq[j] = x[j]
            J[:, j] = (op - om) / (hi - lo)
    if which == "h" and model.measured != tuple(range(n_out)):
        idx = list(model.measured)
        return y[idx], None if J is None else J[idx]
    return y, J


def _py_input_gain(model: NonlinearModel, x: Array, u: Array, p: Array) -> Array:
    """Python mirror of :func:`_input_gain`: ``dF/du`` (nx, nu) in the noisy inputs' columns."""
    G = np.zeros((model.nx, model.nu))
    if model.f_input_jacobian is not None:
        model.f_input_jacobian(np.array(x, dtype=np.float64), np.array(u, dtype=np.float64), p, G)
        return G
    uq = np.array(u, dtype=np.float64)
    for j in model.noisy_inputs:
        step = FD_REL * max(abs(u[j]), model.input_scale[j])
        uq[j] = u[j] + step
        hi = uq[j]
        op = _py_map(model, "f", x, uq.copy(), False, p)[0]
        uq[j] = u[j] - step
        lo = uq[j]
        om = _py_map(model, "f", x, uq.copy(), False, p)[0]
        uq[j] = u[j]
        G[:, j] = (op - om) / (hi - lo)
    return G


class _Address(WrapperAddressProtocol):
    """A compiled function's address, looked up once, passed as a first-class function.

    Passing a numba dispatcher to a compiled function makes numba look up its address on every
    call (about 90 us here); this object answers from a cache (about 25 us per argument; bench).
    The function must have been compiled for ``sig`` (or be compilable for it).
    """

    def __init__(self, fn: Callable[..., None], sig: Signature) -> None:
        self.fn = fn  # keeps the compiled code alive
        self.sig = sig
        self.addr = _get_wrapper_address(fn, sig)

    def __wrapper_address__(self) -> int:
        return self.addr

    def signature(self) -> Signature:
        return self.sig


@njit(
    void(_STEP, boolean, float64, int64, _M, _V, _V, _M, _M),
    cache=True,
)
def _eval_points(g, continuous, dt, nsub, X, u, p, OUT, w):  # pragma: no cover - compiled
    """``OUT[i] = G(X[i], u)`` for every row (the UKF's sigma points) in one compiled call."""
    for i in range(X.shape[0]):
        if continuous:
            _rk4(g, dt, nsub, X[i], u, p, OUT[i], w)
        else:
            g(X[i], u, p, OUT[i])


class _Maps:
    """The model's maps for the Python loops (filterpy's filters and the smoothers).

    A compiled continuous model's one-sample map is evaluated by compiled calls (one per point
    with its Jacobian, one for all sigma points; :func:`_eval_map`, :func:`_eval_points`); discrete
    maps and outputs by calling the functions directly (:func:`_py_map`). Compiled functions with
    other signatures, and Python functions, run through :func:`_py_map` as well.
    """

    def __init__(self, model: NonlinearModel, x0: Array, u0: Array) -> None:
        self.model = model
        self.p = _writable(model.params)
        self.scale = _writable(model.state_scale)
        self.uscale = _writable(model.input_scale)
        self.noisy = np.array(model.noisy_inputs, dtype=np.int64)
        self.work = np.empty((6, model.nx))
        self.fast = model.compiled and model.time == "continuous"
        if self.fast:

            def address(fn: Callable[..., None], sig: Signature) -> Any:
                return fn if _get_wrapper_address is None else _Address(fn, sig)

            try:  # the compiled calls need the fixed signatures; fall back to Python otherwise
                none = address(_no_jacobian, JACOBIAN_SIG)
                self.fc = address(model.f, STEP_SIG)
                self.fj = address(model.f_jacobian, JACOBIAN_SIG) if model.f_jacobian is not None else none
                self.none = none
                self.f(x0, u0, True)
                self.points(x0[None, :], u0)
                if self.noisy.size:
                    self.input_gain(x0, u0)
            except (TypeError, NumbaError):
                self.fast = False

    def f(self, x: Array, u: Array, jac: bool) -> tuple[Array, Array | None]:
        """``F(x, u)`` and, with ``jac``, ``dF/dx``."""
        m = self.model
        if not self.fast:
            return _py_map(m, "f", x, u, jac, self.p)
        out = np.empty(m.nx)
        J = np.empty((m.nx, m.nx))
        _eval_map(
            self.fc, self.fj, m.f_jacobian is not None, jac, True, m.dt, m.nsub,
            _writable(x), _writable(u), self.p, self.scale, out, J,
        )  # fmt: skip
        return out, (J if jac else None)

    def points(self, X: Array, u: Array) -> Array:
        """``F`` of every row of ``X`` (2-D), shape of ``X``."""
        m = self.model
        if not self.fast:
            return np.array([_py_map(m, "f", x, u, False, self.p)[0] for x in X]).reshape(X.shape)
        out = np.empty(X.shape)
        _eval_points(self.fc, True, m.dt, m.nsub, _writable(X), _writable(u), self.p, out, self.work)
        return out

    def h(self, x: Array, u: Array, jac: bool) -> tuple[Array, Array | None]:
        """The measured outputs and, with ``jac``, their Jacobian."""
        return _py_map(self.model, "h", x, u, jac, self.p)

    def input_gain(self, x: Array, u: Array) -> Array:
        """``dF/du`` in the noisy inputs' columns."""
        m = self.model
        if not self.fast:
            return _py_input_gain(m, x, u, self.p)
        G = np.zeros((m.nx, m.nu))
        _eval_input_gain(
            self.fc, self.none, False, True, m.dt, m.nsub,
            _writable(x), _writable(u), self.p, self.uscale, self.noisy, G,
        )  # fmt: skip
        return G

    def process_noise(self, x: Array, u: Array) -> Array:
        """``Q_k = Q + G Qu G^T`` at the filtered estimate ``x`` and input ``u``."""
        m = self.model
        if not self.noisy.size:
            return np.array(m.Q)
        G = self.input_gain(x, u)
        Qk = m.Q + G @ m.input_noise @ G.T
        return 0.5 * (Qk + Qk.T)


def _probe(model: NonlinearModel, x0: Array, u0: Array) -> None:
    """Call every function once at the initial estimate: wrong output sizes or non-finite values
    become one-line errors here instead of failures deep in a filter."""
    p = _writable(model.params)
    for name, fn, shape in (
        ("f", model.f, (model.nx,)),
        ("h", model.h, (model.h_outputs,)),
        ("f_jacobian", model.f_jacobian, (model.nx, model.nx)),
        ("h_jacobian", model.h_jacobian, (model.h_outputs, model.nx)),
        ("f_input_jacobian", model.f_input_jacobian, (model.nx, model.nu)),
    ):
        if fn is None:
            continue
        out = np.full(shape, np.nan)
        try:
            res = fn(np.array(x0), np.array(u0), p, out)
        except (IndexError, ValueError, TypeError) as exc:
            raise DimensionError(
                f"{name}(x, u, p, out) failed at the initial estimate ({type(exc).__name__}: {exc}); it must "
                f"write an array of shape {shape} into out for x of shape ({model.nx},) and u of shape "
                f"({model.nu},)"
            ) from None
        if res is not None:
            raise DataError(f"{name} returned a value; it must write its result into out and return None")
        if not np.all(np.isfinite(out)):
            raise DataError(
                f"{name}(x0, u[0]) left non-finite entries in its output of shape {shape}; it must fill "
                "every entry with a finite value (check x0 and the model)"
            )


def _setup(
    data: Experiment,
    model: NonlinearModel,
    x0: ArrayLike,
    P0: ArrayLike,
    x_true: ArrayLike | None,
    match: str,
) -> tuple[Array, Array, Array, Array, Array | None]:
    if not isinstance(model, NonlinearModel):
        raise DataError(f"model is a {type(model).__name__}; pass an estimators.nonlinear.NonlinearModel")
    U, Z = _signals(data, model.input_names, model.output_names, model.dt, match)  # type: ignore[arg-type]
    xi = _vector("x0", x0, model.nx)
    Pi = _covariance("P0", P0, model.nx)
    xt = _check_truth(x_true, Z.shape[0], model.nx)
    _probe(model, xi, U[0] if U.shape[1] else np.zeros(0))
    return np.ascontiguousarray(U), np.ascontiguousarray(Z), xi, Pi, xt


def _failed(kind: str, k: int) -> SolverError:
    return SolverError(
        f"the {kind} failed at sample {k}: the innovation covariance lost positive definiteness or the state "
        "became non-finite; check the model, x0, P0, Q and R"
    )


def _smooth(res: FilterResult, C: Array) -> FilterResult:
    """The RTS pass of a nonlinear filter's result with the cross-covariances ``C[k] = cov(x_k,
    x_{k+1} | y_0..y_k)`` (module docstring, "Smoothing")."""
    N, nx = res.N, res.nx
    if N > 1:
        # G_k = C_k Pp_{k+1}^-1, i.e. G_k^T = Pp_{k+1}^-1 C_k^T (Pp symmetric)
        G = _gains(np.ascontiguousarray(np.transpose(C[:-1], (0, 2, 1))), np.ascontiguousarray(res.P_pred[1:]))
    else:
        G = np.zeros((1, nx, nx))
    xs = np.empty((N, nx))
    Ps = np.empty((N, nx, nx))
    _rts_kernel(
        G,
        np.ascontiguousarray(res.x_filt),
        np.ascontiguousarray(res.P_filt),
        np.ascontiguousarray(res.x_pred),
        np.ascontiguousarray(res.P_pred),
        xs,
        Ps,
    )
    lock((xs, Ps))
    return dataclasses.replace(res, x_smooth=xs, P_smooth=Ps)


def _ekf_filterpy(
    model: NonlinearModel, U: Array, Z: Array, x0: Array, P0: Array, Fs: Array | None
) -> _Run:
    """The EKF run by filterpy's ExtendedKalmanFilter (the reference implementation)."""
    from filterpy.kalman import ExtendedKalmanFilter

    class _EKF(ExtendedKalmanFilter):
        x_next: Array

        def predict_x(self, u: Array = 0) -> None:  # type: ignore[override]
            self.x = self.x_next

    N, ny = Z.shape
    nx = model.nx
    ekf = _EKF(dim_x=nx, dim_z=ny, dim_u=model.nu)
    ekf.x = x0.copy()
    ekf.P = P0.copy()
    ekf.Q = np.array(model.Q)
    ekf.R = np.array(model.R)
    run = _Run.empty(N, nx, ny)
    maps = _Maps(model, x0, U[0])
    for k in range(N):
        uk = U[k]
        x_prior, P_prior = ekf.x, ekf.P  # filterpy rebinds x and P, so these stay the prior
        hx, H = maps.h(ekf.x, uk, True)
        ekf.update(Z[k], HJacobian=lambda _x, H=H: H, Hx=lambda _x, hx=hx: hx)
        run.record(k, x_prior, P_prior, ekf.x, ekf.P, ekf.y, ekf.S)
        ekf.Q = maps.process_noise(ekf.x, uk)
        ekf.x_next, ekf.F = maps.f(ekf.x, uk, True)
        if Fs is not None:
            Fs[k] = ekf.F
        ekf.predict(uk)
        if not np.all(np.isfinite(ekf.x)):
            raise _failed("EKF", k)
    run.stack_stats()
    return run


def extended_kalman_filter(
    data: Experiment,
    model: NonlinearModel,
    *,
    x0: ArrayLike,
    P0: ArrayLike,
    backend: Literal["auto", "fast", "filterpy"] = "auto",
    smooth: bool = False,
    x_true: ArrayLike | None = None,
    match: Literal["names", "order"] = "names",
    level: float = 0.95,
) -> FilterResult:
    """Extended Kalman filter (Joseph-form update) over a record.

    Parameters
    ----------
    data : Experiment
        Inputs and outputs (channels matched to the model's by name, or by position).
    model : NonlinearModel
    x0 : array_like, shape (nx,)
        Initial estimate before ``y_0``.
    P0 : array_like, shape (nx, nx)
        Its covariance (positive semidefinite).
    backend : {"auto", "fast", "filterpy"}
        ``"fast"`` needs every function compiled with numba; ``"auto"`` picks it then, filterpy
        otherwise. Both compute the same recursion (to rounding).
    smooth : bool
        Also run the extended RTS smoother (module docstring, "Smoothing").
    x_true : array_like, shape (N, nx), optional
        True states: NEES and its test are added.
    match, level
        As in :func:`estimators.kalman.kalman_filter`.

    Returns
    -------
    FilterResult
        ``kind="ekf"``.

    Raises
    ------
    SolverError
        The innovation covariance lost definiteness or the state became non-finite.
    DataError
        ``x_true`` was given and the filtered covariance lost definiteness (the NEES is
        undefined; typically ``Q = 0``).

    Warns
    -----
    ConsistencyWarning
        NIS (or NEES) far outside its band.
    """
    if backend not in ("auto", "fast", "filterpy"):
        raise OptionError(f"unknown backend {backend!r}; use 'auto', 'fast' or 'filterpy'")
    if not isinstance(smooth, bool):
        raise OptionError(f"smooth={smooth!r} must be True or False")
    U, Z, xi, Pi, xt = _setup(data, model, x0, P0, x_true, match)
    if backend == "fast" and not model.compiled:
        raise OptionError(
            "backend='fast' needs f, h (and the Jacobians given) compiled with numba.njit; compile them or "
            "use backend='filterpy'"
        )
    use = "fast" if backend == "fast" or (backend == "auto" and model.compiled) else "filterpy"
    N, nx = Z.shape[0], model.nx
    Fs = np.empty((N, nx, nx)) if smooth else None
    if use == "filterpy":
        run = _ekf_filterpy(model, U, Z, xi, Pi, Fs)
    else:
        run = _Run.empty(N, nx, model.ny)
        c = _writable
        none = _no_jacobian
        fns = (
            model.f,
            model.h,
            model.f_jacobian if model.f_jacobian is not None else none,
            model.h_jacobian if model.h_jacobian is not None else none,
            model.f_input_jacobian if model.f_input_jacobian is not None else none,
        )
        flags = (
            model.f_jacobian is not None,
            model.h_jacobian is not None,
            model.f_input_jacobian is not None,
            model.time == "continuous",
            smooth,
        )
        Qu = np.zeros((model.nu, model.nu)) if model.input_noise is None else c(model.input_noise)
        try:
            status = _ekf_kernel(
                *fns, *flags, model.dt, model.nsub, model.h_outputs,
                c(model.params), c(model.state_scale), c(model.input_scale),
                np.array(model.noisy_inputs, dtype=np.int64), np.array(model.measured, dtype=np.int64),
                c(U), c(Z), xi, Pi, c(model.Q), Qu, c(model.R), *run.buffers(),
                Fs if Fs is not None else np.empty((1, nx, nx)),
            )  # fmt: skip
        except TypeError:
            # every other argument is an array made here: a type error is a user function's signature
            raise OptionError(
                "a compiled model function has a signature other than (float64[::1], float64[::1], "
                "float64[::1], float64[::1] or float64[:, ::1]) -> None; compile it without a signature or "
                "with estimators.nonlinear.STEP_SIG / JACOBIAN_SIG, or use backend='filterpy'"
            ) from None
        if status >= 0:
            raise _failed("EKF", status)
    res = _finish("ekf", use, run, model, data, xt, level)
    if not smooth:
        return res
    # C_k = cov(x_k, x_{k+1} | y_0..y_k) = P_f[k] F_k^T (Sarkka 2013, Algorithm 9.1)
    return _smooth(res, np.einsum("kij,klj->kil", run.Pf, Fs))


# ---------------------------------------------------------------------------------------------
# UKF
# ---------------------------------------------------------------------------------------------
#: eigenvalue floor of :func:`nearest_spd`, relative to the largest eigenvalue: far enough above
#: rounding (about n eps) that the repaired matrix factorises, far below any physical variance ratio
SPD_REL_FLOOR = 1e-12


def nearest_spd(P: ArrayLike, *, rel_floor: float = SPD_REL_FLOOR) -> Array:
    """The nearest symmetric positive definite matrix, by eigenvalue clipping.

    The symmetric part ``(P + P^T)/2`` with its eigenvalues raised to at least ``rel_floor`` times
    the largest eigenvalue magnitude (Higham, Linear Algebra Appl. 103, 1988: clipping at zero
    gives the nearest semidefinite matrix in the Frobenius norm; the floor makes it factorisable).

    Parameters
    ----------
    P : array_like, shape (n, n)
    rel_floor : float
        In (0, 1).

    Returns
    -------
    ndarray, shape (n, n)
        Symmetric and positive definite (its Cholesky factorisation succeeds).
    """
    M = np.asarray(P, dtype=np.float64)
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise DimensionError(f"P has shape {M.shape} but should be square (n, n)")
    if not np.all(np.isfinite(M)):
        raise DataError("P has non-finite entries; it cannot be repaired (the filter diverged)")
    if not 0.0 < rel_floor < 1.0:
        raise OptionError(f"rel_floor={rel_floor!r} must be in (0, 1)")
    M = 0.5 * (M + M.T)
    lam, V = np.linalg.eigh(M)
    top = float(np.max(np.abs(lam)))
    if top == 0.0:
        top = 1.0
    floor = rel_floor * top
    for _ in range(8):
        out = (V * np.maximum(lam, floor)) @ V.T
        out = 0.5 * (out + out.T)
        try:
            np.linalg.cholesky(out)
            return out
        except np.linalg.LinAlgError:
            floor *= 10.0
    raise SolverError("could not repair a covariance into a positive definite matrix; the filter diverged")


class _RepairingCholesky:
    """filterpy's matrix square root (upper Cholesky factor) that repairs instead of failing."""

    def __init__(self) -> None:
        self.count = 0

    def __call__(self, M: Array) -> Array:
        if not np.all(np.isfinite(M)):
            # a diverged covariance has nothing to repair: the filter loop reports the sample
            raise np.linalg.LinAlgError("non-finite covariance")
        try:
            return scipy.linalg.cholesky(M)
        except np.linalg.LinAlgError:
            self.count += 1
            return scipy.linalg.cholesky(nearest_spd(M))


def unscented_kalman_filter(
    data: Experiment,
    model: NonlinearModel,
    *,
    x0: ArrayLike,
    P0: ArrayLike,
    alpha: float = 1.0,
    beta: float = 2.0,
    kappa: float = 0.0,
    smooth: bool = False,
    x_true: ArrayLike | None = None,
    match: Literal["names", "order"] = "names",
    level: float = 0.95,
) -> FilterResult:
    """Unscented Kalman filter over a record (filterpy, Merwe scaled sigma points).

    Sigma points (van der Merwe, PhD thesis, OGI 2004, sec. 3.2.2; filterpy's
    MerweScaledSigmaPoints): ``lambda = alpha^2 (n + kappa) - n``, points ``x`` and ``x +- cols of
    sqrt((n + lambda) P)``. The default ``alpha = 1, beta = 2, kappa = 0`` gives ``lambda = 0``: the
    central point has mean weight 0 and covariance weight 2, and every covariance weight is
    non-negative, so the transformed covariances are positive semidefinite (a small alpha such as
    1e-3 makes the central weight about -1e6 and loses digits to cancellation).

    The covariance is symmetrised after every step. Where a Cholesky factorisation fails (a
    covariance that rounding made indefinite, or a singular ``P0``) the matrix is replaced by
    :func:`nearest_spd` and the filter goes on; the count and the samples are in
    ``spd_repairs``/``repair_steps`` of the result. With input noise the process noise of each
    sample is ``Q + G Qu G^T`` at the filtered mean (module docstring, "Input noise"). A compiled
    model's maps are evaluated by one compiled call per sigma point.

    Parameters are those of :func:`extended_kalman_filter` (no backend: filterpy runs it);
    ``smooth=True`` adds the unscented RTS smoother (module docstring, "Smoothing"). It raises
    as that function does (:class:`~sysid.errors.SolverError` where the state or a covariance
    becomes non-finite).
    """
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    for name, v in (("alpha", alpha), ("beta", beta), ("kappa", kappa)):
        if isinstance(v, bool) or not (isinstance(v, int | float | np.integer | np.floating) and math.isfinite(v)):
            raise OptionError(f"{name}={v!r} must be a finite number")
    if not alpha > 0:
        raise OptionError(f"alpha={alpha!r} must be > 0 (the spread of the sigma points)")
    if not isinstance(smooth, bool):
        raise OptionError(f"smooth={smooth!r} must be True or False")
    U, Z, xi, Pi, xt = _setup(data, model, x0, P0, x_true, match)
    nx, ny, N = model.nx, model.ny, Z.shape[0]
    if alpha**2 * (nx + kappa) <= 0:
        raise OptionError(f"alpha^2 (nx + kappa) = {alpha**2 * (nx + kappa):g} must be > 0; raise kappa")
    sqrt = _RepairingCholesky()
    points = MerweScaledSigmaPoints(
        nx, alpha=float(alpha), beta=float(beta), kappa=float(kappa), sqrt_method=sqrt
    )
    maps = _Maps(model, xi, U[0])

    class _UKF(UnscentedKalmanFilter):
        propagated: Array

        def compute_process_sigmas(self, dt, fx=None, **fx_args):  # type: ignore[override]
            # filterpy's loop over the sigma points, as one call; the images are kept (predict
            # replaces sigmas_f by the prior's sigma points afterwards)
            sigmas = self.points_fn.sigma_points(self.x, self.P)
            self.sigmas_f = maps.points(sigmas, fx_args["u"])
            self.propagated = self.sigmas_f.copy()

    def fx(x: Array, dt: float, u: Array) -> Array:
        return maps.f(x, u, False)[0]

    def hx(x: Array, u: Array) -> Array:
        return maps.h(x, u, False)[0]

    ukf = _UKF(dim_x=nx, dim_z=ny, dt=model.dt, hx=hx, fx=fx, points=points)
    ukf.x = xi.copy()
    ukf.P = Pi.copy()
    ukf.Q = np.array(model.Q)
    ukf.R = np.array(model.R)
    # the first update needs sigma points of the prior (filterpy makes them in predict)
    ukf.sigmas_f = points.sigma_points(ukf.x, ukf.P)
    run = _Run.empty(N, nx, ny)
    C = np.empty((N, nx, nx)) if smooth else None
    steps: list[int] = []
    seen = sqrt.count
    if seen:
        ukf.P = nearest_spd(ukf.P)
        steps.append(0)
    for k in range(N):
        uk = U[k]
        x_prior, P_prior = ukf.x, ukf.P  # filterpy rebinds x and P, so these stay the prior
        try:
            ukf.update(Z[k], u=uk)
        except np.linalg.LinAlgError:
            raise _failed("UKF", k) from None
        ukf.P = 0.5 * (ukf.P + ukf.P.T)
        run.record(k, x_prior, P_prior, ukf.x, ukf.P, ukf.y, ukf.S)
        x_post, P_post = ukf.x, ukf.P
        ukf.Q = maps.process_noise(x_post, uk)
        try:
            ukf.predict(u=uk)
        except np.linalg.LinAlgError:
            raise _failed("UKF", k) from None
        ukf.P = 0.5 * (ukf.P + ukf.P.T)
        if C is not None:
            # cross-covariance of x_k and x_{k+1}: the posterior's sigma points (redrawn: the same
            # deterministic points predict drew) against their images (Sarkka 2013, Algorithm 9.3)
            X = points.sigma_points(x_post, P_post)
            C[k] = (X - x_post).T @ (points.Wc[:, None] * (ukf.propagated - ukf.x))
        if sqrt.count > seen:
            # a factorisation failed in this step: keep the stored covariance consistent with the
            # repaired one the sigma points were drawn from
            ukf.P = nearest_spd(ukf.P)
            if not steps or steps[-1] != k:
                steps.append(k)
            seen = sqrt.count
        if not (np.all(np.isfinite(ukf.x)) and np.all(np.isfinite(ukf.P))):
            raise _failed("UKF", k)
    run.stack_stats()
    res = _finish(
        "ukf", "filterpy", run, model, data, xt, level, spd_repairs=sqrt.count, repair_steps=tuple(steps)
    )
    return res if C is None else _smooth(res, C)
