"""Identified models and their file format.

:class:`IdentifiedModel` is the frozen record every identification method returns: the LTI model
as a :class:`control.StateSpace` (with ``dt`` and signal names), the innovations gain ``K``, the
innovations covariance, the initial state and operating point, and how the model was obtained.

The model is in innovations form around an operating point ``(u0, y0)``::

    x[k+1] = A x[k] + B (u[k] - u0) + K e[k]
    y[k]   = C x[k] + D (u[k] - u0) + y0 + e[k],      cov(e) = noise_cov

so simulating it on raw data needs no re-centring by the user. ``dt = 0`` is a continuous-time
model (then ``K`` and ``noise_cov`` may be absent).

File format ``sysid-model/1``: a JSON object with ``A, B, C, D, K, noise_cov`` as nested lists,
``dt``, ``x0``, ``u0``, ``y0``, ``input_names``, ``output_names``, ``state_names``,
``input_units``, ``output_units``, ``method``, ``orders``, ``fit`` and ``provenance``
(:func:`save_model`, :func:`load_model`).
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import control
import numpy as np
from numpy.typing import ArrayLike, NDArray

from sysid._frozen import frozen_statespace
from sysid.data import _freeze, thaw
from sysid.errors import DataError, DimensionError, FileFormatError, OptionError
from sysid.io import MODEL_FORMAT, read_json, write_json

__all__ = [
    "IdentifiedModel",
    "statespace",
    "minimal_realization",
    "tf_to_ss",
    "state_scaling",
    "balance",
    "scale_states",
    "save_model",
    "load_model",
    "load_statespace",
]


def _mat(name: str, a: ArrayLike | None, shape: tuple[int, int]) -> NDArray[np.float64]:
    arr = np.zeros(shape) if a is None else np.array(a, dtype=np.float64, copy=True)
    if arr.size == 0 and 0 in shape:
        arr = np.zeros(shape)
    if arr.ndim == 1 and 1 in shape:
        arr = arr.reshape(shape)
    if arr.shape != shape:
        raise DimensionError(f"{name} has shape {arr.shape} but should be {shape}")
    if not np.all(np.isfinite(arr)):
        raise DimensionError(f"{name} has non-finite entries")
    arr.setflags(write=False)
    return arr


def _vec(name: str, a: ArrayLike | None, n: int) -> NDArray[np.float64]:
    arr = np.zeros(n) if a is None else np.array(a, dtype=np.float64, copy=True).ravel()
    if arr.shape != (n,):
        raise DimensionError(f"{name} has {arr.size} entries but should have {n}")
    arr.setflags(write=False)
    return arr


def statespace(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    D: ArrayLike,
    dt: float,
    *,
    input_names: Sequence[str] | None = None,
    output_names: Sequence[str] | None = None,
    state_names: Sequence[str] | None = None,
    name: str | None = None,
) -> control.StateSpace:
    """A :class:`control.StateSpace` with ``dt`` (0 = continuous) and signal names.

    Default names are ``u0.., y0.., x0..`` as in python-control. Static gains (``nx = 0``) work.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    nx = A.shape[0] if A.size else 0
    B = np.asarray(B, dtype=float).reshape(nx, -1) if nx else np.asarray(B, dtype=float)
    D = np.atleast_2d(np.asarray(D, dtype=float))
    ny, nu = D.shape
    A = A.reshape(nx, nx)
    B = B.reshape(nx, nu)
    C = np.asarray(C, dtype=float).reshape(ny, nx)
    kw: dict[str, Any] = {}
    for key, kind, names, n in (
        ("inputs", "input", input_names, nu),
        ("outputs", "output", output_names, ny),
        ("states", "state", state_names, nx),
    ):
        if names is not None and (n or key != "states"):
            kw[key] = _signal_names(kind, names, n)
    # an explicit name: python-control's automatic 'sys[k]' counts systems made so far, which
    # would make model files depend on what else the process did
    kw["name"] = name if name is not None else "model"
    return control.ss(A, B, C, D, dt, **kw)


def _signal_names(kind: str, names: Sequence[str], n: int) -> list[str]:
    """``names`` as a list of ``n`` distinct non-empty strings, else :class:`DataError`.

    python-control would merge repeated names into one signal (an 8-state model with eight states
    named ``a`` has one state ``a`` to every name-based lookup), so they are refused here.
    """
    if isinstance(names, str) or not isinstance(names, Sequence):
        raise DataError(f"{kind} names must be a list of strings, got {names!r}")
    out = list(names)
    if len(out) != n:
        raise DataError(f"{len(out)} {kind} names for {n} {kind}s; give one name per {kind}")
    bad = [x for x in out if not isinstance(x, str) or not x.strip()]
    if bad:
        raise DataError(f"{kind} names must be non-empty strings, got {bad[0]!r}; name every {kind}")
    dup = sorted({x for x in out if out.count(x) > 1})
    if dup:
        raise DataError(f"{kind} name(s) {dup} appear more than once; give each {kind} its own name")
    return out


def _reachable_basis(A: NDArray[np.float64], B: NDArray[np.float64], rtol: float) -> NDArray[np.float64]:
    """Orthonormal basis (n, r) of the reachable subspace span{B, AB, A^2 B, ...}.

    Block Krylov iteration with full reorthogonalisation; the rank of each new block is decided by
    its singular values against ``rtol * ||[A B]||`` (the orthogonal staircase idea of Van Dooren,
    "The generalized eigenstructure problem in linear system theory", IEEE TAC 26(1), 1981).
    """
    n = A.shape[0]
    scale = max(float(np.linalg.norm(np.hstack([A, B]), 2)), np.finfo(float).tiny)

    def orth(M: NDArray[np.float64]) -> NDArray[np.float64]:
        if M.size == 0:
            return np.zeros((n, 0))
        U, sv, _ = np.linalg.svd(M, full_matrices=False)
        return U[:, sv > rtol * scale]

    basis = orth(B)
    block = basis
    while 0 < block.shape[1] and basis.shape[1] < n:
        W = A @ block
        for _ in range(2):  # twice is enough (Giraud et al., Numer. Math. 101, 2005)
            W = W - basis @ (basis.T @ W)
        block = orth(W)
        basis = np.hstack([basis, block])
    return basis[:, :n]


def state_scaling(A: ArrayLike) -> NDArray[np.float64]:
    """Diagonal scaling ``s`` (powers of 2) with ``diag(1/s) A diag(s)`` balanced, shape (n,).

    LAPACK ``dgebal`` without permutation (:func:`scipy.linalg.matrix_balance`): an exact
    similarity, so eigenvalues, frequency responses, Gramian-based quantities and Riccati
    solutions transform exactly under it. A physical model whose states span many units (Pa beside
    m and rad/s) is otherwise badly scaled for every eigen-, Schur- and Riccati solver; each
    numerical routine of the workbench that takes such a model works on ``scale_states(...)`` of it.
    """
    return balance(A)[1]


def balance(A: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(diag(1/s) A diag(s), s)``: ``A`` balanced by its :func:`state_scaling` ``s``, and ``s``.

    LAPACK ``dgebal`` without permutation (:func:`scipy.linalg.matrix_balance`); the scaling is by
    powers of 2, so the balanced matrix is exact. For the matrix alone; a model's ``B`` and ``C``
    go with it through :func:`scale_states`.
    """
    import scipy.linalg

    A = np.asarray(A, dtype=float)
    if A.shape[0] == 0:
        return A.copy(), np.ones(0)
    s = np.asarray(scipy.linalg.matrix_balance(A, permute=False, separate=True)[1][0], dtype=float)
    return A * (s[None, :] / s[:, None]), s


def scale_states(
    s: NDArray[np.float64], A: ArrayLike, B: ArrayLike, C: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``(diag(1/s) A diag(s), diag(1/s) B, C diag(s))``: the model in the states ``xb = x / s``."""
    A, B, C = (np.asarray(m, dtype=float) for m in (A, B, C))
    return A * (s[None, :] / s[:, None]), B / s[:, None], C * s[None, :]


def minimal_realization(sys: control.StateSpace, *, rtol: float = 1e-12) -> control.StateSpace:
    """The reachable and observable part of a state-space model (a Kalman decomposition).

    The workbench's own replacement for :func:`control.minreal`, which needs slycot for a
    state-space model: the model is balanced (:func:`scipy.linalg.matrix_balance`, so that mixed
    units do not decide the ranks), its reachable subspace is found by an orthonormal block Krylov
    iteration, then the observable part of that by the same on the dual ``(A^T, C^T)``. States are
    renamed ``x1..xr`` when some are removed; inputs, outputs and ``dt`` are kept.

    Parameters
    ----------
    sys : control.StateSpace
    rtol : float
        Relative rank tolerance of the Krylov blocks (against ``||[A B]||`` of the balanced model,
        unit-norm channels). Small by default: it removes modes that are structurally hidden (an
        angle no output sees, a channel's exactly cancelled pole), where the rank drop is exact to
        rounding, and keeps nearly hidden ones -- a non-minimal realisation is harmless to a
        controller design, a wrongly removed mode is not (a tf2ss realisation of a controller with
        a double integrator loses it at 1e-9).
    """
    A = np.asarray(sys.A, dtype=float)
    n = A.shape[0]
    if n == 0:
        return sys
    B, C, D = (np.asarray(m, dtype=float) for m in (sys.B, sys.C, sys.D))
    sc = state_scaling(A)
    Ab, Bb, Cb = scale_states(sc, A, B, C)
    # the ranks are decided on unit-norm input columns and output rows (scaling a channel changes
    # neither reachability nor observability, but a 1e-2 input beside a 1e2 one would hide modes)
    bn = np.linalg.norm(Bb, axis=0)
    cn = np.linalg.norm(Cb, axis=1)
    bn[bn == 0] = 1.0
    cn[cn == 0] = 1.0
    V = _reachable_basis(Ab, Bb / bn, rtol)
    Ar, Br, Cr = V.T @ Ab @ V, V.T @ Bb, Cb @ V
    W = _reachable_basis(Ar.T, (Cr / cn[:, None]).T, rtol)
    Am, Bm, Cm = W.T @ Ar @ W, W.T @ Br, Cr @ W
    if Am.shape[0] == n:
        return sys
    return statespace(Am, Bm, Cm, D, sys.dt, input_names=sys.input_labels, output_names=sys.output_labels,
                      name=sys.name)


def _trim_leading(c: NDArray[np.float64], rtol: float) -> NDArray[np.float64]:
    """Drop leading polynomial coefficients that are rounding residue (below ``rtol`` of the largest)."""
    c = np.atleast_1d(np.asarray(c, dtype=float))
    big = float(np.max(np.abs(c))) if c.size else 0.0
    k = 0
    while k < c.size - 1 and abs(c[k]) <= rtol * big:
        k += 1
    return c[k:]


def tf_to_ss(tf: control.TransferFunction, *, rtol: float = 1e-12) -> control.StateSpace:
    """A state-space realisation of a (MIMO) transfer function, without slycot.

    python-control converts a MIMO transfer function only through slycot (``TD04AD``), and refuses
    an element whose numerator has a leading coefficient of rounding size (``1e-18 s^5`` over a
    quartic: "non-proper"). Here each element's leading coefficients below ``rtol`` of its largest
    are dropped, each element is realised by :func:`scipy.signal.tf2ss` (controllable canonical
    form), the elements are stacked (a block per input column, outputs summed), and the result is
    reduced by :func:`minimal_realization`. ``dt`` and the signal names are kept.
    """
    import scipy.signal

    ny, nu = tf.noutputs, tf.ninputs
    blocks: list[tuple[int, int, NDArray[np.float64], ...]] = []
    for i in range(ny):
        for j in range(nu):
            num = _trim_leading(tf.num[i][j], rtol)
            den = _trim_leading(tf.den[i][j], rtol)
            if num.size > den.size:
                raise DimensionError(f"element ({i}, {j}) of the transfer function is improper; it has no realisation")
            if not np.any(num):
                blocks.append((i, j, np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1))))
                continue
            a, b, c, d = scipy.signal.tf2ss(num, den)
            blocks.append((i, j, a, b, c, d))
    n = sum(blk[2].shape[0] for blk in blocks)
    A, B, C, D = np.zeros((n, n)), np.zeros((n, nu)), np.zeros((ny, n)), np.zeros((ny, nu))
    k = 0
    for i, j, a, b, c, d in blocks:
        m = a.shape[0]
        A[k : k + m, k : k + m] = a
        B[k : k + m, j] = b[:, 0]
        C[i, k : k + m] = c[0]
        D[i, j] += d[0, 0]
        k += m
    dt = tf.dt if tf.dt is not None else 0
    sys = statespace(A, B, C, D, dt, input_names=tf.input_labels, output_names=tf.output_labels)
    return minimal_realization(sys)


@dataclass(frozen=True, slots=True, eq=False)
class IdentifiedModel:
    """A linear model with its noise model, operating point and provenance.

    Parameters
    ----------
    sys : control.StateSpace
        ``(A, B, C, D)`` with ``dt`` (0: continuous) and names (``sys.input_labels``,
        ``sys.output_labels``, ``sys.state_labels``).
    K : ndarray, shape (nx, ny), optional
        Innovations (steady-state Kalman) gain. Zero for an output-error model.
    noise_cov : ndarray, shape (ny, ny), optional
        Covariance of the innovations ``e`` [output units squared].
    x0 : ndarray, shape (nx,), optional
        Initial state of the estimation record.
    u0, y0 : ndarray, shape (nu,) and (ny,), optional
        Operating point: the model maps ``u - u0`` to ``y - y0``.
    input_units, output_units : tuple of str
    method : str
        ``"arx"``, ``"n4sid"``, ``"moesp"``, ``"cva"``, ``"pem"``, ``"linearize"``, ...
    orders : mapping
        E.g. ``{"nx": 4}`` or ``{"na": 2, "nb": 2, "nk": 1}``.
    fit : mapping
        Fit figures, e.g. ``{"estimation": {"y1": 97.2}, "validation": {...}}``.
    provenance : mapping
        Where the data came from, options, package version, warnings.
    """

    sys: control.StateSpace
    K: NDArray[np.float64] | None = None
    noise_cov: NDArray[np.float64] | None = None
    x0: NDArray[np.float64] | None = None
    u0: NDArray[np.float64] | None = None
    y0: NDArray[np.float64] | None = None
    input_units: tuple[str, ...] = ()
    output_units: tuple[str, ...] = ()
    method: str = ""
    orders: Mapping[str, Any] = field(default_factory=dict)
    fit: Mapping[str, Any] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if not isinstance(self.sys, control.StateSpace):
            raise DimensionError(f"sys must be a control.StateSpace, got {type(self.sys).__name__}")
        if self.sys.dt is True:
            raise DataError("the model's dt is True (discrete, unspecified sample time); give a numeric dt in seconds")
        for name in ("A", "B", "C", "D"):
            if not np.all(np.isfinite(np.asarray(getattr(self.sys, name), dtype=float))):
                raise DataError(f"the model's {name} matrix has non-finite entries; re-identify or repair the model")
        set_(self, "sys", frozen_statespace(self.sys))
        nx, nu, ny = self.nx, self.nu, self.ny
        set_(self, "K", _mat("K", self.K, (nx, ny)))
        set_(self, "noise_cov", _mat("noise_cov", self.noise_cov, (ny, ny)))
        Sig = self.noise_cov
        scale = max(float(np.max(np.abs(Sig))), np.finfo(float).tiny) if ny else 1.0
        if ny and (not np.allclose(Sig, Sig.T, rtol=0.0, atol=1e-8 * scale)
                   or np.min(np.linalg.eigvalsh(0.5 * (Sig + Sig.T))) < -1e-10 * scale):  # fmt: skip
            raise DataError(
                "noise_cov is not a covariance (it must be symmetric positive semidefinite); re-identify the "
                "model or correct the matrix"
            )
        set_(self, "x0", _vec("x0", self.x0, nx))
        set_(self, "u0", _vec("u0", self.u0, nu))
        set_(self, "y0", _vec("y0", self.y0, ny))
        iu = tuple(self.input_units) if self.input_units else ("",) * nu
        ou = tuple(self.output_units) if self.output_units else ("",) * ny
        if len(iu) != nu or len(ou) != ny:
            raise DimensionError(f"{len(iu)} input and {len(ou)} output units given for a {ny}x{nu} model")
        set_(self, "input_units", iu)
        set_(self, "output_units", ou)
        for key in ("orders", "fit", "provenance"):
            set_(self, key, _freeze(getattr(self, key)))

    @property
    def nx(self) -> int:
        """Number of states."""
        return int(self.sys.nstates)

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return int(self.sys.ninputs)

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return int(self.sys.noutputs)

    @property
    def dt(self) -> float:
        """Sample time [s]; 0 for continuous time."""
        dt = self.sys.dt
        return 0.0 if dt is None else float(dt)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(self.sys.input_labels)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(self.sys.output_labels)

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(self.sys.state_labels)

    @property
    def A(self) -> NDArray[np.float64]:
        return np.asarray(self.sys.A)

    @property
    def B(self) -> NDArray[np.float64]:
        return np.asarray(self.sys.B)

    @property
    def C(self) -> NDArray[np.float64]:
        return np.asarray(self.sys.C)

    @property
    def D(self) -> NDArray[np.float64]:
        return np.asarray(self.sys.D)

    @property
    def poles(self) -> NDArray[np.complex128]:
        """Eigenvalues of ``A``."""
        return np.linalg.eigvals(self.A) if self.nx else np.zeros(0, dtype=complex)

    def is_stable(self, margin: float = 0.0) -> bool:
        """All poles inside the unit circle (discrete) or left half plane (continuous), by ``margin``."""
        p = self.poles
        if self.dt > 0:
            return bool(np.all(np.abs(p) < 1.0 - margin))
        return bool(np.all(p.real < -margin))

    def __repr__(self) -> str:
        """A one-line summary (the matrices and the provenance are attributes): method, orders,
        channels, sample time, stability and the fits."""
        orders = ", ".join(f"{k}={v}" for k, v in dict(self.orders).items() if k != "nx")
        fits = {k: {o: round(float(x), 2) for o, x in v.items()} for k, v in dict(self.fit).items()
                if isinstance(v, Mapping) and k in ("estimation", "validation")}  # fmt: skip
        return (
            f"IdentifiedModel(method={self.method!r}, nx={self.nx}{', ' + orders if orders else ''}, "
            f"inputs={list(self.input_names)}, outputs={list(self.output_names)}, dt={self.dt:g}, "
            f"stable={self.is_stable()}{', fit=' + repr(fits) if fits else ''})"
        )

    def to_statespace(self) -> control.StateSpace:
        """The deterministic part ``(A, B, C, D)`` as a :class:`control.StateSpace` (names, ``dt``)."""
        return self.sys

    def replace(self, **changes: Any) -> IdentifiedModel:
        """A copy with some fields changed (validated again)."""
        fields = {k: getattr(self, k) for k in self.__slots__ if not k.startswith("_")}
        fields.update(changes)
        for key in ("orders", "fit", "provenance"):
            fields[key] = thaw(fields[key])
        return IdentifiedModel(**fields)

    def to_dict(self) -> dict[str, Any]:
        """The ``sysid-model/1`` JSON object."""
        return {
            "format": MODEL_FORMAT,
            "dt": self.dt,
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "D": self.D.tolist(),
            "K": self.K.tolist(),  # type: ignore[union-attr]
            "noise_cov": self.noise_cov.tolist(),  # type: ignore[union-attr]
            "x0": self.x0.tolist(),  # type: ignore[union-attr]
            "u0": self.u0.tolist(),  # type: ignore[union-attr]
            "y0": self.y0.tolist(),  # type: ignore[union-attr]
            "input_names": list(self.input_names),
            "output_names": list(self.output_names),
            "state_names": list(self.state_names),
            "input_units": list(self.input_units),
            "output_units": list(self.output_units),
            "method": self.method,
            "orders": thaw(self.orders),
            "fit": thaw(self.fit),
            "provenance": thaw(self.provenance),
            "name": None if re.fullmatch(r"sys\[\d+\]", str(self.sys.name)) else self.sys.name,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, source: str = "model") -> IdentifiedModel:
        """Inverse of :meth:`to_dict`; raises :class:`FileFormatError` on a malformed object."""
        if d.get("format") != MODEL_FORMAT:
            raise FileFormatError(f"{source} has format {d.get('format')!r}, expected {MODEL_FORMAT!r}")
        missing = [k for k in ("dt", "A", "B", "C", "D", "input_names", "output_names") if k not in d]
        if missing:
            raise FileFormatError(f"{source} lacks the field(s) {missing}")
        dt = d["dt"]
        if isinstance(dt, bool) or not isinstance(dt, int | float) or not (dt >= 0 and np.isfinite(dt)):
            raise FileFormatError(f"{source}: dt={dt!r} must be a number >= 0 (seconds; 0 for continuous time)")
        try:
            A = np.array(d["A"], dtype=float)
            nx = A.shape[0] if A.ndim == 2 else 0
            nu, ny = len(d["input_names"]), len(d["output_names"])
            sys = statespace(
                A.reshape(nx, nx),
                np.array(d["B"], dtype=float).reshape(nx, nu),
                np.array(d["C"], dtype=float).reshape(ny, nx),
                np.array(d["D"], dtype=float).reshape(ny, nu),
                float(d["dt"]),
                input_names=d["input_names"],
                output_names=d["output_names"],
                state_names=d.get("state_names") or None,
                name=d.get("name"),
            )
            return cls(
                sys=sys,
                K=d.get("K"),
                noise_cov=d.get("noise_cov"),
                x0=d.get("x0"),
                u0=d.get("u0"),
                y0=d.get("y0"),
                input_units=tuple(d.get("input_units", ())),
                output_units=tuple(d.get("output_units", ())),
                method=str(d.get("method", "")),
                orders=d.get("orders", {}),
                fit=d.get("fit", {}),
                provenance=d.get("provenance", {}),
            )
        except DataError as exc:
            raise FileFormatError(f"{source}: {exc}") from None
        except (ValueError, TypeError) as exc:
            raise FileFormatError(
                f"{source} has matrices of inconsistent shapes or non-numeric entries ({exc})"
            ) from None


def save_model(
    model: IdentifiedModel | control.StateSpace, path: str | os.PathLike[str], *, overwrite: bool = False
) -> Path:
    """Write a model as ``sysid-model/1`` JSON, atomically. A bare StateSpace is wrapped first.

    Parameters
    ----------
    model : IdentifiedModel or control.StateSpace
        A result object that carries a model (``ARXResult``, ``Reduction``, ...) is refused with
        the attribute to pass instead.
    path : str or path-like
        The ``.json`` file to write.
    overwrite : bool
        Replace an existing file (otherwise :class:`~sysid.errors.OutputExistsError`).

    Returns
    -------
    Path
    """
    if isinstance(model, control.StateSpace):
        model = IdentifiedModel(sys=model)
    if not isinstance(model, IdentifiedModel):
        hint = next((f"; pass its .{a}" for a in ("model", "sys") if hasattr(model, a)), "")
        kind = type(model).__name__
        raise OptionError(f"save_model needs an IdentifiedModel or a control.StateSpace, got {kind}{hint}")
    p = Path(path)
    write_json(p, model.to_dict(), overwrite=overwrite)
    return p


def load_model(path: str | os.PathLike[str]) -> IdentifiedModel:
    """Read a ``sysid-model/1`` JSON file into an :class:`IdentifiedModel`.

    Raises
    ------
    FileFormatError
        The file is missing, not JSON, or not a valid ``sysid-model/1`` object.
    """
    p = Path(path)
    return IdentifiedModel.from_dict(read_json(p, what="model file"), source=str(p))


def load_statespace(path: str | os.PathLike[str]) -> control.StateSpace:
    """Read a model file and return its :class:`control.StateSpace` (names and ``dt`` intact)."""
    return load_model(path).sys
