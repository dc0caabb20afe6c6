"""Prediction-error refinement of state-space models (output-error or innovations form).

:func:`pem` starts from an identified model (a subspace model, or an ARX model's state-space
form) and minimises, with :func:`scipy.optimize.least_squares` (Levenberg-Marquardt, MINPACK),

- ``focus="simulation"`` (output error, ``K = 0``): ``sum_t ||W (y(t) - yhat_sim(t))||^2``, the
  simulation error that MATLAB's ``compare`` fit measures;
- ``focus="prediction"`` (innovations form, ``K`` free): ``sum_t ||W (y(t) - yhat(t|t-1))||^2``
  with the one-step predictor ``x(t+1) = (A - K C) x(t) + (B - K D) u(t) + K y(t)``.

``W`` whitens the outputs: ``diag(1/rms(y_i))`` for simulation (every channel counts as in the
fit figure), ``Lambda^-1/2`` of the start model for prediction (the weighting of the maximum-
likelihood criterion ``det Lambda`` at the start; Ljung, *System Identification*, 2nd ed., 1999,
ch. 7). The initial state of every record is a parameter.

Parametrisation
---------------
The model is first brought to well-scaled coordinates: data scaled to unit RMS and, for a
stable model, a balanced realisation (square-root balancing, Laub et al., IEEE TAC 32(2), 1987),
where states have comparable controllability and observability. The free parameters are then
the data-driven local coordinates of McKelvey, Helmersson & Ribarits (Automatica 40, 2004, sec. 3):
all entries of ``(A, B, C, [D], [K], x0)`` move only orthogonally to the tangent space
``{(AE - EA, -EB, CE, 0, -EK, -E x0)}`` of the similarity orbit, which removes the ``nx^2``
non-identifiable directions of the full parametrisation and keeps the Jacobian well conditioned.
The chart is re-centred at the optimum and the search restarted until the cost stops decreasing
(at most ``restarts`` charts).

The Jacobian is exact: the sensitivities ``dx(t+1) = F dx(t) + dF xhat(t) + dG v(t)``,
``dyhat = H dx + dH xhat + dJ v`` of the predictor (Ljung 1999, ch. 10) are simulated for all
directions at once by :class:`sysid._lti.Recursion`.

Trial points where the predictor is unstable are refused (a residual larger than the current
one), so the optimiser only accepts models whose simulation (``focus="simulation"``) or
predictor (``"prediction"``) is stable. The refined model never has a larger cost than the start:
if the search does not decrease it, the start model is returned (``provenance["pem"]``
says so).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import NDArray

from sysid import _lti
from sysid.data import Experiment
from sysid.errors import IdentificationError, OptionError, SolverError
from sysid.models import IdentifiedModel

__all__ = ["pem", "balance"]

Focus = Literal["simulation", "prediction"]

#: memory budget [doubles] of one batch of state sensitivities
_SENS_BUDGET = 2**21


def balance(
    A: NDArray[np.float64], B: NDArray[np.float64], C: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Square-root balancing transformation ``T`` (with ``T^-1``) and Hankel singular values.

    Returns ``(T, Tinv, hsv)`` with ``Tinv A T`` balanced (Laub, Heath, Paige & Ward, IEEE TAC
    32(2), 115-122, 1987). ``A`` must be stable. Returns ``T = I`` (and the hsv) when the system is
    so close to non-minimal that ``cond(T) > 1e8``.
    """
    n = A.shape[0]
    Wc = scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)
    Wo = scipy.linalg.solve_discrete_lyapunov(A.T, C.T @ C)

    def sqrtm_psd(W: NDArray[np.float64]) -> NDArray[np.float64]:
        w, V = np.linalg.eigh(0.5 * (W + W.T))
        return V * np.sqrt(np.clip(w, 0.0, None))

    Lc, Lo = sqrtm_psd(Wc), sqrtm_psd(Wo)
    U, s, Vt = np.linalg.svd(Lo.T @ Lc)
    if s.size == 0 or s[-1] <= 1e-8 * s[0]:
        return np.eye(n), np.eye(n), s
    T = Lc @ Vt.T / np.sqrt(s)
    Tinv = (U / np.sqrt(s)).T @ Lo.T
    return T, Tinv, s


class _Param:
    """Packing of ``(A, B, C, D, K, x0s)`` into one vector and the DDLC chart around a point."""

    def __init__(self, n: int, nu: int, ny: int, n_exp: int, free_d: bool, free_k: bool) -> None:
        self.n, self.nu, self.ny, self.n_exp = n, nu, ny, n_exp
        self.free_d, self.free_k = free_d, free_k
        sizes = [("A", n * n), ("B", n * nu), ("C", ny * n)]
        if free_d:
            sizes.append(("D", ny * nu))
        if free_k:
            sizes.append(("K", n * ny))
        sizes.append(("x0", n * n_exp))
        self.slices: dict[str, slice] = {}
        o = 0
        for k, m in sizes:
            self.slices[k] = slice(o, o + m)
            o += m
        self.size = o

    def pack(self, A, B, C, D, K, x0s) -> NDArray[np.float64]:
        th = np.empty(self.size)
        th[self.slices["A"]] = A.ravel()
        th[self.slices["B"]] = B.ravel()
        th[self.slices["C"]] = C.ravel()
        if self.free_d:
            th[self.slices["D"]] = D.ravel()
        if self.free_k:
            th[self.slices["K"]] = K.ravel()
        th[self.slices["x0"]] = np.concatenate(x0s) if self.n else np.zeros(0)
        return th

    def unpack(self, th: NDArray[np.float64], D0: NDArray[np.float64]):
        n, nu, ny = self.n, self.nu, self.ny
        A = th[self.slices["A"]].reshape(n, n)
        B = th[self.slices["B"]].reshape(n, nu)
        C = th[self.slices["C"]].reshape(ny, n)
        D = th[self.slices["D"]].reshape(ny, nu) if self.free_d else D0
        K = th[self.slices["K"]].reshape(n, ny) if self.free_k else np.zeros((n, ny))
        x0s = th[self.slices["x0"]].reshape(self.n_exp, n)
        return A, B, C, D, K, x0s

    def chart(self, th: NDArray[np.float64], D0: NDArray[np.float64]) -> NDArray[np.float64]:
        """Orthonormal basis (size, d) of the complement of the similarity tangent space at ``th``
        (McKelvey et al. 2004, sec. 3)."""
        n = self.n
        A, B, C, _, K, x0s = self.unpack(th, D0)
        Q = np.zeros((self.size, n * n))
        for a in range(n):
            for b in range(n):
                E = np.zeros((n, n))
                E[a, b] = 1.0
                col = np.zeros(self.size)
                col[self.slices["A"]] = (A @ E - E @ A).ravel()
                col[self.slices["B"]] = (-E @ B).ravel()
                col[self.slices["C"]] = (C @ E).ravel()
                if self.free_k:
                    col[self.slices["K"]] = (-E @ K).ravel()
                col[self.slices["x0"]] = (-(E @ x0s.T).T).ravel()
                Q[:, a * n + b] = col
        U, s, _ = np.linalg.svd(Q, full_matrices=True)
        r = int(np.sum(s > 1e-10 * (s[0] if s.size and s[0] > 0 else 1.0)))
        return U[:, r:]


class _Problem:
    """Residuals and exact Jacobian of the weighted prediction (or simulation) errors."""

    def __init__(self, par: _Param, us, ys, W, D0, focus: str) -> None:
        self.par, self.us, self.ys, self.W, self.D0, self.focus = par, us, ys, W, D0, focus
        self.m = sum(y.shape[0] for y in ys) * par.ny

    def _predictor(self, th):
        A, B, C, D, K, x0s = self.par.unpack(th, self.D0)
        if self.focus == "simulation":
            return A, B, C, D, K, x0s, A, B, D
        F, G, J = _lti.predictor(A, B, C, D, K)
        return A, B, C, D, K, x0s, F, G, J

    def _v(self, e: int) -> NDArray[np.float64]:
        u, y = self.us[e], self.ys[e]
        return u if self.focus == "simulation" else np.hstack([u, y])

    def residual(self, th: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """Weighted residuals (m,), or ``None`` when the predictor is unstable or diverges."""
        A, B, C, D, K, x0s, F, G, J = self._predictor(th)
        if _lti.spectral_radius(F) >= 1.0:
            return None
        rec = _lti.Recursion(F)
        out = []
        with np.errstate(over="ignore", invalid="ignore"):
            for e in range(len(self.us)):
                v = self._v(e)
                yh = rec.trajectory(G, v, x0s[e], C, J)
                out.append(((self.ys[e] - yh) @ self.W.T).ravel())
        r = np.concatenate(out)
        return r if np.all(np.isfinite(r)) else None

    def jacobian(self, th: NDArray[np.float64], P: NDArray[np.float64]) -> NDArray[np.float64]:
        """``d residual / d beta`` for ``theta = theta0 + P beta`` (m, d)."""
        par = self.par
        n, ny = par.n, par.ny
        A, B, C, D, K, x0s, F, G, J = self._predictor(th)
        d = P.shape[1]
        # directions in matrix form
        dA = P[par.slices["A"]].T.reshape(d, n, n)
        dB = P[par.slices["B"]].T.reshape(d, n, par.nu)
        dC = P[par.slices["C"]].T.reshape(d, ny, n)
        dD = P[par.slices["D"]].T.reshape(d, ny, par.nu) if par.free_d else np.zeros((d, ny, par.nu))
        dK = P[par.slices["K"]].T.reshape(d, n, ny) if par.free_k else np.zeros((d, n, ny))
        dx0 = P[par.slices["x0"]].T.reshape(d, par.n_exp, n)
        if self.focus == "simulation":
            dF, dG, dJ = dA, dB, dD
        else:
            # F = A - K C, G = [B - K D, K], J = [D, 0]
            dF = dA - dK @ C - K[None] @ dC
            dG = np.concatenate([dB - dK @ D - K[None] @ dD, dK], axis=2)
            dJ = np.concatenate([dD, np.zeros((d, ny, ny))], axis=2)
        dH = dC
        rec = _lti.Recursion(F)
        # work in the Schur basis of F: fold Z^-1 into the forcing, Z into the output map
        Z, Zinv = rec.Z, rec.Zinv
        CZ = C @ Z
        dFs = np.matmul(Zinv[None], dF)  # (d, n, n)
        dGs = np.matmul(Zinv[None], dG)  # (d, n, nv)
        Jac = np.empty((self.m, d))
        row = 0
        for e in range(len(self.us)):
            v = self._v(e)
            vT = np.ascontiguousarray(v.T)
            N = v.shape[0]
            xs = rec.trajectory(G, v, x0s[e]).T  # (n, N) predictor states
            xs = np.ascontiguousarray(xs)
            g = max(1, min(d, _SENS_BUDGET // max(n * N, 1)))
            block = Jac[row : row + N * ny]
            for k0 in range(0, d, g):
                ks = slice(k0, min(d, k0 + g))
                m = ks.stop - k0
                # s(0) = dx0; s(t) = F s(t-1) + dF x(t-1) + dG v(t-1), in Schur coordinates
                w = np.empty((n, m, N))
                w[:, :, 0] = Zinv @ dx0[ks, e].T
                for i in range(n):
                    w[i, :, 1:] = dFs[ks, i, :] @ xs[:, :-1] + dGs[ks, i, :] @ vT[:, :-1]
                zs = rec.run_schur(w).reshape(n, m * N)
                # dyhat_k = (C Z)_k z + dH_k x + dJ_k v for each output k, (m, N)
                dy = [(CZ[k] @ zs).reshape(m, N) + dH[ks, k, :] @ xs + dJ[ks, k, :] @ vT for k in range(ny)]
                # residual = W (y - yhat): d residual = -W dyhat; rows ordered (t, output)
                for k in range(ny):
                    rk = sum(self.W[k, j] * dy[j] for j in range(ny) if self.W[k, j] != 0.0)
                    block[k::ny, ks] = -np.asarray(rk).T
            row += N * ny
        return Jac


def pem(
    data: Experiment | Sequence[Experiment],
    init: Any,
    *,
    focus: Focus = "simulation",
    feedthrough: bool | None = None,
    max_iter: int = 50,
    restarts: int = 3,
    tol: float = 1e-6,
    val: Experiment | Sequence[Experiment] | None = None,
) -> IdentifiedModel:
    """Refine a state-space model by minimising its simulation or one-step prediction error.

    Parameters
    ----------
    data : Experiment or sequence of Experiment
        Raw estimation records with the model's channels (its operating point ``u0``, ``y0`` is
        used as it is).
    init : IdentifiedModel or ARXResult
        Start model (e.g. from :func:`sysid.subspace.n4sid` or :func:`sysid.arx.arx`).
    focus : {"simulation", "prediction"}
        Output-error criterion (``K = 0``) or innovations-form criterion (``K`` free).
    feedthrough : bool, optional
        Estimate ``D``; default: only when the start model has a non-zero ``D``.
    max_iter : int
        Largest number of residual evaluations per chart.
    restarts : int
        Largest number of charts (re-centred coordinates).
    tol : float
        Relative tolerance on the cost (``ftol``, ``xtol``, ``gtol`` of the optimiser) and on the
        decrease between charts (default 1e-6: changes of the fit below about 1e-4 points).
    val : Experiment or sequence of Experiment, optional
        Validation records for ``fit["validation"]``.

    Returns
    -------
    IdentifiedModel
        ``method="pem"``; ``provenance["pem"]`` holds the start and final costs, the iterations
        and whether the start was kept.

    Raises
    ------
    IdentificationError
        A start model whose simulation (``focus="simulation"``) or predictor is unstable, more
        parameters than data, or channels that differ from the model's.
    SolverError
        The optimiser failed.
    """
    from sysid.arx import ARXResult

    if isinstance(init, ARXResult):
        init = init.model
    if not isinstance(init, IdentifiedModel):
        raise OptionError(f"init must be an IdentifiedModel or an ARXResult, got {type(init).__name__}")
    if focus not in ("simulation", "prediction"):
        raise OptionError(f"unknown focus {focus!r}; use 'simulation' or 'prediction'")
    max_iter = _lti.check_int("max_iter", max_iter, 1)
    restarts = _lti.check_int("restarts", restarts, 1)
    if not (isinstance(tol, float | int) and 0 < tol < 1):
        raise OptionError(f"tol={tol!r} must be a number in (0, 1)")
    if init.dt <= 0:
        raise OptionError("pem needs a discrete-time start model (dt > 0)")
    prep = _lti.prepare_for(init, data)
    if val is not None:
        _lti.val_records(val, prep)  # checked before the work
    n, nu, ny = init.nx, init.nu, init.ny
    if n == 0:
        raise IdentificationError("the start model has no states; nothing for pem to refine")
    free_d = bool(np.any(init.D != 0.0)) if feedthrough is None else bool(feedthrough)
    free_k = focus == "prediction"
    # scaled units: u~ = u / su, y~ = y / sy
    su, sy = prep.u_rms, prep.y_rms
    us = [u / su for u in prep.u]
    ys = [y / sy for y in prep.y]
    A = init.A.copy()
    B = init.B * su
    C = init.C / sy[:, None]
    D = init.D * su / sy[:, None]
    K = init.K * sy if free_k else np.zeros((n, ny))
    F0 = A - K @ C
    if _lti.spectral_radius(F0) >= 1.0:
        what = "simulation" if focus == "simulation" else "predictor"
        raise IdentificationError(
            f"the start model's {what} is unstable (spectral radius {_lti.spectral_radius(F0):.6g}); "
            "start from a stable model (n4sid(..., stable=True); sysid identify --stable)"
        )
    # balanced coordinates of the part the criterion sees
    if _lti.spectral_radius(A) < 1.0:
        T, Tinv, _ = balance(A, np.hstack([B, K]) if free_k else B, C)
        A, B, C, K = Tinv @ A @ T, Tinv @ B, C @ T, Tinv @ K
    n_exp = len(us)
    par = _Param(n, nu, ny, n_exp, free_d, free_k)
    if focus == "simulation":
        W = np.eye(ny)
    else:
        lam = init.noise_cov / np.outer(sy, sy)
        w, V = np.linalg.eigh(0.5 * (lam + lam.T))
        if w.min() <= 1e-12 * max(w.max(), np.finfo(float).tiny):
            W = np.eye(ny)
        else:
            W = (V / np.sqrt(w)).T
    kstep = None if focus == "simulation" else 1
    x0s = [_lti.estimate_x0(A, B, C, D, K, u, y, kstep) for u, y in zip(us, ys, strict=True)]
    th = par.pack(A, B, C, D, K, x0s)
    prob = _Problem(par, us, ys, W, D, focus)
    r0 = prob.residual(th)
    if r0 is None:
        raise IdentificationError("the start model's predictions are not finite; check the start model")
    d_free = par.size - n * n
    if prob.m <= d_free:
        raise IdentificationError(
            f"pem has {d_free} free parameters but only {prob.m} residuals; use more data or a lower order"
        )
    cost0 = 0.5 * float(r0 @ r0)
    cost = cost0
    nfev = 0
    charts = 0
    status = "start kept"
    for _ in range(restarts):
        P = par.chart(th, D)
        charts += 1
        base = th.copy()
        big = None

        def fun(beta, base=base, P=P):
            nonlocal big
            r = prob.residual(base + P @ beta)
            if r is None:
                # refuse the trial point: a residual larger than the start's
                if big is None:
                    big = np.full(prob.m, np.sqrt(20.0 * cost0 / prob.m) + 1.0)
                return big
            return r

        def jac(beta, base=base, P=P):
            return prob.jacobian(base + P @ beta, P)

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                sol = scipy.optimize.least_squares(
                    fun,
                    np.zeros(P.shape[1]),
                    jac=jac,
                    method="lm",
                    x_scale="jac",
                    ftol=tol,
                    xtol=tol,
                    gtol=tol,
                    max_nfev=max_iter,
                )
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise SolverError(f"the prediction-error search failed ({exc}); try another start model") from None
        nfev += int(sol.nfev)
        th_new = base + P @ sol.x
        r_new = prob.residual(th_new)
        if r_new is None:
            break
        c_new = 0.5 * float(r_new @ r_new)
        if c_new >= cost:
            break
        improved = (cost - c_new) / max(cost, np.finfo(float).tiny)
        th, cost = th_new, c_new
        status = "refined"
        if improved < tol:
            break
    if status == "start kept":
        A1, B1, C1, D1, K1 = A, B, C, D, K
    else:
        A1, B1, C1, D1, K1, _ = par.unpack(th, D)
    # back to data units
    B1 = B1 / su
    C1 = C1 * sy[:, None]
    D1 = D1 * sy[:, None] / su
    K1 = K1 / sy
    # innovations covariance of the criterion's errors
    lam = _lti.prediction_error_sum(A1, B1, C1, D1, K1, prep.u, prep.y, kstep) / sum(prep.lengths)
    info = {
        "focus": focus,
        "status": status,
        "cost_start": cost0,
        "cost_final": cost,
        "nfev": nfev,
        "charts": charts,
        "free_parameters": int(d_free),
        "start_method": init.method,
    }
    options = {
        "focus": focus,
        "feedthrough": free_d,
        "max_iter": max_iter,
        "restarts": restarts,
        "tol": float(tol),
        "start": init.method,
    }
    return _lti.finish(
        A1,
        B1,
        C1,
        D1,
        K1,
        lam,
        prep,
        method="pem",
        orders={"nx": n},
        options=options,
        val=val,
        extra={"pem": info, "start_fit": dict(init.fit)},
    )
