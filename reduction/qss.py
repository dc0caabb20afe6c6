"""Nonlinear singular perturbation: a reduced plant whose fast states sit on their quasi-steady-state manifold.

=================================  ==============================================================
:class:`QSSPlant`                  the reduced plant (a :class:`plants.base.Plant`)
:class:`RateCoordinate`            a fast coordinate proportional to a state's rate (flow mismatch)
=================================  ==============================================================

Split the state of a plant ``dx/dt = f(x, u)``, ``y = h(x, u)`` into kept *slow* states ``x_s``
(physical states, so the reduced plant keeps their names and meaning) and the remaining states
``z``, and choose as many *fast coordinates* ``q_f = phi(x)`` as there are states in ``z``. The
quasi-steady state (Kokotovic, Khalil, O'Reilly [1]_, sec. 1.2 and 7.1; PLANTS.md sec. 0) sets
the fast coordinates' rates to zero::

    0 = G(x_s, z, u) = d phi / dt = (d phi / dx)(x) f(x, u)                        (1)

which defines ``z = z*(x_s, u)`` (the slow manifold) and the reduced plant::

    dx_s/dt = f_s(x_s, z*(x_s, u), u),     y = h(x_s, z*(x_s, u), u).              (2)

Three kinds of fast coordinate give the rows of (1):

* a **state** ``x_k`` (``phi = x_k``): ``G = f_k(x, u)`` (the pump's pressure, the flapper);
* a **linear combination** ``phi = c . x`` (``coordinates={"eta": {"v": 1, "xv": -277}}``):
  ``G = c . f(x, u)``, the coordinates of :func:`reduction.residualize`;
* a **rate coordinate** ``phi = g f_k(x, u)`` (:class:`RateCoordinate`): the flow-mismatch
  velocity of a hydraulic actuator, ``eta = v - [gamma xv ssqrt(Ps - sgn(xv) pL) - beta pL] /
  alpha = -f_pL / alpha`` (PLANTS.md sec. 1, R2, and sec. 5). Its condition is the exact chain
  rule ``G = g (d f_k / dx) f``, evaluated as a directional derivative along ``f``. With ``pL``
  fast too, ``f_pL = 0`` is the velocity source ``alpha v = gamma xv sqrt(Ps - sgn(xv) pL) -
  beta pL``, and ``d eta / dt = 0`` is the load equation ``A pL = m dv/dt + b v + k x + Ff sgn(v)``
  with ``dv/dt = (1/alpha)(dq/dxv) dxv/dt`` from the chain rule: PLANTS.md's two fixed-point
  passes, solved here by Newton's method together with the other fast rows. A linear
  combination (the tangent of ``eta`` at the operating point) gives the same velocity source
  but PLANTS.md's approximate ``dv/dt = (Kq/alpha) dxv/dt`` with ``Kq`` frozen. The exact chain
  rule carries ``dq/dxv``, which the valve law's sign smoothing (``tanh(xv / 1 nm)``) changes by
  about 20 % across the spool's null: a plant whose spool crosses zero often (the quarter car
  with its valve centred) then integrates to first order only at those crossings (RK4 at the
  default step errs by about 2e-3 of the output range on the rig PRBS, against 3e-6 with the
  tangent coordinate; ``bench/bench_reduction_qss.py``).

At a steady state (``f = 0``) the Jacobian of (1) is ``(d phi / dx) [A B]``, so the tangent of
the reduced plant (2) at the operating point is the linear residualisation of the plant's
linearisation in the coordinates ``[x_s; d phi/dx (x0) x]``: :meth:`QSSPlant.linearize` equals
``reduction.residualize(plant.linearize(op), fast, coordinates=...)``.

Solving (1) at every evaluation
-------------------------------
Simplified (chord) Newton iterations on ``G(z) = 0`` with a stored Jacobian, stopped by the
estimate of Hairer and Wanner [3]_ (sec. IV.8, eqs. 8.10-8.12): with the contraction
``theta_k = |dz_k| / |dz_{k-1}|`` and ``eta_k = theta_k / (1 - theta_k)``, the iteration stops
when ``eta_k |dz_k| <= tol`` (norm: the largest update in units of the states' typical scales).
The start is predicted along the manifold's tangent from the last solution,
``z = z_ref + K (x_s - x_s,ref) + K_u (u - u_ref)`` with ``[K, K_u] = -G_z^-1 [G_s, G_u]``
(implicit function theorem), so that a step of the integrator usually costs one or two
evaluations of ``f``. The Jacobian is re-evaluated when the contraction is slower than
``theta = 0.2`` (or the iteration diverges): analytic (``plant.jacobians``) where the plant has
one, forward differences otherwise and always in the compiled path. The slow rates of the
accepted iterate are corrected to first order, ``f_s + (df_s/dz) dz``.

No root, or a repelling one. The boundary layer ``dq_f/dt = G`` at frozen ``x_s`` must be
asymptotically stable for the reduction to hold (Tikhonov's theorem, [2]_ thm. 11.1; [1]_ sec.
7.1): its Jacobian ``G_z (d phi / dz)^-1`` is checked whenever ``G_z`` is re-evaluated, and a
:class:`~sysid.errors.PlantError` names the state, input and eigenvalue when it is not Hurwitz
(the rotary vane's manifold inside ``|omega| < omega_crit``, where the Stribeck slope makes the
hydraulic mode unstable and the fold of ``M_F`` makes the root non-unique), when ``G_z`` is
singular, or when the iteration does not converge.

Simulation. A parent that gives its model as numba functions (:meth:`plants.base.Plant.compiled_model`:
every :class:`~plants.base.CompiledPlant`, and the VCC) is solved by the compiled solver
(:func:`_qss_run`: the Newton solve written out once, the parent's kernels called as first-class
functions). A parent integrated by compiled RK4 gives a reduced plant integrated the same way,
with a step scaled from the parent's by the ratio of the two models' fastest rates at the
operating point (the step that keeps ``|lambda h|`` where the parent had it). A parent integrated
by a scipy solver (the VCC's LSODA) keeps it, and the solver calls the compiled right-hand side
once per evaluation, its Newton memory kept between calls. A parent without numba functions runs
the same algorithm in Python (:class:`_PySolver`) under its own integrator.

References
----------
.. [1] P. Kokotovic, H. K. Khalil, J. O'Reilly, *Singular Perturbation Methods in Control:
   Analysis and Design*, SIAM, 1999 (sec. 1.2: the quasi-steady state; sec. 7.1: nonlinear
   systems, the reduced and boundary-layer models).
.. [2] H. K. Khalil, *Nonlinear Systems*, 3rd ed., Prentice Hall, 2002, sec. 11.1-11.2
   (Tikhonov's theorem: exponentially stable boundary layer).
.. [3] E. Hairer, G. Wanner, *Solving Ordinary Differential Equations II*, 2nd ed., Springer,
   1996, sec. IV.8 (simplified Newton iterations and their stopping criterion).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import control
import numpy as np
from numba import float64, int64, njit, typed, types, void
from numba.extending import register_jitable
from numpy.typing import ArrayLike, NDArray

from plants._integrate import FUNC_TYPE
from plants.base import Integrator, OperatingPoint, Plant, kernel_array
from reduction._linalg import is_hurwitz, scaled_inverse
from reduction.singular_perturbation import residualize
from sysid.errors import DimensionError, OptionError, PlantError
from sysid.models import statespace

__all__ = ["RateCoordinate", "QSSPlant"]

Array = NDArray[np.float64]
IArray = NDArray[np.int64]

#: directional-derivative step of a rate coordinate: ``x +/- eps f`` moves the state by 1e-6 of
#: its typical scale; central differences then err by ~1e-12 (truncation) and ~1e-10 (rounding)
_DELTA = 1e-6
#: forward-difference steps of the Newton Jacobian, in units of the states' and inputs' scales
_FD_REL = 1e-7
#: re-evaluate the Newton Jacobian when an iteration contracts the update by less than this (with
#: Broyden updates in between, 0.5 needs about a sixth of the Jacobians of 0.2 on the VCC's PRBS
#: record for the same number of residuals)
_THETA_REFRESH = 0.5
#: re-evaluate (and check) the Jacobian when the root has moved this many typical scales of the
#: states or inputs from where it was last evaluated
_RECHECK = 1.0
#: a Newton Jacobian (or coordinate map) with a larger condition number counts as singular
_MAX_COND = 1e14

_OK, _NO_CONVERGENCE, _SINGULAR, _REPELLING, _NONFINITE = 0, 1, 2, 3, 4


# ---------------------------------------------------------------------------------------------
# fast coordinates
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RateCoordinate:
    """A fast coordinate proportional to the rate of a state: ``phi(x, u) = gain * f_rate_of(x, u)``.

    The flow-mismatch velocity of a valve-controlled cylinder is the rate coordinate of the load
    pressure: ``eta = v - [gamma xv ssqrt(Ps - sgn(xv) pL) - beta pL] / alpha = -f_pL / alpha``
    (PLANTS.md sec. 1, R2), i.e. ``RateCoordinate("pL", -1 / alpha, replaces="v")``.

    Parameters
    ----------
    rate_of : str
        The state whose rate defines the coordinate.
    gain : float
        The factor ``g`` [coordinate unit per unit of ``d rate_of / dt``], finite and nonzero.
    replaces : str
        The state whose place the coordinate takes (``"v"``): not kept by the reduced plant.
    """

    rate_of: str
    gain: float
    replaces: str

    def __post_init__(self) -> None:
        if not isinstance(self.rate_of, str) or not isinstance(self.replaces, str):
            raise OptionError("RateCoordinate: rate_of and replaces must be state names (strings)")
        g = self.gain
        if isinstance(g, bool) or not isinstance(g, int | float) or not math.isfinite(g) or g == 0.0:
            raise OptionError(f"RateCoordinate gain={g!r} must be a finite nonzero number")
        object.__setattr__(self, "gain", float(g))


@dataclass(frozen=True)
class _Spec:
    """The residual (1) as arrays (shared by the Python and compiled solvers).

    ``S``, ``Z``: indices of the kept states and of the unknowns (model order); ``Cf`` (nf, nx):
    the linear rows (``e_k`` for a fast state, ``c`` for a combination, 0 for a rate
    coordinate); ``rk``, ``rg`` (nf,): the state whose rate a row differentiates and its gain
    (``-1`` and 0 for the other rows); ``xscale``, ``uscale``: typical scales.
    """

    S: IArray
    Z: IArray
    Cf: Array
    rk: IArray
    rg: Array
    xscale: Array
    uscale: Array

    def arrays(self) -> tuple[IArray, IArray, Array, IArray, Array, Array, Array]:
        return self.S, self.Z, self.Cf, self.rk, self.rg, self.xscale, self.uscale

    @functools.cached_property
    def has_rate(self) -> bool:
        """Whether any row is a rate coordinate (asked at every residual: computed once)."""
        return bool(np.any(self.rk >= 0))


# ---------------------------------------------------------------------------------------------
# compiled solver (numba): the parent's kernel f(x, u, p, dxdt) as a first-class function
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _workspace(nx, ns, nf, nu):  # pragma: no cover - compiled
    """Scratch arrays: x, f(x), f(x + eps f), f(x - eps f), x + eps f, G, dz, z, f0, u, Jacobians, predictor."""
    return (
        np.zeros(nx),
        np.zeros(nx),
        np.zeros(nx),
        np.zeros(nx),
        np.zeros(nx),
        np.zeros(nf),
        np.zeros(nf),
        np.zeros(nf),
        np.zeros(nx),
        np.zeros(nu),
        np.zeros((nx, nx + nu)),
        np.zeros((nf, nx + nu)),
        np.zeros(nf),
    )


@register_jitable
def _state_sizes(ns, nf, nu):
    """Sizes of the pieces of the flat Newton state, in the order of :func:`_newton_views`."""
    return (nf, ns, nu, nf * nf, nf * ns, nf * nu, ns * nf, 5, nf, ns, nu)


def _newton_buffer(ns: int, nf: int, nu: int) -> Array:
    """A fresh Newton state (flat, for :func:`_newton_views`): nothing evaluated yet."""
    sizes = _state_sizes(ns, nf, nu)
    buf = np.zeros(sum(sizes))
    a = sum(sizes[:7])  # the counters (eighth piece)
    buf[a : a + 5] = (1.0, 0.0, 0.0, -1.0, 0.0)
    return buf


@njit(cache=True)
def _newton_views(buf, ns, nf, nu):  # pragma: no cover - compiled
    """The solver's memory, as views of the flat ``buf`` (so that it persists between calls): predictor
    anchor (z, x_s, u), G_z^-1, K, K_u, df_s/dz, [eta_old, Jacobian evaluations, residual evaluations,
    -1 if the boundary layer was attracting where the Jacobian was last evaluated else +1, 1 once the
    predictor is anchored at a root], and the point (z, x_s, u) where the Jacobian was last evaluated."""
    sizes = _state_sizes(ns, nf, nu)
    v = []
    a = 0
    for n in sizes:
        v.append(buf[a : a + n])
        a += n
    return (
        v[0],
        v[1],
        v[2],
        v[3].reshape((nf, nf)),
        v[4].reshape((nf, ns)),
        v[5].reshape((nf, nu)),
        v[6].reshape((ns, nf)),
        v[7],
        v[8],
        v[9],
        v[10],
    )


@njit(cache=True)
def _residual(f, S, Z, Cf, rk, rg, xscale, x, u, p, ws, G):  # pragma: no cover - compiled
    """``fx = f(x, u)`` into ``ws[1]`` and the QSS residual (1) into ``G``; False if non-finite."""
    fx, fp, fm, xp = ws[1], ws[2], ws[3], ws[4]
    nx = x.size
    nf = G.size
    f(x, u, p, fx)
    for i in range(nf):
        s = 0.0
        for j in range(nx):
            s += Cf[i, j] * fx[j]
        G[i] = s
    rate = False
    for i in range(nf):
        if rk[i] >= 0:
            rate = True
    if rate:
        # G_i += g_i (d f_k / dx) f: central difference along f, x +/- eps f moving the state by
        # _DELTA of its scale (module docstring, rate coordinates)
        m = 0.0
        for j in range(nx):
            m = max(m, abs(fx[j]) / xscale[j])
        if m > 0.0:
            eps = _DELTA / m
            for j in range(nx):
                xp[j] = x[j] + eps * fx[j]
            f(xp, u, p, fp)
            for j in range(nx):
                xp[j] = x[j] - eps * fx[j]
            f(xp, u, p, fm)
            for i in range(nf):
                k = rk[i]
                if k >= 0:
                    G[i] += rg[i] * (fp[k] - fm[k]) / (2.0 * eps)
    for i in range(nf):
        if not np.isfinite(G[i]):
            return False
    for j in range(nx):
        if not np.isfinite(fx[j]):
            return False
    return True


@njit(cache=True)
def _assemble(S, Z, xs, z, x):  # pragma: no cover - compiled
    for a in range(S.size):
        x[S[a]] = xs[a]
    for i in range(Z.size):
        x[Z[i]] = z[i]


@njit(cache=True)
def _correction(Ginv, G, Z, xscale, d):  # pragma: no cover - compiled
    """``d = -G_z^-1 G``; returns its size ``max |d_i| / scale_i``."""
    nf = G.size
    r = 0.0
    for i in range(nf):
        s = 0.0
        for m in range(nf):
            s -= Ginv[i, m] * G[m]
        d[i] = s
        r = max(r, abs(s) / xscale[Z[i]])
    return r


def _inverse(M: Array, sp: _Spec) -> Array | None:
    """``M^-1`` (nf, nf) when ``M`` is well conditioned with its columns in units of the unknowns'
    scales and its rows normalised (units, pressures in Pa beside positions in m, would otherwise
    decide it): 1-norm condition number below :data:`_MAX_COND`; else ``None``
    (:func:`reduction._linalg.scaled_inverse`)."""
    out = np.empty(M.shape)
    cond = scaled_inverse(np.ascontiguousarray(M, dtype=float), np.ascontiguousarray(sp.xscale[sp.Z]), out)
    return out if cond < _MAX_COND else None


@njit(cache=True)
def _refresh(f, S, Z, Cf, rk, rg, xscale, uscale, xs, z, u, p, st, ws, check):  # pragma: no cover - compiled
    """Re-evaluate the Newton Jacobian and the manifold tangent at ``(x_s, z, u)`` (forward differences).

    Updates ``st``: ``G_z^-1``, ``K = -G_z^-1 G_s``, ``K_u = -G_z^-1 G_u``, ``df_s/dz``; leaves
    the residual and ``f`` at the point in ``ws[6]`` and ``ws[8]``. ``check``: also test that the
    boundary layer ``G_z (d phi/dz)^-1`` is Hurwitz ([2] thm. 11.1). Returns a status code.
    """
    x, fx, up, G, G0, f0 = ws[0], ws[1], ws[9], ws[5], ws[6], ws[8]
    Jf, JG = ws[10], ws[11]
    Ginv, K, Ku, Asz = st[3], st[4], st[5], st[6]
    ns, nf, nu, nx = S.size, Z.size, u.size, x.size
    _assemble(S, Z, xs, z, x)
    if not _residual(f, S, Z, Cf, rk, rg, xscale, x, u, p, ws, G0):
        return _NONFINITE
    for j in range(nx):
        f0[j] = fx[j]
    for c in range(nx + nu):  # columns d/dx_j, then d/du_j, of f and G
        if c < nx:
            h = _FD_REL * xscale[c]
            keep = x[c]
            x[c] = keep + h
            ok = _residual(f, S, Z, Cf, rk, rg, xscale, x, u, p, ws, G)
            x[c] = keep
        else:
            for b in range(nu):
                up[b] = u[b]
            h = _FD_REL * uscale[c - nx]
            up[c - nx] += h
            ok = _residual(f, S, Z, Cf, rk, rg, xscale, x, up, p, ws, G)
        if not ok:
            return _NONFINITE
        for i in range(nx):
            Jf[i, c] = (fx[i] - f0[i]) / h
        for i in range(nf):
            JG[i, c] = (G[i] - G0[i]) / h
    for j in range(nx):
        fx[j] = f0[j]
    Gz = np.empty((nf, nf))
    Phiz = np.empty((nf, nf))
    for i in range(nf):
        for jj in range(nf):
            Gz[i, jj] = JG[i, Z[jj]]
            # d phi / dz: the coordinate rows (a rate coordinate: g d f_k / dz)
            Phiz[i, jj] = rg[i] * Jf[rk[i], Z[jj]] if rk[i] >= 0 else Cf[i, Z[jj]]
    cs = np.empty(nf)
    for i in range(nf):
        cs[i] = xscale[Z[i]]
    Gi = np.empty((nf, nf))
    Pi = np.empty((nf, nf))
    if not (scaled_inverse(Gz, cs, Gi) < _MAX_COND) or not (scaled_inverse(Phiz, cs, Pi) < _MAX_COND):
        return _SINGULAR
    # the boundary layer's Jacobian G_z (d phi/dz)^-1 is similar to (d phi/dz)^-1 G_z, here in
    # units of the unknowns' scales
    Nz = np.empty((nf, nf))
    for i in range(nf):
        for jj in range(nf):
            v = 0.0
            for m in range(nf):
                v += Pi[i, m] * Gz[m, jj]
            Nz[i, jj] = v * cs[jj] / cs[i]
    st[7][3] = -1.0 if is_hurwitz(Nz) else 1.0
    if check and st[7][3] >= 0.0:
        return _REPELLING
    for i in range(nf):
        for jj in range(nf):
            Ginv[i, jj] = Gi[i, jj]
        for a in range(ns):
            s = 0.0
            for m in range(nf):
                s -= Gi[i, m] * JG[m, S[a]]
            K[i, a] = s
        for b in range(nu):
            s = 0.0
            for m in range(nf):
                s -= Gi[i, m] * JG[m, nx + b]
            Ku[i, b] = s
    for a in range(ns):
        for jj in range(nf):
            Asz[a, jj] = Jf[S[a], Z[jj]]
    st[7][1] += 1.0
    for i in range(nf):
        st[8][i] = z[i]
    for a in range(ns):
        st[9][a] = xs[a]
    for b in range(nu):
        st[10][b] = u[b]
    return _OK


@njit(cache=True)
def _damped(f, S, Z, Cf, rk, rg, xscale, uscale, xs, z, u, p, st, ws, tol, max_iter):  # pragma: no cover
    """Damped Newton on (1) from ``z`` (in place), a fresh Jacobian at every iterate.

    The step ``lambda`` is halved until the simplified correction at ``z + lambda dz`` passes
    Deuflhard's natural monotonicity test ``|dz_bar| <= (1 - lambda/4) |dz|`` (P. Deuflhard,
    *Newton Methods for Nonlinear Problems*, Springer, 2004, sec. 3.3, NLEQ-ERR). The fallback
    when the chord iteration fails (a large jump of the input, a start far from the manifold).
    """
    x, G = ws[0], ws[5]
    nf = z.size
    d = np.empty(nf)
    dbar = np.empty(nf)
    zt = np.empty(nf)
    for _ in range(max_iter):
        status = _refresh(f, S, Z, Cf, rk, rg, xscale, uscale, xs, z, u, p, st, ws, False)
        if status != _OK:
            return status
        nd = _correction(st[3], ws[6], Z, xscale, d)
        if nd <= tol:
            for i in range(nf):
                z[i] += d[i]
            return _OK
        lam = 1.0
        while True:
            for i in range(nf):
                zt[i] = z[i] + lam * d[i]
            _assemble(S, Z, xs, zt, x)
            if _residual(f, S, Z, Cf, rk, rg, xscale, x, u, p, ws, G):
                if _correction(st[3], G, Z, xscale, dbar) <= (1.0 - 0.25 * lam) * nd:
                    break
            lam *= 0.5
            if lam < 1e-8:
                return _NO_CONVERGENCE
        for i in range(nf):
            z[i] = zt[i]
    return _NO_CONVERGENCE


@njit(cache=True)
def _start(f, S, Z, Cf, rk, rg, xscale, uscale, xs, z0, u, p, st, ws):  # pragma: no cover - compiled
    """Anchor the predictor at ``(x_s, z0, u)`` and evaluate the Newton Jacobian there."""
    zr, xsr, ur = st[0], st[1], st[2]
    for i in range(z0.size):
        zr[i] = z0[i]
    for a in range(xs.size):
        xsr[a] = xs[a]
    for b in range(u.size):
        ur[b] = u[b]
    st[7][0] = 1.0
    return _refresh(f, S, Z, Cf, rk, rg, xscale, uscale, xs, z0, u, p, st, ws, True)


@njit(cache=True)
def _fallback(f, S, Z, Cf, rk, rg, xscale, uscale, xs, zp, u, p, st, ws, tol, max_iter):  # pragma: no cover
    """After a failed chord iteration: damped Newton from the predictor ``zp``, then from the anchor
    ``z_ref``, then by continuation from the anchor ``(x_s,ref, u_ref)`` to ``(x_s, u)`` in 2, 4, ...
    32 equal steps (each a damped solve from the previous root); a checked Jacobian at the root.
    The root is left in ``ws[7]``, ``f`` there in ``ws[1]``; returns a status code."""
    z = ws[7]
    zr, xsr, ur = st[0], st[1], st[2]
    for i in range(z.size):
        z[i] = zp[i]
    status = _damped(f, S, Z, Cf, rk, rg, xscale, uscale, xs, z, u, p, st, ws, tol, max_iter)
    if status != _OK:
        for i in range(z.size):
            z[i] = zr[i]
        status = _damped(f, S, Z, Cf, rk, rg, xscale, uscale, xs, z, u, p, st, ws, tol, max_iter)
    n = 2
    xj = xs.copy()
    uj = u.copy()
    while status != _OK and status != _REPELLING and n <= 32:
        for i in range(z.size):
            z[i] = zr[i]
        for j in range(1, n + 1):
            t = j / n
            for a in range(xs.size):
                xj[a] = xsr[a] + t * (xs[a] - xsr[a])
            for b in range(u.size):
                uj[b] = ur[b] + t * (u[b] - ur[b])
            status = _damped(f, S, Z, Cf, rk, rg, xscale, uscale, xj, z, uj, p, st, ws, tol, max_iter)
            if status != _OK:
                break
        n *= 2
    if status != _OK:
        return status
    st[7][0] = 1.0
    return _refresh(f, S, Z, Cf, rk, rg, xscale, uscale, xs, z, u, p, st, ws, True)


_SPEC_SIG = (int64[::1], int64[::1], float64[:, ::1], int64[::1], float64[::1], float64[::1], float64[::1])
#: the parent's kernels ``[f, h]`` reach the compiled solver in a typed list: numba unboxes a
#: first-class function argument in about 30 us, a typed list in under 1 us (measured), and a scipy
#: integrator calls the solver once per right-hand side
_KERNELS_TYPE = types.ListType(FUNC_TYPE)
_ENTRY_SIG = void(
    _KERNELS_TYPE,
    float64[:, ::1],
    float64[:, ::1],
    float64[::1],
    float64[::1],
    *_SPEC_SIG,
    float64,
    int64,
    int64,
    float64,
    int64,
    float64[:, ::1],
    float64[:, ::1],
    int64[::1],
    float64[::1],
)


def _qss_run(
    kernels, Xin, U, p, z0, S, Z, Cf, rk, rg, xscale, uscale, tol, max_iter, mode, dt, nsub, Xs, Y, info, buf
):  # pragma: no cover - compiled by _compiled_run
    """The compiled reduced plant: integrate it (``mode = 0``), walk a trajectory (``mode = 1``) or
    evaluate its right-hand side (``mode = 2``), on the parent's ``kernels = [f, h]``.

    ``mode = 0``: classical RK4 (Hairer, Norsett & Wanner, *Solving ODE I*, Table 1.2, as in
    :mod:`plants._integrate`) of (2) from ``Xin[0]`` under the zero-order-hold input ``U`` (N,
    nu), ``nsub`` steps per interval ``dt``; ``Xs`` (N + 1, ns) gets the slow states at the
    sample times. ``mode = 1``: along ``Xin`` (N, ns), ``Xs`` (N, nx) gets the full states on the
    manifold and ``Y`` (N, ny) the outputs ``hout``. ``mode = 2``: one evaluation of (2) at
    ``Xin[0]``, ``U[0]`` (a scipy integrator's right-hand side): ``Xs[0]`` (nx) gets the full state on
    the manifold, ``Y[0]`` (ns) the slow rates. ``buf`` is the solver's memory
    (:func:`_newton_buffer`), kept between calls; when it is fresh, the predictor is anchored at
    ``z0`` with a new Jacobian. ``info`` = [status, sample index reached, Jacobian evaluations,
    residual evaluations] (the evaluations counted since ``buf`` was fresh).

    Every solve of (1) is the chord Newton of the module docstring: from the tangent predictor
    ``z = z_ref + K (x_s - x_s,ref) + K_u (u - u_ref)``, stopped when ``eta_k |dz_k| <= tol``
    ([3] sec. IV.8, eqs. 8.10-8.12), a new Jacobian when the contraction ``theta_k`` exceeds
    :data:`_THETA_REFRESH` (at most twice per solve), :func:`_fallback` when it fails. It is
    written out once, here, rather than called: numba charges about 50 ns each time the
    first-class kernel ``f`` is passed down a call, as much as the kernel itself.
    """
    f = kernels[0]
    hout = kernels[1]
    N = U.shape[0]
    ns, nf, nu, nx = S.size, Z.size, U.shape[1], Cf.shape[1]
    ws = _workspace(nx, ns, nf, nu)
    st = _newton_views(buf, ns, nf, nu)
    zr, xsr, ur, Ginv, K, Ku, Asz, mem = st[0], st[1], st[2], st[3], st[4], st[5], st[6], st[7]
    zJ, xJ, uJ = st[8], st[9], st[10]
    x, fx, fp, fm, xp, G, d, z, zp = ws[0], ws[1], ws[2], ws[3], ws[4], ws[5], ws[6], ws[7], ws[12]
    G0, f0 = ws[6], ws[8]
    y = np.empty(Y.shape[1])
    Gp, Hy, sH = np.empty(nf), np.empty(nf), np.empty(nf)
    kst = np.zeros((4, ns))
    xs = Xin[0].copy()
    xt = xs.copy()
    dxs = np.empty(ns)
    c = (0.0, 0.5, 0.5, 1.0)
    h = dt / nsub
    rate = False
    for i in range(nf):
        if rk[i] >= 0:
            rate = True
    status = _OK
    if mem[4] == 0.0:
        status = _start(f, S, Z, Cf, rk, rg, xscale, uscale, xs, z0, U[0], p, st, ws)
        if status == _OK:
            mem[4] = 1.0
    k = 0
    sub = 0
    stage = 0
    if mode == 0:
        Xs[0] = xs
    while status == _OK and k < N:
        # -- the point to solve at
        u = U[k]
        if mode >= 1:
            for a in range(ns):
                xt[a] = Xin[k, a]
        elif stage > 0:
            for a in range(ns):
                xt[a] = xs[a] + c[stage] * h * kst[stage - 1, a]
        else:
            for a in range(ns):
                xt[a] = xs[a]
        # -- solve (1) at (xt, u): chord Newton from the tangent predictor
        for i in range(nf):
            v = zr[i]
            for a in range(ns):
                v += K[i, a] * (xt[a] - xsr[a])
            for b in range(nu):
                v += Ku[i, b] * (u[b] - ur[b])
            z[i] = v
            zp[i] = v
        for a in range(ns):
            x[S[a]] = xt[a]
        eta = max(mem[0], 1e-16) ** 0.8  # eta_0 from the previous solve
        r_prev = 0.0
        refreshed = 0
        status = _NO_CONVERGENCE
        for it in range(max_iter):
            # the residual G = Cf f + g (d f_k/dx) f (as _residual)
            mem[2] += 1.0
            for i in range(nf):
                x[Z[i]] = z[i]
            f(x, u, p, fx)
            for i in range(nf):
                v = 0.0
                for j in range(nx):
                    v += Cf[i, j] * fx[j]
                G[i] = v
            if rate:
                m = 0.0
                for j in range(nx):
                    m = max(m, abs(fx[j]) / xscale[j])
                if m > 0.0:
                    e = _DELTA / m
                    for j in range(nx):
                        xp[j] = x[j] + e * fx[j]
                    f(xp, u, p, fp)
                    for j in range(nx):
                        xp[j] = x[j] - e * fx[j]
                    f(xp, u, p, fm)
                    for i in range(nf):
                        if rk[i] >= 0:
                            G[i] += rg[i] * (fp[rk[i]] - fm[rk[i]]) / (2.0 * e)
            finite = True
            for i in range(nf):
                finite = finite and np.isfinite(G[i])
            for j in range(nx):
                finite = finite and np.isfinite(fx[j])
            if not finite:
                status = _NONFINITE
                break
            if it > 0:
                # Broyden's update of G_z^-1 with the secant pair (dz, dG) of the last step: H += (dz -
                # H dG) dz^T H / (dz^T H dG) (C. G. Broyden, Math. Comp. 19, 1965, pp. 577-593, "method 1")
                for i in range(nf):
                    Gp[i] = G[i] - Gp[i]
                den = 0.0
                for i in range(nf):
                    v = 0.0
                    for m2 in range(nf):
                        v += Ginv[i, m2] * Gp[m2]
                    Hy[i] = d[i] - v
                    den += d[i] * v
                if den != 0.0 and np.isfinite(den):
                    for m2 in range(nf):
                        v = 0.0
                        for i in range(nf):
                            v += d[i] * Ginv[i, m2]
                        sH[m2] = v
                    for i in range(nf):
                        for m2 in range(nf):
                            Ginv[i, m2] += Hy[i] * sH[m2] / den
            for i in range(nf):
                Gp[i] = G[i]
            # the correction dz = -G_z^-1 G, its size, the contraction
            r = _correction(Ginv, G, Z, xscale, d)
            if r_prev > 0.0 and r > 0.0:
                theta = r / r_prev
                if theta > _THETA_REFRESH and refreshed < 2:
                    # slow contraction: a new Jacobian here (the refresh leaves G and f at z in ws[6], ws[8])
                    status = _refresh(f, S, Z, Cf, rk, rg, xscale, uscale, xt, z, u, p, st, ws, False)
                    if status != _OK:
                        break
                    refreshed += 1
                    for i in range(nf):
                        G[i] = G0[i]
                    for j in range(nx):
                        fx[j] = f0[j]
                    r = _correction(Ginv, G, Z, xscale, d)
                    eta = 1.0  # the contraction is unknown again
                else:
                    eta = theta / (1.0 - theta) if theta < 1.0 else np.inf
            for i in range(nf):
                z[i] += d[i]
            if r == 0.0 or eta * r <= tol:
                mem[0] = eta if np.isfinite(eta) else 1.0
                for a in range(ns):
                    v = fx[S[a]]
                    for m2 in range(nf):
                        v += Asz[a, m2] * d[m2]  # first-order correction of f_s to the updated z
                    dxs[a] = v
                status = _OK
                break
            r_prev = r
        if status == _OK:
            # the boundary layer is checked with every Jacobian, so a new one (checked, at the root)
            # when the root has moved a typical scale from where the last was evaluated, or when that
            # one, evaluated at an iterate, was not attracting
            dist = 0.0
            for i in range(nf):
                dist = max(dist, abs(z[i] - zJ[i]) / xscale[Z[i]])
            for a in range(ns):
                dist = max(dist, abs(xt[a] - xJ[a]) / xscale[S[a]])
            for b in range(nu):
                dist = max(dist, abs(u[b] - uJ[b]) / uscale[b])
            if dist > _RECHECK or (refreshed > 0 and mem[3] >= 0.0):
                status = _refresh(f, S, Z, Cf, rk, rg, xscale, uscale, xt, z, u, p, st, ws, True)
        elif status != _OK and status != _REPELLING:
            status = _fallback(f, S, Z, Cf, rk, rg, xscale, uscale, xt, zp, u, p, st, ws, tol, max_iter)
            for a in range(ns):
                dxs[a] = fx[S[a]]
        if status != _OK:
            break
        for i in range(nf):
            zr[i] = z[i]
            x[Z[i]] = z[i]
        for a in range(ns):
            xsr[a] = xt[a]
            x[S[a]] = xt[a]
        for b in range(nu):
            ur[b] = u[b]
        # -- what the solution is for
        if mode == 1:
            for j in range(nx):
                Xs[k, j] = x[j]
            hout(x, u, p, y)
            for j in range(y.size):
                Y[k, j] = y[j]
            k += 1
        elif mode == 2:
            for j in range(nx):
                Xs[0, j] = x[j]
            for a in range(ns):
                Y[0, a] = dxs[a]
            k += 1
        else:
            for a in range(ns):
                kst[stage, a] = dxs[a]
            stage += 1
            if stage == 4:
                for a in range(ns):
                    xs[a] += h / 6.0 * (kst[0, a] + 2.0 * kst[1, a] + 2.0 * kst[2, a] + kst[3, a])
                stage = 0
                sub += 1
                if sub == nsub:
                    sub = 0
                    k += 1
                    for a in range(ns):
                        Xs[k, a] = xs[a]
    info[0] = status
    info[1] = k
    info[2] = int(mem[1])
    info[3] = int(mem[2])


def _kernel_pair(f, h):  # pragma: no cover - compiled by _kernel_list
    out = typed.List.empty_list(FUNC_TYPE)
    out.append(f)
    out.append(h)
    return out


@functools.cache
def _kernel_list(f: Any, h: Any) -> Any:
    """``[f, h]`` as the typed list of :data:`_KERNELS_TYPE`, made once per pair of kernels by the
    compiled (and disk-cached) :func:`_kernel_pair`: the typed list's methods for this item type,
    compiled when called from Python, would cost 1.3 s in every process."""
    return _pair_builder()(f, h)


@functools.cache
def _pair_builder() -> Any:
    """:func:`_kernel_pair` compiled on first use (as :func:`_compiled_run`)."""
    return njit(_KERNELS_TYPE(FUNC_TYPE, FUNC_TYPE), cache=True)(_kernel_pair)


@functools.cache
def _compiled_run() -> Any:
    """:func:`_qss_run` compiled for :data:`_ENTRY_SIG` on first use, not at import.

    The explicit signature gives one machine-code version for every parent (its kernels are
    first-class functions in a typed list); compiled eagerly, it cost every process that imports
    :mod:`reduction` about 15 s on a cold numba cache, though only the compiled QSS path needs it.
    """
    return njit(_ENTRY_SIG, cache=True)(_qss_run)


# ---------------------------------------------------------------------------------------------
# Python solver (any parent plant; analytic Jacobians where the plant has them)
# ---------------------------------------------------------------------------------------------
class _PySolver:
    """The chord Newton of the module docstring on ``plant.rhs``, with a warm-start memory.

    Same residual and stopping rule as the compiled :func:`_qss_run`; the Newton Jacobian comes
    from ``plant.jacobians`` when the plant defines it (with the rate rows' curvature term by a
    difference of Jacobian rows along ``f``), from forward differences otherwise. The memory
    only changes which iterate is accepted, within ``tol``; :meth:`QSSPlant.simulate` resets it
    so that runs are reproducible.
    """

    def __init__(self, plant: Plant, spec: _Spec, tol: float, max_iter: int, analytic: bool) -> None:
        self.plant = plant
        self.spec = spec
        self.tol = tol
        self.max_iter = max_iter
        self.analytic = analytic and type(plant).jacobians is not Plant.jacobians
        self.refreshes = 0
        self.attracting = True
        self.jac_at: tuple[Array, Array, Array] = (np.zeros(0), np.zeros(0), np.zeros(0))
        self.anchor: tuple[Array, Array, Array] | None = None
        self.lin: tuple[Array, Array, Array, Array] | None = None
        self.eta = 1.0

    def reset(self, xs: Array, z: Array, u: Array) -> None:
        """Anchor the predictor at ``(x_s, z, u)`` and evaluate the Newton Jacobian there."""
        self.anchor = (np.array(z, dtype=float), np.array(xs, dtype=float), np.array(u, dtype=float))
        self.eta = 1.0
        self._refresh(xs, z, u)

    def full(self, xs: Array, z: Array) -> Array:
        x = np.empty(self.spec.xscale.size)
        x[self.spec.S] = xs
        x[self.spec.Z] = z
        return x

    def residual(self, x: Array, u: Array) -> tuple[Array, Array]:
        """``(G, f)``: the QSS residual (1) and ``f(x, u)`` (the same formula as :func:`_residual`)."""
        sp = self.spec
        fx = np.asarray(self.plant.rhs(0.0, x, u), dtype=float)
        G = sp.Cf @ fx
        if sp.has_rate:
            m = float(np.max(np.abs(fx) / sp.xscale))
            if m > 0.0:
                eps = _DELTA / m
                fp = self.plant.rhs(0.0, x + eps * fx, u)
                fm = self.plant.rhs(0.0, x - eps * fx, u)
                r = sp.rk >= 0
                G[r] += sp.rg[r] * (fp[sp.rk[r]] - fm[sp.rk[r]]) / (2.0 * eps)
        return G, fx

    def residual_jacobian(self, x: Array, u: Array) -> tuple[Array, Array, Array, Array]:
        """``(G_x, G_u, f_x, f_u)`` at ``(x, u)``: analytic from ``plant.jacobians`` or forward differences."""
        J = self.plant.jacobians(x, u) if self.analytic else None
        if J is not None:
            A, B = (np.asarray(m, dtype=float) for m in J[:2])
            Gx, Gu = self.tangent_rows(x, u, A, B)
            return Gx, Gu, A, B
        sp = self.spec
        nx, nu = sp.xscale.size, sp.uscale.size
        G0, f0 = self.residual(x, u)
        Gx, A = np.empty((G0.size, nx)), np.empty((nx, nx))
        Gu, B = np.empty((G0.size, nu)), np.empty((nx, nu))
        for j in range(nx):
            h = _FD_REL * sp.xscale[j]
            xp = x.copy()
            xp[j] += h
            G, fx = self.residual(xp, u)
            Gx[:, j], A[:, j] = (G - G0) / h, (fx - f0) / h
        for j in range(nu):
            h = _FD_REL * sp.uscale[j]
            up = np.array(u, dtype=float)
            up[j] += h
            G, fx = self.residual(x, up)
            Gu[:, j], B[:, j] = (G - G0) / h, (fx - f0) / h
        return Gx, Gu, A, B

    def tangent_rows(self, x: Array, u: Array, A: Array, B: Array, jac: Any = None) -> tuple[Array, Array]:
        """``(G_x, G_u)`` of (1) from the plant's Jacobian ``(A, B)`` at ``(x, u)``.

        Linear rows: ``c [A B]``. A rate row ``g (d f_k/dx) f``: ``g [(d f_k/dx) [A B] + (d/dx
        [d f_k/dx, d f_k/du]) f]``, the curvature term by a central difference of the Jacobian
        rows along ``f`` (it vanishes at a steady state), from ``jac(x, u)`` (default: the
        plant's analytic Jacobian where the solver uses it, else central differences).
        """
        sp = self.spec
        Gx, Gu = sp.Cf @ A, sp.Cf @ B
        r = np.flatnonzero(sp.rk >= 0)
        if r.size:
            k, g = sp.rk[r], sp.rg[r, None]
            Gx[r] += g * (A[k] @ A)
            Gu[r] += g * (A[k] @ B)
            fx = np.asarray(self.plant.rhs(0.0, x, u), dtype=float)
            m = float(np.max(np.abs(fx) / sp.xscale))
            if m > 0.0:
                eps = _DELTA / m
                if jac is None:
                    jac = self.plant.jacobians if self.analytic else self.plant.numerical_jacobians
                Jp, Jm = jac(x + eps * fx, u), jac(x - eps * fx, u)
                Gx[r] += g * (np.asarray(Jp[0])[k] - np.asarray(Jm[0])[k]) / (2 * eps)
                Gu[r] += g * (np.asarray(Jp[1])[k] - np.asarray(Jm[1])[k]) / (2 * eps)
        return Gx, Gu

    def boundary_layer(self, Gx: Array, A: Array) -> Array:
        """Eigenvalues of the boundary layer's Jacobian ``G_z (d phi/dz)^-1`` (complex, nf)."""
        sp = self.spec
        Phi = sp.Cf[:, sp.Z].copy()
        r = np.flatnonzero(sp.rk >= 0)
        Phi[r] = sp.rg[r, None] * A[sp.rk[r]][:, sp.Z]
        Phi_inv = _inverse(Phi, sp)
        if Phi_inv is None:
            raise PlantError(
                f"{self.plant.name}: the fast coordinates do not determine the states they replace here "
                "(singular d phi/dz); choose other fast coordinates"
            )
        return np.linalg.eigvals(Gx[:, sp.Z] @ Phi_inv)

    def _refresh(self, xs: Array, z: Array, u: Array, *, check: bool = True) -> Array:
        """New Newton Jacobian and manifold tangent at ``(x_s, z, u)``; returns the residual there.

        ``check``: raise when ``G_z`` is singular or the boundary layer is not attracting.
        """
        sp = self.spec
        x = self.full(xs, z)
        Gx, Gu, A, _ = self.residual_jacobian(x, u)
        Ginv = _inverse(Gx[:, sp.Z], sp)
        if Ginv is None:
            raise _failure(self.plant, sp, _SINGULAR, xs, u)
        lam = self.boundary_layer(Gx, A)
        self.attracting = bool(np.max(lam.real) < 0.0)
        if check and not self.attracting:
            raise _failure(self.plant, sp, _REPELLING, xs, u, lam)
        self.lin = (Ginv, -Ginv @ Gx[:, sp.S], -Ginv @ Gu, A[np.ix_(sp.S, sp.Z)])
        self.refreshes += 1
        self.jac_at = (np.array(z, dtype=float), np.array(xs, dtype=float), np.array(u, dtype=float))
        return self.residual(x, u)[0]

    def _size(self, d: Array) -> float:
        return float(np.max(np.abs(d) / self.spec.xscale[self.spec.Z]))

    def solve(self, xs: Array, u: Array, *, polish: bool = False) -> tuple[Array, Array]:
        """``(x, dx_s/dt)`` on the manifold at ``(x_s, u)`` (the steps of the compiled :func:`_qss_run`).

        ``polish=True``: then full Newton until the update stops shrinking, i.e. to rounding, and
        ``f_s`` at the final iterate: what numerical differentiation of the reduced plant needs.
        """
        if self.anchor is None or self.lin is None:  # pragma: no cover - reset() runs in QSSPlant.__init__
            raise PlantError("the QSS solver has no starting point; call reset() first")
        sp = self.spec
        zr, xsr, ur = self.anchor
        zp = zr + self.lin[1] @ (xs - xsr) + self.lin[2] @ (u - ur)
        try:
            z, d, fx = self._chord(xs, zp, u)
            dxs = fx[sp.S] + self.lin[3] @ d  # first-order correction of f_s to the updated z
        except _RepellingManifold:
            raise
        except PlantError:  # no convergence, or the plant refused an iterate (e.g. a vanishing zone)
            z = self._globalised(xs, zp, u)
            self._refresh(xs, z, u)
            self.eta = 1.0
            dxs = None
        if polish:
            z = self._polish(xs, z, u)
            dxs = None
        x = self.full(xs, z)
        if dxs is None:
            dxs = np.asarray(self.plant.rhs(0.0, x, u), dtype=float)[sp.S]
        self.anchor = (z, np.array(xs, dtype=float), np.array(u, dtype=float))
        return x, dxs

    def _chord(self, xs: Array, z: Array, u: Array) -> tuple[Array, Array, Array]:
        """Simplified Newton from ``z``: ``(z, last update, f before it)`` (the loop of :func:`_qss_run`)."""
        sp = self.spec
        eta = max(self.eta, 1e-16) ** 0.8  # eta_0 from the previous solve ([3] sec. IV.8)
        r_prev = 0.0
        refreshed = 0
        G_prev = d = None
        for _ in range(self.max_iter):
            G, fx = self.residual(self.full(xs, z), u)
            if not (np.all(np.isfinite(G)) and np.all(np.isfinite(fx))):
                raise _failure(self.plant, sp, _NONFINITE, xs, u)
            if G_prev is not None:
                self._broyden(d, G - G_prev)  # type: ignore[arg-type]
            d = -self.lin[0] @ G  # type: ignore[index]
            r = self._size(d)
            if r_prev > 0.0 and r > 0.0:
                theta = r / r_prev
                if theta > _THETA_REFRESH and refreshed < 2:
                    # slow contraction: a new Jacobian at this iterate; the contraction is unknown again
                    self._refresh(xs, z, u, check=False)
                    refreshed += 1
                    d = -self.lin[0] @ G  # type: ignore[index]
                    r = self._size(d)
                    eta = 1.0
                else:
                    eta = theta / (1.0 - theta) if theta < 1.0 else math.inf
            z = z + d
            G_prev = G
            if r == 0.0 or eta * r <= self.tol:
                self.eta = eta if math.isfinite(eta) else 1.0
                zj, xj, uj = self.jac_at
                sz, ss, su = sp.xscale[sp.Z], sp.xscale[sp.S], sp.uscale
                moved = max(
                    float(np.max(np.abs(z - zj) / sz)),
                    float(np.max(np.abs(xs - xj) / ss)),
                    float(np.max(np.abs(u - uj) / su)),
                )
                if moved > _RECHECK or (refreshed and not self.attracting):
                    # a checked Jacobian at the root: it moved a typical scale from the last one, or
                    # that one (at an iterate) was not attracting (as in :func:`_qss_run`)
                    self._refresh(xs, z, u)
                return z, d, fx
            r_prev = r
        raise _failure(self.plant, sp, _NO_CONVERGENCE, xs, u)

    def _broyden(self, dz: Array, dG: Array) -> None:
        """Broyden's update of ``G_z^-1`` with the secant pair ``(dz, dG)`` (as in :func:`_qss_run`)."""
        H = self.lin[0]  # type: ignore[index]
        Hy = H @ dG
        den = float(dz @ Hy)
        if den != 0.0 and math.isfinite(den):
            self.lin = (H + np.outer(dz - Hy, dz @ H) / den,) + self.lin[1:]  # type: ignore[index,operator]

    def _globalised(self, xs: Array, zp: Array, u: Array) -> Array:
        """Damped Newton from the predictor ``zp``, then from the anchor ``z_ref``, then by
        continuation from the anchor ``(x_s,ref, u_ref)`` to ``(x_s, u)`` in 2, 4, ... 32 equal
        steps, each a damped solve from the previous root (as the compiled :func:`_fallback`)."""
        zr, xsr, ur = self.anchor  # type: ignore[misc]
        err: PlantError | None = None
        for start in (zp, zr):
            try:
                return self._damped(xs, start, u)
            except _RepellingManifold:
                raise
            except PlantError as e:
                err = e
        n = 2
        while n <= 32:
            z = zr
            try:
                for j in range(1, n + 1):
                    t = j / n
                    z = self._damped(xsr + t * (xs - xsr), z, ur + t * (u - ur))
                return z
            except _RepellingManifold:
                raise
            except PlantError as e:
                err = e
            n *= 2
        raise err  # type: ignore[misc]

    def _damped(self, xs: Array, z: Array, u: Array) -> Array:
        """Damped Newton from ``z`` with Deuflhard's natural monotonicity test (as :func:`_damped`)."""
        sp = self.spec
        for _ in range(self.max_iter):
            G0 = self._refresh(xs, z, u, check=False)
            d = -self.lin[0] @ G0  # type: ignore[index]
            nd = self._size(d)
            if nd <= self.tol:
                return z + d
            lam = 1.0
            while True:
                zt = z + lam * d
                try:
                    G, _ = self.residual(self.full(xs, zt), u)
                    ok = bool(np.all(np.isfinite(G))) and self._size(self.lin[0] @ G) <= (1.0 - 0.25 * lam) * nd  # type: ignore[index]
                except _RepellingManifold:  # pragma: no cover - residual() never checks the boundary layer
                    raise
                except PlantError:  # the plant refused the trial point (outside its domain): a shorter step
                    ok = False
                if ok:
                    break
                lam *= 0.5
                if lam < 1e-8:
                    raise _failure(self.plant, sp, _NO_CONVERGENCE, xs, u)
            z = zt
        raise _failure(self.plant, sp, _NO_CONVERGENCE, xs, u)

    def _polish(self, xs: Array, z: Array, u: Array) -> Array:
        """Full Newton from ``z`` until the update is at rounding level (it stops shrinking)."""
        r_prev = math.inf
        for _ in range(self.max_iter):
            G = self._refresh(xs, z, u)
            d = -self.lin[0] @ G  # type: ignore[index]
            r = self._size(d)
            z = z + d
            if r == 0.0 or (r <= self.tol and r >= 0.5 * r_prev):
                return z
            r_prev = r
        raise _failure(self.plant, self.spec, _NO_CONVERGENCE, xs, u)


class _RepellingManifold(PlantError):
    """The quasi-steady state exists but its boundary layer is unstable (no fallback can help)."""


def _failure(
    plant: Plant, spec: _Spec, status: int, xs: Array, u: Array, lam: NDArray[np.complex128] | None = None
) -> PlantError:
    """The PlantError for a solver status at ``(x_s, u)``."""
    names = plant.state_names
    at = ", ".join(f"{names[i]}={v:.6g}" for i, v in zip(spec.S, np.asarray(xs).tolist(), strict=True))
    at_u = ", ".join(f"{n}={v:.6g}" for n, v in zip(plant.input_names, np.asarray(u).tolist(), strict=True))
    unknowns = ", ".join(names[i] for i in spec.Z)
    where = f"at {at} with {at_u}"
    if status == _REPELLING:
        shown = f" (boundary-layer eigenvalue {lam[np.argmax(lam.real)]:.4g})" if lam is not None else ""
        return _RepellingManifold(
            f"{plant.name}: the quasi-steady-state manifold of {unknowns} is not attracting {where}{shown}: the "
            "fast dynamics are unstable there (a fold or a stick-slip region), so the reduction is not valid; keep "
            "these states or stay out of that region"
        )
    if status == _SINGULAR:
        return PlantError(
            f"{plant.name}: the quasi-steady-state equations of {unknowns} are singular {where} (a fold of the "
            "manifold or a fast set holding an integrator); keep these states or stay out of that region"
        )
    if status == _NONFINITE:
        return PlantError(
            f"{plant.name}: the quasi-steady-state iteration for {unknowns} left the model's domain {where}; "
            "lower the excitation amplitude or keep these states"
        )
    return PlantError(
        f"{plant.name}: no quasi-steady state of {unknowns} found {where} (Newton did not converge): the "
        "manifold has no root near the previous one; lower the excitation amplitude or keep these states"
    )


# ---------------------------------------------------------------------------------------------
# the reduced plant
# ---------------------------------------------------------------------------------------------
def _coordinate_rows(
    coordinates: Mapping[str, Mapping[str, float] | RateCoordinate] | None, states: tuple[str, ...]
) -> dict[str, Mapping[str, float] | RateCoordinate]:
    if coordinates is None:
        return {}
    if not isinstance(coordinates, Mapping):
        raise OptionError(
            "coordinates must map names to {state: coefficient} or RateCoordinate, e.g. {'eta': {'v': 1, 'xv': -277}}"
        )
    out: dict[str, Mapping[str, float] | RateCoordinate] = {}
    for name, row in coordinates.items():
        if not isinstance(name, str) or name in states:
            raise OptionError(f"coordinate name {name!r} must be a new name, not one of the states {list(states)}")
        if isinstance(row, RateCoordinate):
            for s in (row.rate_of, row.replaces):
                if s not in states:
                    raise OptionError(f"coordinate {name!r} refers to unknown state {s!r}; states: {list(states)}")
            out[name] = row
            continue
        if not isinstance(row, Mapping) or not row:
            raise OptionError(
                f"coordinate {name!r} must be a non-empty {{state: coefficient}} mapping or a RateCoordinate"
            )
        clean: dict[str, float] = {}
        for s, c in row.items():
            if s not in states:
                raise OptionError(f"coordinate {name!r} refers to unknown state {s!r}; states: {list(states)}")
            if isinstance(c, bool) or not isinstance(c, int | float) or not math.isfinite(c):
                raise OptionError(f"coordinate {name!r}: coefficient of {s!r} must be a finite number, got {c!r}")
            clean[s] = float(c)
        if not any(v != 0.0 for v in clean.values()):
            raise OptionError(f"coordinate {name!r} has only zero coefficients")
        out[name] = clean
    return out


class QSSPlant(Plant):
    """A plant reduced by nonlinear singular perturbation: fast states on their quasi-steady-state manifold.

    The reduced plant keeps the parent's inputs, outputs, parameters and the kept states'
    channels (names, units, scales, limits), so it simulates through :mod:`plants.rig` like any
    plant; its state is ``x_s``, and :meth:`lift` recovers the full state on the manifold. See
    the module docstring for the equations and the solver.

    Parameters
    ----------
    plant : Plant
        The full plant.
    fast : sequence of str
        The fast coordinates: state names, or names defined in ``coordinates``.
    coordinates : mapping, optional
        Fast coordinates that are not states: ``{"eta": {"v": 1.0, "xv": -277.0}}`` (a linear
        combination; it stands in for its first state) or ``{"eta": RateCoordinate("pL", -1 /
        alpha, replaces="v")}``.
    slow : sequence of str, optional
        The kept states (default: every state neither fast nor replaced by a coordinate).
    op : OperatingPoint, optional
        Operating point of the parent (default ``plant.operating_point()``): where the
        predictor starts, where the coordinates are checked for independence and the step of
        the compiled integrator is chosen.
    tol : float
        Accuracy of the quasi-steady state: the estimated error of ``z`` after the accepted
        Newton iterate, in units of the states' typical scales, ``1e-14 <= tol <= 1e-4``.
    max_iter : int
        Newton iterations per solve, ``>= 1``.
    integrator : Integrator, optional
        Default: compiled RK4 for a compiled parent (the parent's step times the ratio of the
        parent's to the reduced plant's fastest rate at ``op``), else the parent's integrator.
    jacobian : {"plant", "differences"}
        Newton Jacobian of the Python solver (:meth:`lift`, :meth:`output`, and :meth:`rhs` of a
        parent without :meth:`~plants.base.Plant.compiled_model`; the compiled solver always
        differences): ``"plant"`` uses ``plant.jacobians`` where the plant defines it,
        ``"differences"`` forward differences of ``plant.rhs`` (cheaper when the analytic
        Jacobian costs more than ``nx + nu`` right-hand sides). Linearisations always use the
        plant's exact Jacobian when it has one.
    label : str, optional
        Name of the split, for :attr:`name` and provenance (default: the fast list).

    Attributes
    ----------
    parent : Plant
    fast, unknowns : tuple of str
        The fast coordinates, and the parent's states that are solved for (all but the kept).
    linear : Reduction
        The linear residualisation of the parent's linearisation at ``op`` in the tangent
        coordinates: what :meth:`linearize` equals there, and its time-scale diagnostic.
    op : OperatingPoint
        The parent's operating point.
    last_run : dict
        Counters of the compiled solver in the last simulation (Jacobian and residual
        evaluations); empty after a run on the Python solver.

    Raises
    ------
    OptionError
        Unknown or repeated names, an empty fast set or one holding every state, coordinates
        not listed as fast, fast coordinates that do not make a change of coordinates, or an
        ``A22`` that is singular at the operating point (as :func:`reduction.residualize`).
    PlantError
        The manifold is not attracting at the operating point, or has no root there.
    """

    def __init__(
        self,
        plant: Plant,
        fast: Sequence[str],
        *,
        coordinates: Mapping[str, Mapping[str, float] | RateCoordinate] | None = None,
        slow: Sequence[str] | None = None,
        op: OperatingPoint | None = None,
        tol: float = 1e-8,
        max_iter: int = 25,
        integrator: Integrator | None = None,
        jacobian: Literal["plant", "differences"] = "plant",
        label: str | None = None,
    ) -> None:
        if not isinstance(plant, Plant):
            raise OptionError(f"plant must be a plants.base.Plant, got {type(plant).__name__}")
        states = plant.state_names
        n = len(states)
        rows = _coordinate_rows(coordinates, states)
        if isinstance(tol, bool) or not isinstance(tol, int | float) or not (1e-14 <= tol <= 1e-4):
            raise OptionError(f"tol={tol!r} must be a number in [1e-14, 1e-4]")
        if isinstance(max_iter, bool) or not isinstance(max_iter, int | np.integer) or max_iter < 1:
            raise OptionError(f"max_iter={max_iter!r} must be a positive integer")
        if jacobian not in ("plant", "differences"):
            raise OptionError(f"unknown jacobian={jacobian!r}; use 'plant' or 'differences'")
        if integrator is not None and not isinstance(integrator, Integrator):
            raise OptionError(f"integrator must be a plants.base.Integrator, got {type(integrator).__name__}")
        if op is None:
            op = plant.operating_point()
        if not isinstance(op, OperatingPoint) or op.x.shape != (n,):
            raise OptionError(f"op must be an OperatingPoint of {plant.name}, got {type(op).__name__}")
        # the split is resolved, and checked, by the linear residualisation of the tangent model at
        # the operating point: the same fast names, each rate coordinate by its tangent g A_k (its
        # replaced state first, the state a coordinate stands in for); unknown or repeated names, a
        # fast set that is empty or holds every state, unused coordinates, a slow list that does not
        # complete it, and coordinates that are not a change of coordinates are refused there
        lin_sys = plant.linearize(op)
        A0 = np.asarray(lin_sys.A, dtype=float)
        tangents: dict[str, dict[str, float]] = {}
        for c, row in rows.items():
            if isinstance(row, RateCoordinate):
                g = row.gain * A0[states.index(row.rate_of)]
                order = [row.replaces] + [st for st in states if st != row.replaces]
                tangents[c] = {st: float(g[states.index(st)]) for st in order if g[states.index(st)] != 0.0}
                if row.replaces not in tangents[c]:
                    raise OptionError(
                        f"coordinate {c!r} = {row.gain:g} d{row.rate_of}/dt does not involve {row.replaces!r}, the "
                        "state it replaces; choose the state whose rate it measures"
                    )
            else:
                tangents[c] = dict(row)
        if isinstance(fast, str) or not isinstance(fast, Sequence):
            raise OptionError(f"fast must be a list of state names such as ['xf', 'vf'], got {fast!r}")
        self.linear = residualize(lin_sys, list(fast), coordinates=tangents or None, slow=slow)
        fast_t, slow_t = self.linear.removed, self.linear.kept
        nf = len(fast_t)

        S = np.array([states.index(s) for s in slow_t], dtype=np.int64)
        Z = np.array([i for i in range(n) if states[i] not in slow_t], dtype=np.int64)
        Cf = np.zeros((nf, n))
        rk = np.full(nf, -1, dtype=np.int64)
        rg = np.zeros(nf)
        for i, c in enumerate(fast_t):
            row = rows.get(c)
            if row is None:
                Cf[i, states.index(c)] = 1.0
            elif isinstance(row, RateCoordinate):
                rk[i], rg[i] = states.index(row.rate_of), row.gain
            else:
                for s, v in row.items():
                    Cf[i, states.index(s)] = v
        self.parent = plant
        self.fast = fast_t
        self.coordinates = dict(rows)
        self.unknowns = tuple(states[i] for i in Z)
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self._spec = _Spec(S, Z, Cf, rk, rg, plant.state_scale.astype(float), plant.input_scale.astype(float))
        self.label = label if label is not None else ",".join(fast_t)

        # the Plant attributes (instance values in place of the class ones)
        self.name = f"{plant.name}_qss"
        self.title = f"{plant.title} (quasi-steady {self.label})"
        self.reference = plant.reference
        self.Params = type(plant.params)
        self.states = tuple(plant.states[i] for i in S)
        self.inputs = plant.inputs
        self.outputs = plant.outputs
        self.fast_states = ()
        self.cyclic_states = tuple(c for c in plant.cyclic_states if c in slow_t)
        self.default_trim = None
        rd = plant.rig_defaults
        if rd is not None and rd.centering:
            rd = dataclasses.replace(rd, centering={k: v for k, v in rd.centering.items() if v[0] in slow_t})
        self.rig_defaults = rd
        super().__init__(plant.params)

        # the manifold at the operating point: coordinates independent, boundary layer attracting
        self.op = op
        self._solver = _PySolver(plant, self._spec, self.tol, self.max_iter, jacobian == "plant")
        self._exact = type(plant).jacobians is not Plant.jacobians
        xs0, z0, u0 = op.x[S], op.x[Z], op.u
        x0 = op.x
        self._solver.reset(xs0, z0, u0)
        self._z0 = z0.copy()
        self.last_run: dict[str, int] = {}
        # the parent as numba functions: the compiled solver (RK4 runs, trajectories, and the right-hand
        # side that a scipy integrator calls)
        self._model = plant.compiled_model()
        self._buf: Array | None = None
        if integrator is None:
            integrator = self._default_integrator(x0, u0)
        self.integrator = integrator

    # -- pieces ----------------------------------------------------------------------------------
    def _default_integrator(self, x0: Array, u0: Array) -> Integrator:
        """The parent's integrator; for a compiled RK4 parent, RK4 with its ``|lambda| h`` kept.

        The step is the parent's times ``rho_full / rho_r``, the ratio of the fastest rates of
        the parent's and the reduced plant's exact Jacobians at the operating point. A parent
        integrated by a scipy solver keeps it (adaptive, so the reduced plant's slower modes
        give longer steps by themselves; a fixed step from the operating point's rates would be
        unsafe where the reduced plant stiffens, e.g. the VCC's superheated zone shrinking).
        """
        pint = self.parent.integrator
        if not (self._model is not None and pint.method == "rk4"):
            return pint
        A_red = np.asarray(self._tangent(self.op.x[self._spec.S], u0, x=x0)[0])
        rho_red = float(np.max(np.abs(np.linalg.eigvals(A_red)))) if A_red.size else 0.0
        A_full = np.asarray(self._parent_jacobians(x0, u0)[0])
        rho_full = float(np.max(np.abs(np.linalg.eigvals(A_full))))
        step = pint.max_step * rho_full / rho_red if rho_red > 0 else math.inf
        # without dynamics there is no step bound: then one step per sample
        return Integrator(method="rk4", max_step=min(step, 1e9), rtol=pint.rtol, atol_scale=pint.atol_scale)

    def _parent_jacobians(self, x: Array, u: Array) -> tuple[Array, Array, Array, Array]:
        J = self.parent.jacobians(x, u) if self._exact else None
        return J if J is not None else self.parent.numerical_jacobians(x, u)

    def _tangent(
        self, xs: Array, u: Array, *, x: Array | None = None, smoothing: bool = True
    ) -> tuple[Array, Array, Array, Array]:
        """``(A_r, B_r, C_r, D_r)`` of the reduced plant at ``(x_s, u)`` (implicit function theorem).

        ``dz = K dx_s + K_u du`` with ``[K, K_u] = -G_z^-1 [G_s, G_u]``; then ``A_r = A_ss + A_sz K``,
        ``B_r = B_s + A_sz K_u``, ``C_r = C_s + C_z K``, ``D_r = D + C_z K_u``. ``smoothing=False``
        leaves the parent's sign-smoothing slope out of ``A`` (its ``linearize`` default,
        PLANTS.md sec. 0).
        """
        sp = self._spec
        if x is None:
            x = self._solver.solve(xs, u, polish=True)[0]
        A, B, C, D = (np.asarray(m, dtype=float) for m in self._parent_jacobians(x, u))
        if not smoothing:
            # the parent's Jacobian without the slope of its friction-sign smoothing, in f and in (1)
            A = A - np.asarray(self.parent.sign_smoothing_jacobian(x, u), dtype=float)  # type: ignore[attr-defined]
        Gx, Gu = self._solver.tangent_rows(x, u, A, B, self._parent_jacobians)
        Ginv = _inverse(Gx[:, sp.Z], sp)
        if Ginv is None:
            raise _failure(self.parent, sp, _SINGULAR, xs, u)
        KK = -Ginv @ np.hstack([Gx[:, sp.S], Gu])
        K, Ku = KK[:, : sp.S.size], KK[:, sp.S.size :]
        Asz, Czz = A[np.ix_(sp.S, sp.Z)], C[:, sp.Z]
        return (
            A[np.ix_(sp.S, sp.S)] + Asz @ K,
            B[sp.S] + Asz @ Ku,
            C[:, sp.S] + Czz @ K,
            D + Czz @ Ku,
        )

    # -- the model ----------------------------------------------------------------------------
    def rhs(self, t: float, x: Array, u: Array) -> Array:
        """``dx_s/dt = f_s(x_s, z*(x_s, u), u)``, shape (ns,).

        Raises
        ------
        PlantError
            No attracting quasi-steady state near the previous one (see the module docstring).
        """
        xs = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        if self._model is None or self._polish:
            return self._solver.solve(xs, u, polish=self._polish)[1]
        return self._compiled_rhs(xs, u)

    _polish = False

    def _run(
        self, mode: int, Xin: Array, U: Array, z0: Array, Xs: Array, Y: Array, buf: Array, dt: float = 0.0,
        nsub: int = 1,
    ) -> NDArray[np.int64]:
        """One call of the compiled solver :func:`_qss_run` on the parent's compiled model (the
        arguments as it documents them); returns its ``info``."""
        f, h, p = self._model  # type: ignore[misc]
        info = np.zeros(4, dtype=np.int64)
        _compiled_run()(
            _kernel_list(f, h), kernel_array(Xin), kernel_array(U), p, kernel_array(z0), *self._spec.arrays(),
            self.tol, self.max_iter, mode, float(dt), int(nsub), Xs, Y, info, buf,
        )  # fmt: skip
        return info

    def _jac_fun(self) -> Any:
        """No Jacobian for a stiff scipy solver when the compiled right-hand side is there: the solver's
        own differences cost ``ns`` calls of it (a few hundred microseconds on the VCC), where the
        exact tangent (:meth:`jacobians`) solves the manifold to rounding and takes the parent's exact
        Jacobian (7 ms on the VCC)."""
        return None if self._model is not None else super()._jac_fun()

    def _fresh(self) -> Array:
        """A new memory for the compiled solver (:func:`_newton_buffer`)."""
        sp = self._spec
        return _newton_buffer(sp.S.size, sp.Z.size, sp.uscale.size)

    def _compiled_rhs(self, xs: Array, u: Array) -> Array:
        """:meth:`rhs` by the compiled solver (``mode = 2`` of :func:`_qss_run`), its memory kept in
        ``self._buf`` from one call to the next (:meth:`_restart` renews it).

        Fresh memory is anchored at the Python solver's last root (a point on the manifold, where
        the boundary layer is checked); memory left by a failed call is dropped.
        """
        if xs.shape != (self.nx,) or u.shape != (self.nu,):
            raise DimensionError(f"x and u have shapes {xs.shape} and {u.shape} but {self.name} needs ({self.nx},) "
                                 f"and ({self.nu},)")  # fmt: skip
        if self._buf is None:
            za, xa, ua = self._solver.anchor  # type: ignore[misc]
            self._buf = self._fresh()
            self._rhs_call(xa, ua, za)
        status, dxs = self._rhs_call(xs, u, None)
        if status == _OK:
            return dxs
        sp = self._spec
        zr, xsr, ur = (v.copy() for v in _newton_views(self._buf, sp.S.size, sp.Z.size, sp.uscale.size)[:3])
        self._buf = None
        if status == _NONFINITE:
            # the parent refused an iterate (NaN rates): the Python solver, anchored at the compiled
            # one's last root, names what it refused (a collapsed zone, a pressure outside the property
            # fits) or finds the root
            self._solver.reset(xsr, zr, ur)
            return self._solver.solve(xs, u)[1]
        raise _failure(self.parent, sp, status, xs, u)

    def _rhs_call(self, xs: Array, u: Array, z0: Array | None) -> tuple[int, Array]:
        """One ``mode = 2`` call on ``self._buf`` (``z0`` anchors fresh memory): ``(status, dx_s/dt)``;
        raises the solver's error when anchoring fails."""
        X = np.empty((1, self.parent.nx))
        dxs = np.empty((1, self.nx))
        z = np.zeros(self._spec.Z.size) if z0 is None else z0
        info = self._run(2, xs.reshape(1, -1), u.reshape(1, -1), z, X, dxs, self._buf)  # type: ignore[arg-type]
        if z0 is not None and info[0] != _OK:
            self._buf = None
            raise _failure(self.parent, self._spec, int(info[0]), xs, u)
        return int(info[0]), dxs[0]

    def output(self, x: Array, u: Array) -> Array:
        """``y = h(x_s, z*(x_s, u), u)``, shape (ny,)."""
        u = np.asarray(u, dtype=float)
        return np.asarray(self.parent.output(self.lift(x, u), u), dtype=float)

    def lift(self, xs: ArrayLike, u: ArrayLike) -> Array:
        """The full state on the quasi-steady-state manifold at ``(x_s, u)``, shape (nx_full,)."""
        xs = self._vec(xs, self.nx, "xs")
        u = self._vec(u, self.nu, "u")
        return self._solver.solve(xs, u, polish=self._polish)[0]

    def restrict(self, x: ArrayLike) -> Array:
        """The kept states of a full state ``x`` (nx_full,), shape (ns,)."""
        x = self.parent._vec(x, self.parent.nx, "x")
        return x[self._spec.S].copy()

    def lift_trajectory(self, Xs: ArrayLike, U: ArrayLike) -> Array:
        """Full states along a reduced trajectory: ``X[k] = lift(Xs[k], U[k])``, shape (N, nx_full)."""
        return self._walk(Xs, U)[0]

    def outputs_of(self, X: Array, U: Array) -> Array:
        """Outputs along a reduced trajectory, shape (N, ny)."""
        return self._walk(X, U)[1]

    def _walk(self, Xs: ArrayLike, U: ArrayLike) -> tuple[Array, Array]:
        Xs = kernel_array(np.asarray(Xs, dtype=float).reshape(-1, self.nx))
        U = kernel_array(np.asarray(U, dtype=float).reshape(-1, self.nu))
        if Xs.shape[0] != U.shape[0]:
            raise DimensionError(f"X has {Xs.shape[0]} rows but U has {U.shape[0]}; give one input per state")
        N = Xs.shape[0]
        if N == 0:
            return np.empty((0, self.parent.nx)), np.empty((0, self.ny))
        self._restart(Xs[0], U[0])  # the same start for the same trajectory: reproducible
        if self._model is not None:
            X = np.empty((N, self.parent.nx))
            Y = np.empty((N, self.ny))
            info = self._run(1, Xs, U, self._solver.anchor[0], X, Y, self._fresh())  # type: ignore[index]
            if info[0] != _OK:
                k = int(info[1])
                raise _failure(self.parent, self._spec, int(info[0]), Xs[k], U[k])
            return X, Y
        X = np.array([self._solver.solve(xs, u)[0] for xs, u in zip(Xs, U, strict=True)])
        return X, np.asarray(self.parent.outputs_of(X, U), dtype=float).reshape(N, self.ny)

    def jacobians(self, x: Array, u: Array) -> tuple[Array, Array, Array, Array]:
        """Exact ``(A, B, C, D)`` of the reduced plant at ``(x_s, u)`` (implicit function theorem on (1))."""
        xs = self._vec(x, self.nx, "x")
        u = self._vec(u, self.nu, "u")
        return self._tangent(xs, u)

    def numerical_jacobians(
        self, x: ArrayLike, u: ArrayLike, *, rel: float = 1e-6
    ) -> tuple[Array, Array, Array, Array]:
        """Central differences of :meth:`rhs` and :meth:`output`, each on a manifold solved to rounding."""
        self._polish = True
        try:
            return super().numerical_jacobians(x, u, rel=rel)
        finally:
            self._polish = False

    def linearize(
        self,
        x0: ArrayLike | OperatingPoint | None = None,
        u0: ArrayLike | None = None,
        *,
        method: Literal["analytic", "numeric"] = "analytic",
        friction: Literal["disturbance", "smoothed"] = "disturbance",
    ) -> control.StateSpace:
        """Continuous-time linearisation of the reduced plant at ``(x0, u0)`` (default: the operating point).

        ``method="analytic"``: the implicit-function tangent of (2) on the parent's Jacobians;
        ``"numeric"``: central differences of the reduced plant itself. ``friction``: as the
        parent's ``linearize`` (PLANTS.md sec. 0) for a parent with smoothed friction signs:
        ``"disturbance"`` leaves the smoothing slope out (analytic only: central differences
        see the smoothed model); parents without smoothing ignore it.
        """
        if friction not in ("disturbance", "smoothed"):
            raise OptionError(f"unknown friction={friction!r}; use 'disturbance' or 'smoothed'")
        if method not in ("analytic", "numeric"):
            raise OptionError(f"unknown linearisation method {method!r}; use 'analytic' or 'numeric'")
        smoothed = friction == "smoothed" or not hasattr(self.parent, "sign_smoothing_jacobian")
        if isinstance(x0, OperatingPoint):
            x0, u0 = x0.x, x0.u
        if x0 is None:
            op = self.operating_point(u0)
            x0, u0 = op.x, op.u
        xs = self._vec(x0, self.nx, "x0")
        u = self.nominal_input if u0 is None else self._vec(u0, self.nu, "u0")
        if method == "numeric":
            if not smoothed:
                raise OptionError(
                    f"{self.parent.name} smooths its friction signs: central differences include the smoothing "
                    "slope; pass friction='smoothed' with method='numeric'"
                )
            A, B, C, D = self.numerical_jacobians(xs, u)
        else:
            A, B, C, D = self._tangent(xs, u, smoothing=smoothed)
        return statespace(
            A,
            B,
            C,
            D,
            0,
            input_names=self.input_names,
            output_names=self.output_names,
            state_names=self.state_names,
            name=self.name,
        )

    # -- operating point --------------------------------------------------------------------------
    def operating_point(
        self,
        u0: ArrayLike | None = None,
        *,
        x_guess: ArrayLike | None = None,
        fix_states: Mapping[str, float] | None = None,
        free_inputs: Sequence[str] = (),
        tol: float = 1e-9,
    ) -> OperatingPoint:
        """The parent's steady state (or trim) restricted to the kept states.

        A steady state of the parent (``f = 0``) satisfies every row of (1), so it is a steady
        state of the reduced plant; the parent solves it (``fix_states`` may name any of its
        states; ``x_guess`` is a reduced state, lifted). Without arguments: the parent's
        default operating point.
        """
        guess = None
        if x_guess is not None:
            u_g = self.nominal_input if u0 is None else self._vec(u0, self.nu, "u0")
            guess = self.lift(x_guess, u_g)
        if u0 is None and x_guess is None and fix_states is None and not free_inputs:
            op = self.parent.operating_point()
        else:
            op = self.parent.operating_point(u0, x_guess=guess, fix_states=fix_states, free_inputs=free_inputs, tol=tol)
        xs = op.x[self._spec.S]
        return OperatingPoint(
            x=xs,
            u=op.u,
            y=op.y,
            xdot=op.xdot[self._spec.S],
            residual=op.residual,
            state_names=self.state_names,
            input_names=self.input_names,
            output_names=self.output_names,
        )

    @property
    def nominal_input(self) -> Array:
        """The parent's nominal input."""
        return self.parent.nominal_input

    def initial_guess(self, u0: Array) -> Array:
        """The parent's guess, restricted."""
        return np.asarray(self.parent.initial_guess(u0), dtype=float)[self._spec.S]

    # -- simulation -------------------------------------------------------------------------------
    def simulate(self, x0: ArrayLike, U: ArrayLike, dt: float, *, integrator: Integrator | None = None) -> Array:
        """Integrate the reduced plant (see :meth:`plants.base.Plant.simulate`); ``x0`` is a reduced state.

        Every run starts the quasi-steady-state solver afresh from the operating point's tangent,
        so equal arguments give identical results.
        """
        self._restart(self._vec(x0, self.nx, "x0"), self._check_inputs(U)[0])
        self.last_run = {}
        X = super().simulate(x0, U, dt, integrator=integrator)
        if not self.last_run and self._buf is not None:  # a scipy integrator on the compiled rhs
            sp = self._spec
            mem = _newton_views(self._buf, sp.S.size, sp.Z.size, sp.uscale.size)[7]
            self.last_run = {"jacobian_evaluations": int(mem[1]), "residual_evaluations": int(mem[2])}
        return X

    def _restart(self, xs: Array, u: Array) -> None:
        """Restart the Python solver at ``(x_s, u)`` from the predictor of the operating point."""
        sp = self._spec
        self._solver.reset(self.op.x[sp.S], self._z0, self.op.u)
        x = self._solver.solve(xs, u)[0]
        self._solver.reset(xs, x[sp.Z], u)
        self._buf = None  # the compiled solver starts from the same point

    def _simulate_rk4(self, x0: Array, U: Array, dt: float, integ: Integrator) -> Array:
        """Fixed-step RK4 (``nsub = ceil(dt / max_step)`` steps per sample): compiled for a compiled
        parent (:func:`_qss_run`), else the same scheme in Python on :meth:`rhs`."""
        N = U.shape[0]
        nsub = max(1, math.ceil(dt / integ.max_step - 1e-9))
        if self._model is None:
            # classical RK4 (Hairer, Norsett & Wanner, Solving ODE I, Table 1.2)
            h = dt / nsub
            X = np.empty((N + 1, self.nx))
            X[0] = x = np.array(x0, dtype=float)
            solve = self._solver.solve
            for k in range(N):
                u = U[k]
                for _ in range(nsub):
                    k1 = solve(x, u)[1]
                    k2 = solve(x + 0.5 * h * k1, u)[1]
                    k3 = solve(x + 0.5 * h * k2, u)[1]
                    k4 = solve(x + h * k3, u)[1]
                    x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
                X[k + 1] = x
            return X
        Xs = np.full((N + 1, self.nx), np.nan)
        z0 = self._solver.anchor[0]  # type: ignore[index]
        info = self._run(0, np.reshape(x0, (1, -1)), U, z0, Xs, np.empty((0, self.ny)), self._fresh(), dt, nsub)
        self.last_run = {"jacobian_evaluations": int(info[2]), "residual_evaluations": int(info[3])}
        if info[0] != _OK:
            k = int(info[1])
            raise _failure(self.parent, self._spec, int(info[0]), Xs[k], U[min(k, N - 1)])
        return Xs

    # -- description ------------------------------------------------------------------------------
    def provenance(self) -> dict[str, Any]:
        """The parent's provenance with the reduction: fast coordinates, kept states, tolerance."""
        coords: dict[str, Any] = {}
        for c, row in self.coordinates.items():
            coords[c] = (
                {"rate_of": row.rate_of, "gain": row.gain, "replaces": row.replaces}
                if isinstance(row, RateCoordinate)
                else dict(row)
            )
        return {
            "name": self.name,
            "class": f"{type(self).__module__}.{type(self).__qualname__}",
            "parameters": self.params.as_dict(),
            "integrator": self.integrator.describe(),
            "reduction": {
                "method": "qss",
                "parent": self.parent.provenance(),
                "split": self.label,
                "fast": list(self.fast),
                "kept": list(self.state_names),
                "unknowns": list(self.unknowns),
                "coordinates": coords,
                "tol": self.tol,
            },
        }
