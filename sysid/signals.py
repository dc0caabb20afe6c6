"""Excitation signals, in the spirit of MATLAB's ``idinput``.

Every generator returns a float64 array of shape ``(N, nu)`` (time-first) and is reproducible:
random generators take ``seed`` (an int, default 0, or a :class:`numpy.random.Generator`; never
the operating system's entropy), deterministic ones need none. Frequencies given as ``band`` are
fractions of the Nyquist frequency, as in ``idinput``:
``band=(0, 0.2)`` keeps ``0 <= f <= 0.2 * fs/2``; sine and chirp take physical frequencies [Hz]
with the sample time ``dt`` [s].

========================  =================================================================
:func:`prbs`              maximum-length binary sequence (LFSR), clock period, several channels
:func:`rbs`               random binary signal with a switching probability
:func:`gaussian`          band-limited random Gaussian noise
:func:`steps`             staircase of random levels with random hold times
:func:`sine`              sum of given sines
:func:`multisine`         periodic multisine; Schroeder, random or minimised-crest-factor phases
:func:`chirp`             swept sine (linear, logarithmic, quadratic)
========================  =================================================================

References
----------
.. [1] S. W. Golomb, *Shift Register Sequences*, 1967 (m-sequences: balance and two-valued
   autocorrelation, ch. III).
.. [2] M. R. Schroeder, "Synthesis of low-peak-factor signals and binary sequences with low
   autocorrelation", IEEE Trans. Inf. Theory 16(1), 1970, eq. (12).
.. [3] E. Van der Ouderaa, J. Schoukens, J. Renneboog, "Peak factor minimization using a
   time-frequency domain swapping algorithm", IEEE Trans. Instrum. Meas. 37(1), 1988.
.. [4] R. Pintelon, J. Schoukens, *System Identification: A Frequency Domain Approach*, 2nd ed.,
   2012, sec. 5.2 (multisines, crest factor).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
import scipy.signal
from numpy.typing import NDArray

from sysid.errors import OptionError

__all__ = [
    "SIGNAL_KINDS",
    "primitive_polynomials",
    "mseq",
    "prbs",
    "rbs",
    "gaussian",
    "steps",
    "sine",
    "multisine",
    "chirp",
    "crest_factor",
]

SIGNAL_KINDS = ("prbs", "rbs", "gaussian", "steps", "sine", "multisine", "chirp")

Seed = int | np.random.Generator


def _rng(seed: Seed) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if not isinstance(seed, int | np.integer) or isinstance(seed, bool) or seed < 0:
        raise OptionError(f"seed {seed!r} must be a non-negative integer or a numpy Generator")
    return np.random.default_rng(seed)


def _check_n(N: int, nu: int = 1) -> None:
    if not isinstance(N, int | np.integer) or isinstance(N, bool) or N < 2:
        raise OptionError(f"N={N!r} samples must be an integer >= 2")
    if not isinstance(nu, int | np.integer) or isinstance(nu, bool) or nu < 1:
        raise OptionError(f"nu={nu!r} channels must be an integer >= 1")


def _levels(x: NDArray[np.float64], levels: tuple[float, float]) -> NDArray[np.float64]:
    """Map a signal in [-1, 1] linearly onto [lo, hi]."""
    lo, hi = _check_levels(levels)
    return lo + (hi - lo) * (x + 1.0) / 2.0


def _check_levels(levels: Sequence[float]) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in levels)
    except (TypeError, ValueError):
        raise OptionError(f"levels {levels!r} must be two numbers (low, high)") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise OptionError(f"levels {levels!r} must be finite with low < high")
    return lo, hi


def _check_band(band: Sequence[float]) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in band)
    except (TypeError, ValueError):
        raise OptionError(f"band {band!r} must be two fractions of Nyquist (low, high)") from None
    if not (0.0 <= lo < hi <= 1.0):
        raise OptionError(f"band {band!r} must satisfy 0 <= low < high <= 1 (fractions of the Nyquist frequency)")
    return lo, hi


# ---------------------------------------------------------------------------------------------
# maximum-length sequences
# ---------------------------------------------------------------------------------------------
def _factorize(n: int) -> list[int]:
    out, p = [], 2
    while p * p <= n:
        if n % p == 0:
            out.append(p)
            while n % p == 0:
                n //= p
        p += 1
    if n > 1:
        out.append(n)
    return out


def _polymulmod(a: int, b: int, poly: int, deg: int) -> int:
    """Product of two GF(2) polynomials (bit vectors) modulo ``poly`` of degree ``deg``."""
    r = 0
    while b:
        if b & 1:
            r ^= a
        b >>= 1
        a <<= 1
        if a >> deg & 1:
            a ^= poly
    return r


def _xpow(e: int, poly: int, deg: int) -> int:
    """x**e mod poly over GF(2)."""
    result, base = 1, 2
    while e:
        if e & 1:
            result = _polymulmod(result, base, poly, deg)
        base = _polymulmod(base, base, poly, deg)
        e >>= 1
    return result


def _is_primitive(poly: int, deg: int) -> bool:
    """A degree-``deg`` polynomial is primitive iff x has multiplicative order 2**deg - 1 mod poly."""
    period = (1 << deg) - 1
    if _xpow(period, poly, deg) != 1:
        return False
    return all(_xpow(period // q, poly, deg) != 1 for q in _factorize(period))


@functools.lru_cache(maxsize=64)
def primitive_polynomials(order: int, count: int = 1) -> tuple[int, ...]:
    """The first ``count`` primitive polynomials of degree ``order`` over GF(2), as bit masks.

    Bit ``i`` is the coefficient of ``x**i``; bits 0 and ``order`` are always set. Candidates are
    enumerated by increasing number of terms (trinomials first) and then by value, so the result is
    deterministic. Primitivity is tested exactly: ``x`` must have order ``2**order - 1`` modulo the
    polynomial (Golomb [1]_, ch. III).
    """
    if not isinstance(order, int) or not (2 <= order <= 32):
        raise OptionError(f"PRBS register length {order!r} must be an integer in 2..32")
    found: list[int] = []
    top = (1 << order) | 1
    middle_bits = list(range(1, order))
    # trinomials, then pentanomials, then heptanomials (odd weight is needed: even weight has root 1)
    for k in (1, 3, 5):
        if k > len(middle_bits):
            break
        from itertools import combinations

        for combo in combinations(middle_bits, k):
            poly = top
            for b in combo:
                poly |= 1 << b
            if _is_primitive(poly, order):
                found.append(poly)
                if len(found) == count:
                    return tuple(found)
    if not found:  # pragma: no cover - every degree has a primitive polynomial of weight <= 5 up to 32
        raise OptionError(f"no primitive polynomial of degree {order} found")
    return tuple(found)


def mseq(order: int, *, poly: int | None = None, state: int = 1) -> NDArray[np.int8]:
    """One period (``2**order - 1`` samples) of a maximum-length sequence of 0/1 values.

    The sequence obeys the linear recurrence of the primitive polynomial
    ``p(x) = x**n + sum_i c_i x**i + 1``: ``s[k + n] = xor_i c_i s[k + i]`` (Golomb [1]_). It is
    generated in vectorised blocks as long as the smallest gap between recurrence taps.

    Parameters
    ----------
    order : int
        Register length ``n`` (2..32).
    poly : int, optional
        Primitive polynomial as a bit mask; default the first from :func:`primitive_polynomials`.
    state : int
        Initial register contents (non-zero, ``< 2**order``): selects the phase of the sequence.
    """
    if poly is None:
        poly = primitive_polynomials(order)[0]
    period = (1 << order) - 1
    if not (0 < state <= period):
        raise OptionError(f"LFSR state {state} must be in 1..{period}")
    taps = [i for i in range(order) if poly >> i & 1]  # s[k+n] = xor over i in taps of s[k+i]
    s = np.empty(period + order, dtype=np.int8)
    s[:order] = [(state >> i) & 1 for i in range(order)]
    block = order - max(taps)  # s[k+n] only depends on samples at least `block` steps back
    k = 0
    while k < period:
        m = min(block, period - k)
        acc = np.zeros(m, dtype=np.int8)
        for i in taps:
            acc ^= s[k + i : k + i + m]
        s[k + order : k + order + m] = acc
        k += m
    return s[:period]


def prbs(
    N: int,
    nu: int = 1,
    *,
    order: int | None = None,
    clock: int = 1,
    band: tuple[float, float] | None = None,
    levels: tuple[float, float] = (-1.0, 1.0),
    channels: Literal["shifted", "independent"] = "shifted",
    seed: Seed = 0,
) -> NDArray[np.float64]:
    """Pseudo-random binary sequence from a maximum-length LFSR.

    Each period of ``P = 2**order - 1`` bits has ``2**(order-1)`` samples at the high level and one
    fewer at the low level, and its periodic autocorrelation (levels ±1) is 1 at lag 0 and
    ``-1/P`` elsewhere. Useful power extends to about ``0.44/clock`` of the sample rate.

    Parameters
    ----------
    N : int
        Number of samples.
    nu : int
        Number of channels.
    order : int, optional
        Register length. Default: the smallest with ``P * clock >= N`` (one period covers the
        record); give it explicitly to have several periods.
    clock : int
        Samples per bit (the clock period in samples, >= 1).
    band : (0, B), optional
        ``idinput``'s alternative to ``clock``: ``clock = round(1/B)``.
    levels : (low, high)
        The two levels.
    channels : {"shifted", "independent"}
        ``"shifted"``: channel ``j`` is the same sequence delayed by ``j*floor(P/nu)`` bits (the
        channels are uncorrelated over a period). ``"independent"``: each channel has its own
        primitive polynomial and a start state drawn from ``seed``.
    seed : int or Generator, optional
        Only used with ``channels="independent"``.

    Returns
    -------
    ndarray, shape (N, nu)
    """
    _check_n(N, nu)
    if band is not None:
        lo, hi = _check_band(band)
        if lo != 0.0:
            raise OptionError("a PRBS band must start at 0: band=(0, B) with clock period 1/B samples")
        clock = max(1, round(1.0 / hi))
    if not isinstance(clock, int | np.integer) or clock < 1:
        raise OptionError(f"clock={clock!r} must be an integer number of samples >= 1")
    bits_needed = math.ceil(N / clock)
    if order is None:
        order = max(2, math.ceil(math.log2(bits_needed + 1)))
        if order > 32:
            raise OptionError(f"{N} samples at clock {clock} need a register longer than 32 bits")
    period = (1 << order) - 1
    if channels == "shifted":
        base = mseq(order)
        shift = period // nu
        if nu > 1 and shift == 0:
            raise OptionError(f"a register of {order} bits cannot give {nu} shifted channels; use a longer one")
        seqs = [np.roll(base, j * shift) for j in range(nu)]
    elif channels == "independent":
        rng = _rng(seed)
        polys = primitive_polynomials(order, nu)
        if len(polys) < nu:
            raise OptionError(f"only {len(polys)} primitive polynomials of degree {order}; use channels='shifted'")
        seqs = [mseq(order, poly=p, state=int(rng.integers(1, period + 1))) for p in polys]
    else:
        raise OptionError(f"unknown channels={channels!r}; use 'shifted' or 'independent'")
    reps = math.ceil(bits_needed / period)
    out = np.empty((N, nu))
    for j, s in enumerate(seqs):
        bits = np.tile(s, reps)[:bits_needed]
        out[:, j] = np.repeat(2.0 * bits - 1.0, clock)[:N]
    return _levels(out, levels)


def rbs(
    N: int,
    nu: int = 1,
    *,
    p_switch: float = 0.5,
    levels: tuple[float, float] = (-1.0, 1.0),
    seed: Seed = 0,
) -> NDArray[np.float64]:
    """Random binary signal: at each sample the level flips with probability ``p_switch``.

    The mean hold time is ``1/p_switch`` samples; the spectrum is that of a first-order
    (telegraph) process, half power near ``p_switch/pi`` of the sample rate.

    Parameters
    ----------
    N : int
        Number of samples.
    nu : int
        Number of channels (independent of one another).
    p_switch : float
        Probability in (0, 1] that the level flips at a sample (1: it alternates every sample).
    levels : (low, high)
        The two levels.
    seed : int or Generator, optional
        Draws the start level of each channel and the switching instants.

    Returns
    -------
    ndarray, shape (N, nu)
    """
    _check_n(N, nu)
    if not (0.0 < p_switch <= 1.0):
        raise OptionError(f"p_switch={p_switch} must be in (0, 1]")
    rng = _rng(seed)
    flips = rng.random((N, nu)) < p_switch
    flips[0] = rng.random(nu) < 0.5  # random start level
    x = np.where(np.cumsum(flips, axis=0) % 2 == 0, -1.0, 1.0)
    return _levels(x, levels)


def _band_mask(M: int, band: tuple[float, float]) -> NDArray[np.bool_]:
    f = np.fft.rfftfreq(M) * 2.0  # fractions of Nyquist
    lo, hi = band
    return (f >= lo) & (f <= hi) & (f > 0)


def gaussian(
    N: int,
    nu: int = 1,
    *,
    band: tuple[float, float] = (0.0, 1.0),
    std: float = 1.0,
    mean: float = 0.0,
    seed: Seed = 0,
) -> NDArray[np.float64]:
    """Band-limited Gaussian noise: white noise with its DFT set to zero outside ``band``.

    The result is scaled to the requested sample standard deviation per channel.

    Parameters
    ----------
    N : int
        Number of samples.
    nu : int
        Number of channels (independent of one another).
    band : (low, high)
        Pass band as fractions of the Nyquist frequency, ``0 <= low < high <= 1``, on the DFT bins
        of the whole record (the zero-frequency bin is always removed; ``mean`` sets the mean).
        Default: the whole band (white noise).
    std : float
        Standard deviation of each channel over the record (> 0).
    mean : float
        Mean of each channel over the record.
    seed : int or Generator, optional

    Returns
    -------
    ndarray, shape (N, nu)
    """
    _check_n(N, nu)
    lo, hi = _check_band(band)
    if not (std > 0 and math.isfinite(std)):
        raise OptionError(f"std={std} must be positive and finite")
    rng = _rng(seed)
    w = rng.standard_normal((N, nu))
    W = np.fft.rfft(w, axis=0)
    W[~_band_mask(N, (lo, hi))] = 0.0
    x = np.fft.irfft(W, n=N, axis=0)
    s = x.std(axis=0)
    if np.any(s == 0):
        raise OptionError(f"band {band} holds no frequency bin for N={N}; widen it")
    return mean + std * (x - x.mean(axis=0)) / s


def steps(
    N: int,
    nu: int = 1,
    *,
    levels: tuple[float, float] = (-1.0, 1.0),
    hold: tuple[int, int] = (10, 100),
    n_levels: int | None = None,
    seed: Seed = 0,
) -> NDArray[np.float64]:
    """Staircase: random levels held for random times.

    Parameters
    ----------
    N : int
        Number of samples.
    nu : int
        Number of channels (independent of one another).
    levels : (low, high)
        Bounds of the levels.
    hold : (min, max)
        Bounds of the hold time [samples], inclusive.
    n_levels : int, optional
        Draw from this many equally spaced levels (``>= 2``, both bounds included) instead of
        uniformly in the bounds.
    seed : int or Generator, optional
        Draws the hold times and the levels.

    Returns
    -------
    ndarray, shape (N, nu)
        The last hold of each channel is cut at ``N``.
    """
    _check_n(N, nu)
    lo, hi = _check_levels(levels)
    try:
        hmin, hmax = (int(h) for h in hold)
    except (TypeError, ValueError):
        raise OptionError(f"hold {hold!r} must be two integers (min, max) samples") from None
    if not (1 <= hmin <= hmax):
        raise OptionError(f"hold {hold!r} must satisfy 1 <= min <= max")
    if n_levels is not None and n_levels < 2:
        raise OptionError(f"n_levels={n_levels} must be >= 2")
    rng = _rng(seed)
    out = np.empty((N, nu))
    for j in range(nu):
        k = 0
        while k < N:
            h = int(rng.integers(hmin, hmax + 1))
            if n_levels is None:
                v = rng.uniform(lo, hi)
            else:
                v = lo + (hi - lo) * int(rng.integers(0, n_levels)) / (n_levels - 1)
            out[k : k + h, j] = v
            k += h
    return out


def sine(
    N: int,
    dt: float,
    freqs: Sequence[float] | float,
    *,
    amplitudes: Sequence[float] | float = 1.0,
    phases: Sequence[float] | float = 0.0,
    offset: float = 0.0,
) -> NDArray[np.float64]:
    """A sum of sines ``offset + sum_i a_i sin(2 pi f_i t + phi_i)``, one channel, shape (N, 1).

    Parameters
    ----------
    N : int
        Number of samples, at ``t = 0, dt, ..., (N - 1) dt``.
    dt : float
        Sample time [s].
    freqs : float or sequence of float
        Frequencies [Hz], each below the Nyquist frequency ``1/(2 dt)``.
    amplitudes : float or sequence of float
        Amplitude ``a_i`` of each sine (one value for all of them).
    phases : float or sequence of float
        Phase ``phi_i`` [rad] of each sine at ``t = 0`` (one value for all of them).
    offset : float
        Constant added to the sum.

    Returns
    -------
    ndarray, shape (N, 1)
    """
    _check_n(N)
    if not (dt > 0 and math.isfinite(dt)):
        raise OptionError(f"dt={dt} must be a positive sample time")
    f = np.atleast_1d(np.asarray(freqs, dtype=float))
    a = np.broadcast_to(np.asarray(amplitudes, dtype=float), f.shape)
    ph = np.broadcast_to(np.asarray(phases, dtype=float), f.shape)
    if np.any(f < 0) or np.any(f >= 0.5 / dt):
        raise OptionError(f"sine frequencies {f.tolist()} Hz must be in [0, {0.5 / dt:g}) (below Nyquist)")
    t = dt * np.arange(N)
    return (offset + np.sin(2 * np.pi * np.outer(t, f) + ph) @ a)[:, None]


def crest_factor(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Peak over RMS of each column (about the column mean)."""
    x = np.asarray(x, dtype=float)
    x = x.reshape(x.shape[0], -1) - x.mean(axis=0)
    return np.max(np.abs(x), axis=0) / np.sqrt(np.mean(x**2, axis=0))


def multisine(
    N: int,
    nu: int = 1,
    *,
    band: tuple[float, float] = (0.0, 1.0),
    n_tones: int | None = None,
    periods: int = 1,
    phase: Literal["schroeder", "random", "min-crest"] = "min-crest",
    amplitude: float = 1.0,
    channels: Literal["zippered", "random-phase"] = "zippered",
    iterations: int = 200,
    seed: Seed = 0,
) -> NDArray[np.float64]:
    """Periodic multisine with a flat amplitude spectrum over ``band``.

    The period is ``P = N // periods`` samples and the tones sit on DFT bins of that period
    (``f_k = k/(P dt)``), so each period is leakage-free. With ``n_tones`` the tones are spread
    evenly over the band's bins; without it every bin in the band is used.

    Parameters
    ----------
    N : int
        Number of samples, a multiple of ``periods``.
    nu : int
        Number of channels.
    band : (low, high)
        Band of the tones as fractions of the Nyquist frequency, ``0 <= low < high <= 1``; the
        zero-frequency and Nyquist bins are never used.
    n_tones : int, optional
        Tones per channel (``>= 1``), on a regular grid of the band's bins. Default: every bin in
        the band (shared out among the channels when ``"zippered"``).
    periods : int
        Number of periods in the record (``N`` must be a multiple).
    phase : {"schroeder", "random", "min-crest"}
        ``"schroeder"``: ``phi_k = -pi k (k - 1) / K`` (Schroeder [2]_, eq. 12);
        ``"random"``: uniform in [0, 2 pi) from ``seed``; ``"min-crest"``: Schroeder's phases as the start, then the
        time-frequency swapping (clipping) iteration of Van der Ouderaa et al. [3]_.
    amplitude : float
        Peak value of each channel (the signal is scaled so that ``max |x| = amplitude``).
    channels : {"zippered", "random-phase"}
        For ``nu > 1``: ``"zippered"`` gives channel ``j`` every ``nu``-th tone starting at the
        ``j``-th (channels excite disjoint frequencies, so they are orthogonal); ``"random-phase"``
        gives all channels the same tones: channel 0 the phases of ``phase``, every other channel
        independent random phases (all random with ``phase="random"``).
    iterations : int
        Number of swapping iterations with ``phase="min-crest"`` (the lowest crest factor met is
        kept); unused otherwise.
    seed : int or Generator, optional
        Draws the phases of ``phase="random"`` and, with ``channels="random-phase"``, the start
        phases of every channel but the first.

    Returns
    -------
    ndarray, shape (N, nu)
    """
    _check_n(N, nu)
    lo, hi = _check_band(band)
    if not isinstance(periods, int | np.integer) or periods < 1 or N % periods:
        raise OptionError(f"periods={periods!r} must be a positive integer dividing N={N}")
    if phase not in ("schroeder", "random", "min-crest"):
        raise OptionError(f"unknown phase={phase!r}; use 'schroeder', 'random' or 'min-crest'")
    if channels not in ("zippered", "random-phase"):
        raise OptionError(f"unknown channels={channels!r}; use 'zippered' or 'random-phase'")
    if not (amplitude > 0 and math.isfinite(amplitude)):
        raise OptionError(f"amplitude={amplitude} must be positive and finite")
    P = N // periods
    bins = np.flatnonzero(_band_mask(P, (lo, hi)))
    bins = bins[bins < P / 2]  # exclude the Nyquist bin (a real sine there is degenerate)
    if n_tones is not None:
        if n_tones < 1:
            raise OptionError(f"n_tones={n_tones} must be >= 1")
        if n_tones * (nu if channels == "zippered" else 1) > bins.size:
            raise OptionError(
                f"{n_tones} tones per channel do not fit in the {bins.size} frequency bins of band {band} "
                f"for a period of {P} samples; widen the band or lengthen the period"
            )
        total = n_tones * (nu if channels == "zippered" else 1)
        # a regular grid of bins (equal spacing keeps Schroeder's phases effective)
        step = (bins.size - 1) // (total - 1) if total > 1 else 1
        bins = bins[: step * (total - 1) + 1 : step]
    if bins.size < (nu if channels == "zippered" else 1):
        raise OptionError(f"band {band} holds {bins.size} frequency bins for a period of {P}; widen it")
    rng = _rng(seed)
    out = np.empty((N, nu))
    for j in range(nu):
        kb = bins[j::nu] if channels == "zippered" else bins
        K = kb.size
        if phase in ("schroeder", "min-crest") and not (channels == "random-phase" and j > 0):
            k = np.arange(1, K + 1)
            ph = -np.pi * k * (k - 1) / K
        else:
            ph = rng.uniform(0.0, 2 * np.pi, K)
        spec = np.zeros(P // 2 + 1, dtype=complex)
        spec[kb] = np.exp(1j * ph)
        x = np.fft.irfft(spec, n=P)
        if phase == "min-crest":
            x = _min_crest(x, spec, kb, iterations)
        x = x / np.max(np.abs(x))
        out[:, j] = amplitude * np.tile(x, periods)
    return out


def _min_crest(x: NDArray[np.float64], spec: NDArray[np.complex128], kb: NDArray[np.int_], iterations: int):
    """Time-frequency swapping [3]_: clip the peaks in time, restore the flat amplitude spectrum."""
    P = x.size
    amp = np.abs(spec[kb])
    best, best_cf = x, crest_factor(x[:, None])[0]
    for it in range(iterations):
        # clip at a level that relaxes from 80 % to 98 % of the current peak as the iteration proceeds
        c = (0.8 + 0.18 * it / max(1, iterations - 1)) * np.max(np.abs(x))
        X = np.fft.rfft(np.clip(x, -c, c))
        new = np.zeros_like(spec)
        new[kb] = amp * np.exp(1j * np.angle(X[kb]))
        x = np.fft.irfft(new, n=P)
        cf = crest_factor(x[:, None])[0]
        if cf < best_cf:
            best, best_cf = x, cf
    return best


def chirp(
    N: int,
    dt: float,
    f0: float,
    f1: float,
    *,
    method: Literal["linear", "logarithmic", "quadratic"] = "linear",
    amplitude: float = 1.0,
    offset: float = 0.0,
) -> NDArray[np.float64]:
    """Swept sine from ``f0`` to ``f1`` [Hz] over the record (:func:`scipy.signal.chirp`), shape (N, 1).

    Parameters
    ----------
    N : int
        Number of samples, at ``t = 0, dt, ..., (N - 1) dt``.
    dt : float
        Sample time [s].
    f0, f1 : float
        Instantaneous frequencies [Hz] at the first and at the last sample, each in
        ``[0, 1/(2 dt))`` (below Nyquist); both positive for a logarithmic sweep.
    method : {"linear", "logarithmic", "quadratic"}
        How the instantaneous frequency moves from ``f0`` to ``f1`` (``scipy.signal.chirp``'s
        methods; the quadratic one has its vertex at ``t = 0``).
    amplitude : float
        Amplitude of the sine; it starts at phase 0 (``offset`` at ``t = 0``).
    offset : float
        Constant added.

    Returns
    -------
    ndarray, shape (N, 1)
    """
    _check_n(N)
    if not (dt > 0 and math.isfinite(dt)):
        raise OptionError(f"dt={dt} must be a positive sample time")
    nyq = 0.5 / dt
    if not (0 <= f0 < nyq and 0 <= f1 < nyq):
        raise OptionError(f"chirp frequencies {f0}..{f1} Hz must be in [0, {nyq:g}) (below Nyquist)")
    if method not in ("linear", "logarithmic", "quadratic"):
        raise OptionError(f"unknown chirp method {method!r}; use 'linear', 'logarithmic' or 'quadratic'")
    if method == "logarithmic" and (f0 <= 0 or f1 <= 0):
        raise OptionError("a logarithmic chirp needs f0 > 0 and f1 > 0")
    t = dt * np.arange(N)
    x = scipy.signal.chirp(t, f0=f0, t1=t[-1], f1=f1, method=method, phi=-90.0)
    return (offset + amplitude * x)[:, None]
