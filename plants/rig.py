"""Rig experiments: excitation -> simulation -> sensors -> :class:`~sysid.data.Experiment`.

An experiment on a plant is

1. an excitation (:class:`Excitation`: PRBS, random binary, steps, sine, multisine, chirp) about
   the operating point, one amplitude per input, checked against the input limits;
2. the plant integrated under the zero-order-held input (the plant's own integrator, see
   :class:`plants.base.Integrator`), optionally with a process disturbance added to the inputs;
3. a sensor model per output (:class:`Sensor`: white noise by SNR or standard deviation,
   quantisation, bias, drift);
4. an Experiment with the commanded inputs, the measured outputs, the true states and full
   provenance (plant, parameters, signal settings, seed, sensors, integrator).

:func:`setpoint_run` is the closed-loop hold that the rig test protocols (constant-velocity friction
runs, locked-rotor leakage runs) are built on; the protocols themselves are methods of the plants
that have them (``plant.friction_test(...)``, ``plant.leakage_test(...)``), looked up by
:func:`rig_test_method`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from plants.base import CompiledPlant, Integrator, OperatingPoint, Plant
from sysid import signals
from sysid.data import Experiment
from sysid.errors import OptionError, PlantError, SamplingWarning

__all__ = [
    "Sensor",
    "Excitation",
    "RigDefaults",
    "excitation_signal",
    "excited_inputs",
    "check_sampling",
    "output_bandwidth",
    "run_experiment",
    "experiment",
    "setpoint_run",
    "rig_test_method",
    "SetpointRun",
    "RIG_TESTS",
]

Array = NDArray[np.float64]
SignalKind = Literal["prbs", "rbs", "steps", "sine", "multisine", "chirp"]
SIGNALS: tuple[str, ...] = ("prbs", "rbs", "steps", "sine", "multisine", "chirp")
RIG_TESTS: tuple[str, ...] = ("friction", "leakage")
#: lowest accepted sensor SNR [dB]: noise ten times the signal's standard deviation
MIN_SNR_DB = -20.0


# ---------------------------------------------------------------------------------------------
# sensors
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Sensor:
    """Measurement model of one output: ``y = Q(y_true + bias + drift * t + n)``.

    Parameters
    ----------
    noise_std : float
        Standard deviation of white Gaussian noise ``n`` [output unit].
    snr_db : float, optional
        Alternatively, the noise level as a signal-to-noise ratio [dB] against the variance of the
        true output about its mean over the record: ``std(n) = std(y_true) * 10**(-snr_db/20)``.
    resolution : float
        Quantisation step ``Q`` (an encoder count, an ADC LSB) [output unit]; 0 for none.
    bias : float
        Constant offset [output unit].
    drift : float
        Linear drift [output unit per second].
    """

    noise_std: float = 0.0
    snr_db: float | None = None
    resolution: float = 0.0
    bias: float = 0.0
    drift: float = 0.0

    def __post_init__(self) -> None:
        if self.noise_std < 0 or not math.isfinite(self.noise_std):
            raise OptionError(f"sensor noise_std={self.noise_std} must be finite and >= 0")
        if self.snr_db is not None and not (math.isfinite(self.snr_db) and self.snr_db >= MIN_SNR_DB):
            raise OptionError(
                f"sensor snr_db={self.snr_db} must be finite and at least {MIN_SNR_DB:g} dB "
                "(noise ten times the signal); give a larger SNR"
            )
        if self.snr_db is not None and self.noise_std > 0:
            raise OptionError("give a sensor noise either as noise_std or as snr_db, not both")
        if self.resolution < 0 or not math.isfinite(self.resolution):
            raise OptionError(f"sensor resolution={self.resolution} must be finite and >= 0")

    def apply(self, y: Array, t: Array, rng: np.random.Generator) -> Array:
        """Measured values for true values ``y`` (N,) at times ``t`` (N,)."""
        std = self.noise_std
        if self.snr_db is not None:
            std = float(np.std(y)) * 10 ** (-self.snr_db / 20)
        noise = rng.standard_normal(y.shape) * std
        m = y + self.bias + self.drift * (t - t[0]) + noise
        if self.resolution > 0:
            m = self.resolution * np.round(m / self.resolution)
        return m


def _sensors_for(plant: Plant, sensors: Mapping[str, Sensor] | Sensor | None) -> dict[str, Sensor]:
    if sensors is None:
        return {n: Sensor() for n in plant.output_names}
    if isinstance(sensors, Sensor):
        return {n: sensors for n in plant.output_names}
    unknown = set(sensors) - set(plant.output_names)
    if unknown:
        raise OptionError(f"sensors for unknown outputs {sorted(unknown)}; {plant.name} outputs: {plant.output_names}")
    return {n: sensors.get(n, Sensor()) for n in plant.output_names}


# ---------------------------------------------------------------------------------------------
# excitation
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Excitation:
    """An excitation about an operating input.

    Parameters
    ----------
    kind : {"prbs", "rbs", "steps", "sine", "multisine", "chirp"}
    duration : float
        Record length [s].
    dt : float
        Sample time [s].
    amplitude : mapping input name -> float
        Deviation amplitude per excited input [input unit]: the PRBS/RBS levels ``u0 +/- a``, the
        steps' bound, the peak of a sine, multisine or chirp. Inputs not named are held at ``u0``.
    clock : float or mapping input name -> float, optional
        Clock period [s] of a PRBS/RBS (the mean hold of a RBS); the shortest hold of a staircase
        (the longest is five clocks). For a multisine the band is ``(0, dt/clock)`` of Nyquist
        unless ``band`` is given. A mapping gives each input its own clock (a fast valve and a
        slow load, say). Default: ``dt``.
    band : (float, float), optional
        Multisine band as fractions of the Nyquist frequency.
    freqs : sequence of float
        Sine frequencies [Hz] (sine); chirp start and end frequencies [Hz] (``(f0, f1)``).
    order : int, optional
        PRBS register length (default: one period covers the record).
    seed : int
        Seed of every random choice (independent PRBS channels, steps, RBS, multisine phases).
    """

    kind: SignalKind
    duration: float
    dt: float
    amplitude: Mapping[str, float]
    clock: float | Mapping[str, float] | None = None
    band: tuple[float, float] | None = None
    freqs: tuple[float, ...] = ()
    order: int | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if self.kind not in SIGNALS:
            raise OptionError(f"unknown signal {self.kind!r}; use one of {', '.join(SIGNALS)}")
        if not (isinstance(self.duration, int | float) and math.isfinite(self.duration) and self.duration > 0):
            raise OptionError(f"duration={self.duration!r} must be a positive number of seconds")
        if not (isinstance(self.dt, int | float) and math.isfinite(self.dt) and self.dt > 0):
            raise OptionError(f"dt={self.dt!r} must be a positive sample time in seconds")
        clocks = self.clock.values() if isinstance(self.clock, Mapping) else [self.clock]
        for c in clocks:
            if c is not None and not (
                isinstance(c, int | float) and math.isfinite(c) and c >= self.dt * (1 - 1e-9)
            ):
                raise OptionError(f"clock={c!r} s must be at least the sample time dt={self.dt} s")
        if isinstance(self.clock, Mapping):
            object.__setattr__(self, "clock", dict(self.clock))
        if round(self.duration / self.dt) < 2:
            raise OptionError(f"duration {self.duration} s at dt={self.dt} s gives fewer than 2 samples")
        for k, a in self.amplitude.items():
            if not (isinstance(a, int | float) and math.isfinite(a) and a >= 0):
                raise OptionError(f"amplitude of {k!r} must be a finite number >= 0, got {a!r}")
        object.__setattr__(self, "amplitude", dict(self.amplitude))
        object.__setattr__(self, "freqs", tuple(float(f) for f in self.freqs))
        if self.band is not None and self.kind != "multisine":
            raise OptionError(f"band applies to a multisine, not a {self.kind}; leave it out (the clock sets its band)")
        if self.freqs and self.kind not in ("sine", "chirp"):
            raise OptionError(f"freqs apply to a sine or a chirp, not a {self.kind}; leave them out")

    @property
    def N(self) -> int:
        """Number of samples ``round(duration / dt)``."""
        return int(round(self.duration / self.dt))

    def clock_of(self, name: str) -> float:
        """The clock period [s] of one input (``dt`` when none is set)."""
        c = self.clock.get(name) if isinstance(self.clock, Mapping) else self.clock
        return float(c) if c is not None else self.dt

    def describe(self) -> dict[str, Any]:
        """JSON-ready settings for provenance."""
        d = asdict(self)
        d["amplitude"] = dict(self.amplitude)
        d["clock"] = dict(self.clock) if isinstance(self.clock, Mapping) else self.clock
        d["band"] = None if self.band is None else list(self.band)
        d["freqs"] = list(self.freqs)
        return d


@dataclass(frozen=True)
class RigDefaults:
    """A plant's standard rig settings (PLANTS.md's "Excitation and verification" per plant).

    Parameters
    ----------
    dt : float
        Dataset sample time [s].
    duration : float
        Length of the estimation record [s].
    amplitude : mapping input name -> float
        Excitation amplitude per input [input unit].
    clock : float or mapping input name -> float
        PRBS clock period [s], one for all inputs or one per input.
    sensors : mapping output name -> Sensor
        The rig's sensors (noise, quantisation).
    centering : mapping input name -> (state name, gain)
        A weak proportional loop ``u_j -= gain * (x_i - x0_i)`` that keeps an integrating plant
        near its operating point during open-loop excitation (PLANTS.md: rotary vane ``U = U_prbs -
        0.3 psi``). Empty for plants that need none.
    validation_duration : float
        Length of the validation records [s].
    u0 : mapping input name -> float, optional
        Operating inputs about which the rig is excited, where they differ from the plant's
        operating point (the rotary vane is excited about rest, not about its 0.5 rad/s trim).
        The initial state is then the steady state (or trim) for these inputs.
    order : int, optional
        PRBS register length (default: one period covers the record).
    """

    dt: float
    duration: float
    amplitude: Mapping[str, float]
    clock: float | Mapping[str, float]
    sensors: Mapping[str, Sensor] = field(default_factory=dict)
    centering: Mapping[str, tuple[str, float]] = field(default_factory=dict)
    validation_duration: float | None = None
    u0: Mapping[str, float] = field(default_factory=dict)
    order: int | None = None

    def operating_input(self, plant: Plant) -> Array:
        """The plant's operating input with the entries of :attr:`u0` substituted, shape (nu,)."""
        u = plant.operating_point().u.copy()
        for name, v in self.u0.items():
            u[plant.index("input", name)] = v
        return u

    def clock_of(self, name: str) -> float:
        """The clock period [s] of one input (the shortest clock for inputs not listed)."""
        if isinstance(self.clock, Mapping):
            return float(self.clock.get(name, min(self.clock.values())))
        return float(self.clock)


def excited_inputs(plant: Plant, amplitude: Mapping[str, float]) -> list[str]:
    """The inputs of ``plant`` with a positive amplitude in ``amplitude``, in the plant's order
    (for a plant's ``rig_defaults.amplitude``: the channels its standard records excite, and so
    the ones a model identified from them can have)."""
    return [n for n in plant.input_names if amplitude.get(n, 0.0) > 0]


def excitation_signal(plant: Plant, exc: Excitation, u0: ArrayLike | None = None) -> Array:
    """The absolute input record ``(N, nu)`` for ``exc`` about ``u0`` (default the nominal input).

    Raises
    ------
    OptionError
        An amplitude for an unknown input, or no input excited.
    PlantError
        ``u0 +/- amplitude`` outside an input's limits.
    """
    u0 = plant.nominal_input if u0 is None else plant._vec(u0, plant.nu, "u0")
    unknown = set(exc.amplitude) - set(plant.input_names)
    if unknown:
        raise OptionError(f"amplitude for unknown input(s) {sorted(unknown)}; {plant.name} inputs: {plant.input_names}")
    excited = excited_inputs(plant, exc.amplitude)
    if not excited:
        raise OptionError(
            f"no input of {plant.name} is excited; give a positive amplitude for one of {plant.input_names}"
        )
    for n in excited:
        j = plant.index("input", n)
        a = exc.amplitude[n]
        lo, hi = plant.inputs[j].limits
        if u0[j] - a < lo - 1e-12 * abs(lo) or u0[j] + a > hi + 1e-12 * abs(hi):
            unit = plant.inputs[j].unit
            raise PlantError(
                f"amplitude {a:g} {unit} on {n} about {u0[j]:g} {unit} exceeds the input limits "
                f"[{lo:g}, {hi:g}] {unit}; lower the amplitude"
            )
    N, dt = exc.N, exc.dt
    m = len(excited)
    clocks = [max(1, int(round(exc.clock_of(n) / dt))) for n in excited]
    if exc.kind in ("prbs", "rbs", "steps") and len(set(clocks)) > 1:
        # inputs on different clocks: one channel at a time, each from its own generator
        z = np.column_stack([_binary_or_steps(exc, N, c + 1, clocks[c], exc.seed)[:, c] for c in range(m)])
    elif exc.kind in ("prbs", "rbs", "steps"):
        z = _binary_or_steps(exc, N, m, clocks[0], exc.seed)
    elif exc.kind == "multisine":
        band = exc.band if exc.band is not None else (0.0, min(1.0, 1.0 / min(clocks)))
        z = signals.multisine(N, m, band=band, channels="zippered", seed=exc.seed)
    elif exc.kind in ("sine", "chirp") and m > 1:
        raise OptionError(
            f"a {exc.kind} would drive the inputs {excited} with the same signal (collinear: no MIMO model can be "
            "identified from it); excite one input, or use a prbs or multisine"
        )
    elif exc.kind == "sine":
        if not exc.freqs:
            raise OptionError("a sine excitation needs freqs (Hz)")
        z = np.column_stack([signals.sine(N, dt, exc.freqs, amplitudes=1.0 / len(exc.freqs))[:, 0]] * m)
    else:  # chirp
        if len(exc.freqs) != 2:
            raise OptionError("a chirp excitation needs freqs=(f0, f1) in Hz")
        z = np.column_stack([signals.chirp(N, dt, exc.freqs[0], exc.freqs[1])[:, 0]] * m)
    U = np.tile(u0, (N, 1))
    for c, n in enumerate(excited):
        j = plant.index("input", n)
        U[:, j] = u0[j] + exc.amplitude[n] * z[:, c]
    return U


def _binary_or_steps(exc: Excitation, N: int, m: int, clock: int, seed: int) -> Array:
    """``m`` channels of a PRBS, RBS or staircase at ``clock`` samples, levels in [-1, 1]."""
    if exc.kind == "prbs":
        return signals.prbs(N, m, order=exc.order, clock=clock, channels="independent" if m > 1 else "shifted",
                            seed=seed)
    if exc.kind == "rbs":
        return signals.rbs(N, m, p_switch=1.0 / clock, seed=seed)
    return signals.steps(N, m, hold=(clock, 5 * clock), seed=seed)


# ---------------------------------------------------------------------------------------------
# sampling check
# ---------------------------------------------------------------------------------------------
def output_bandwidth(plant: Plant, op: OperatingPoint | None = None, *, level_db: float = -3.0) -> float:
    """Output bandwidth [rad/s] of the linearised plant.

    The highest frequency at which some input-output gain of the strictly proper part
    ``C (jw I - A)^-1 B`` is still within ``level_db`` of its own peak (a log grid of 2000 points
    from 1e-3 to 10 times the fastest pole). Dynamics above it are invisible in the outputs; a
    direct feedthrough ``D`` (a static map such as an orifice flow) has no bandwidth to resolve.
    """
    sys = plant.linearize(op)
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    poles = np.linalg.eigvals(A)
    wmax = 10 * max(1.0, float(np.max(np.abs(poles)))) if poles.size else 10.0
    w = np.logspace(-3, np.log10(wmax), 2000)
    G = np.empty((w.size, C.shape[0], B.shape[1]), dtype=complex)
    eye = np.eye(A.shape[0])
    for k, wk in enumerate(w):
        G[k] = C @ np.linalg.solve(1j * wk * eye - A, B)
    mag = np.abs(G)
    peak = mag.max(axis=0)
    thresh = peak * 10 ** (level_db / 20)
    above = (mag >= thresh) & (peak > 1e-12 * max(float(peak.max()), 1e-300))
    idx = np.where(above.any(axis=(1, 2)))[0]
    return float(w[idx[-1]]) if idx.size else float(w[-1])


def check_sampling(plant: Plant, dt: float, op: OperatingPoint | None = None) -> None:
    """Warn (:class:`SamplingWarning`) when ``dt`` is too coarse for the plant's output bandwidth."""
    wb = output_bandwidth(plant, op)
    nyq = math.pi / dt
    if nyq < wb:
        warnings.warn(
            f"dt={dt:g} s (Nyquist {nyq / (2 * math.pi):.3g} Hz) is too coarse for {plant.name}'s output "
            f"bandwidth of {wb / (2 * math.pi):.3g} Hz; sample faster than dt={math.pi / wb:.3g} s to avoid aliasing",
            SamplingWarning,
            stacklevel=2,
        )


# ---------------------------------------------------------------------------------------------
# experiments
# ---------------------------------------------------------------------------------------------
def run_experiment(
    plant: Plant,
    U: ArrayLike,
    dt: float,
    *,
    x0: ArrayLike | OperatingPoint | None = None,
    sensors: Mapping[str, Sensor] | Sensor | None = None,
    disturbance: Mapping[str, float] | None = None,
    seed: int = 0,
    integrator: Integrator | None = None,
    centering: Mapping[str, tuple[str, float]] | None = None,
    meta: Mapping[str, Any] | None = None,
) -> Experiment:
    """Run the plant under a given input record and measure it.

    Parameters
    ----------
    plant : Plant
    U : array_like, shape (N, nu)
        Commanded inputs (absolute), held over each sample interval.
    dt : float
        Sample time [s].
    x0 : array_like or OperatingPoint, optional
        Initial state (default: the steady state for ``U[0]``).
    sensors : Sensor or mapping output name -> Sensor, optional
        Measurement models (default: ideal sensors).
    disturbance : mapping input name -> float, optional
        Standard deviation of a white process disturbance added to that input, held per sample
        [input unit]. The Experiment's ``u`` is the command without it.
    seed : int
        Seed of the sensor noise and the disturbance.
    integrator : Integrator, optional
        Override the plant's integrator.
    centering : mapping input name -> (state name, gain), optional
        Proportional centring loops ``u_j = U[k, j] - gain * (x_i[k] - x0_i)`` closed at every
        sample (see :class:`RigDefaults`); the Experiment's ``u`` is then the applied input.
    meta : mapping, optional
        Extra provenance (e.g. the excitation settings).

    Returns
    -------
    Experiment
        ``u`` (N, nu) commanded inputs (with centring, the applied ones), ``y`` (N, ny) measured
        outputs ``y[k] = h(x(t_k), u[k])`` (the discrete convention ``y = C x + D u``: an output
        with a direct feedthrough sees the input held from ``t_k``), ``x_true`` (N, nx) the
        states at the sample times.

    Raises
    ------
    PlantError
        The trajectory leaves the plant's physical range (the message names the state and time).
    """
    U = plant._check_inputs(U)
    rng = np.random.default_rng(seed)
    if isinstance(x0, OperatingPoint):
        x0 = x0.x
    if x0 is None:
        x0 = plant.operating_point(U[0]).x
    U_applied = U
    dist_meta: dict[str, float] = {}
    if disturbance:
        U_applied = U.copy()
        for n, std in disturbance.items():
            if not (math.isfinite(std) and std >= 0):
                raise OptionError(f"disturbance std of {n!r} must be finite and >= 0")
            U_applied[:, plant.index("input", n)] += std * rng.standard_normal(U.shape[0])
            dist_meta[n] = float(std)
    x0 = plant._vec(x0, plant.nx, "x0")
    if centering:
        U, U_applied, X = _centered_run(plant, x0, U, U_applied, dt, centering, integrator)
        lo, hi = plant.input_limits.T
        U_applied = np.clip(U_applied, lo, hi)
    else:
        X = plant.simulate(x0, U_applied, dt, integrator=integrator)[:-1]
    _check_trajectory(plant, X, dt)
    Y_true = plant.outputs_of(X, U_applied)
    sens = _sensors_for(plant, sensors)
    t = dt * np.arange(U.shape[0])
    Y = np.column_stack([sens[n].apply(Y_true[:, j], t, rng) for j, n in enumerate(plant.output_names)])
    integ = integrator or plant.integrator
    m: dict[str, Any] = {
        "plant": plant.provenance(),
        "integrator": integ.describe(),
        "seed": seed,
        "sensors": {n: asdict(s) for n, s in sens.items()},
        "x0": np.asarray(x0, dtype=float).tolist(),
    }
    if dist_meta:
        m["disturbance"] = dist_meta
    if centering:
        m["centering"] = {k: list(v) for k, v in centering.items()}
    m.update(meta or {})
    return Experiment(
        u=U,
        y=Y,
        dt=dt,
        input_names=plant.input_names,
        output_names=plant.output_names,
        input_units=plant.input_units,
        output_units=plant.output_units,
        x_true=X,
        state_names=plant.state_names,
        state_units=plant.state_units,
        meta=m,
    )


def _centered_run(
    plant: Plant,
    x0: Array,
    U: Array,
    U_applied: Array,
    dt: float,
    centering: Mapping[str, tuple[str, float]],
    integrator: Integrator | None,
) -> tuple[Array, Array, Array]:
    """Simulate sample by sample with the centring loops closed; returns (u, u_applied, X)."""
    loops = []
    for n, (state, gain) in centering.items():
        if not (math.isfinite(gain) and gain >= 0):
            raise OptionError(f"centring gain of {n!r} must be finite and >= 0")
        loops.append((plant.index("input", n), plant.index("state", state), float(gain)))
    lo, hi = plant.input_limits.T
    integ = integrator or plant.integrator
    if isinstance(plant, CompiledPlant) and integ.method == "rk4":
        from plants._integrate import rk4_zoh_centered

        Uc = np.empty_like(U)
        nsub = max(1, math.ceil(dt / integ.max_step - 1e-9))
        Xc = rk4_zoh_centered(
            plant.kernels[0], np.ascontiguousarray(x0, dtype=float), np.ascontiguousarray(U),
            np.ascontiguousarray(U_applied - U), Uc, plant._p, float(dt), nsub,
            np.array([j for j, _, _ in loops], dtype=np.int64), np.array([i for _, i, _ in loops], dtype=np.int64),
            np.array([g for _, _, g in loops]), np.ascontiguousarray(lo, dtype=float),
            np.ascontiguousarray(hi, dtype=float),
        )
        return Uc, U_applied + (Uc - U), Xc[:-1]
    N = U.shape[0]
    X = np.empty((N, plant.nx))
    Uc = U.copy()
    Ua = U_applied.copy()
    x = x0.copy()
    for k in range(N):
        X[k] = x
        for j, i, g in loops:
            du = -g * (x[i] - x0[i])
            Uc[k, j] = min(max(U[k, j] + du, lo[j]), hi[j])
            Ua[k, j] = U_applied[k, j] + (Uc[k, j] - U[k, j])
        x = plant.step(x, np.clip(Ua[k], lo, hi), dt, integrator=integrator)
    return Uc, Ua, X


def _check_trajectory(plant: Plant, X: Array, dt: float) -> None:
    lo = np.array([c.limits[0] for c in plant.states])
    hi = np.array([c.limits[1] for c in plant.states])
    bad = (X < lo) | (X > hi)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        c = plant.states[j]
        raise PlantError(
            f"{plant.name}: {c.name}={X[k, j]:.6g} {c.unit} left its physical range [{c.limits[0]:.6g}, "
            f"{c.limits[1]:.6g}] at t={k * dt:.6g} s; lower the excitation amplitude"
        )


def experiment(
    plant: Plant,
    exc: Excitation,
    *,
    u0: ArrayLike | None = None,
    x0: ArrayLike | OperatingPoint | None = None,
    sensors: Mapping[str, Sensor] | Sensor | None = None,
    disturbance: Mapping[str, float] | None = None,
    integrator: Integrator | None = None,
    centering: Mapping[str, tuple[str, float]] | None = None,
    check_dt: bool = True,
) -> Experiment:
    """An excitation experiment: :func:`excitation_signal` then :func:`run_experiment`.

    The seed of the excitation also seeds the sensors and disturbance, so one seed reproduces the
    whole record. The initial state defaults to the steady state at ``u0``.

    Parameters
    ----------
    plant : Plant
    exc : Excitation
        The signal, its duration, sample time ``dt``, amplitudes per input and seed.
    u0 : array_like, shape (nu,), optional
        Operating inputs (absolute) [input units] about which the inputs are excited; inputs
        without an amplitude stay at it. Default: the inputs of the plant's default operating point
        (:meth:`~plants.base.Plant.operating_point` without arguments: a plant's default trim
        where it has one).
    x0 : array_like, shape (nx,), or OperatingPoint, optional
        Initial state. Default: that default operating point's state without ``u0``, the steady
        state at ``u0`` (``plant.operating_point(u0)``) with it.
    sensors : Sensor or mapping output name -> Sensor, optional
        Measurement models (default: ideal sensors).
    disturbance : mapping input name -> float, optional
        Standard deviation of a white process disturbance added to that input, held per sample
        [input unit]; the Experiment's ``u`` is the command without it.
    integrator : Integrator, optional
        Override the plant's integrator.
    centering : mapping input name -> (state name, gain), optional
        Proportional centring loops (see :func:`run_experiment` and :class:`RigDefaults`).
    check_dt : bool
        Warn (:class:`SamplingWarning`, :func:`check_sampling`) when ``exc.dt`` is too coarse for
        the output bandwidth of the plant linearised at its default operating point.

    Returns
    -------
    Experiment
        As :func:`run_experiment`; ``meta`` also holds the excitation settings (``"signal"``) and
        ``"u0"``.

    Raises
    ------
    OptionError
        An amplitude for an unknown input, no input excited, or a signal the excitation cannot
        build (a sine or chirp on several inputs, missing ``freqs``).
    PlantError
        ``u0 +/- amplitude`` outside an input's limits, or a trajectory that leaves the plant's
        physical range.
    """
    if u0 is None:
        op = plant.operating_point()
        u0 = op.u
        if x0 is None:
            x0 = op
    if check_dt:
        check_sampling(plant, exc.dt)
    U = excitation_signal(plant, exc, u0)
    if x0 is None:
        x0 = plant.operating_point(u0)
    return run_experiment(
        plant,
        U,
        exc.dt,
        x0=x0,
        sensors=sensors,
        disturbance=disturbance,
        seed=exc.seed,
        integrator=integrator,
        centering=centering,
        meta={"signal": exc.describe(), "u0": np.asarray(u0, dtype=float).tolist()},
    )


# ---------------------------------------------------------------------------------------------
# closed-loop holds for rig test protocols
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SetpointRun:
    """Result of :func:`setpoint_run`.

    Attributes
    ----------
    U : ndarray, shape (N, nu)
        Applied inputs.
    X : ndarray, shape (N + 1, nx)
        States at the sample times (and after the last interval).
    r : ndarray, shape (N,)
        The set-point in force at each sample.
    segment : ndarray of int, shape (N,)
        Index of the set-point in force.
    settled : ndarray of bool, shape (N,)
        Samples in the last ``1 - settle`` fraction of each hold (for steady averages).
    """

    U: Array
    X: Array
    r: Array
    segment: NDArray[np.int_]
    settled: NDArray[np.bool_]
    dt: float = field(default=0.0)


def setpoint_run(
    plant: Plant,
    x0: ArrayLike,
    setpoints: Sequence[float],
    *,
    hold: float,
    dt: float,
    measure: Callable[[Array, Array], float],
    control_input: str,
    kp: float,
    ki: float = 0.0,
    u_center: ArrayLike | None = None,
    feedforward: Callable[[float], float] | None = None,
    settle: float = 0.5,
) -> SetpointRun:
    """Hold a measured quantity at each set-point in turn with a discrete PI loop.

    At every sample ``e = r - measure(x, u)``, the controlled input is
    ``u_j = u_center_j + ff(r) + kp e + ki sum(e) dt``, clipped to the input limits with
    conditional integration (the integrator stops while the input saturates: anti-windup), and
    the plant is integrated over one interval.

    Parameters
    ----------
    setpoints : sequence of float
        Set-points, held ``hold`` seconds each.
    measure : callable ``(x, u) -> float``
        The controlled quantity (e.g. a velocity state).
    control_input : str
        The input the loop drives; the others stay at ``u_center``.
    kp, ki : float
        PI gains [input unit per measured unit (per second)].
    feedforward : callable ``r -> float``, optional
        Static feedforward added to the controlled input.
    settle : float
        Fraction of each hold treated as transient (0 <= settle < 1).
    """
    if not (0.0 <= settle < 1.0):
        raise OptionError(f"settle={settle} must be in [0, 1)")
    if not (hold > 0 and dt > 0 and hold >= 2 * dt):
        raise OptionError(f"hold={hold} s must be positive and at least two samples of dt={dt} s")
    sp = np.asarray(setpoints, dtype=float).ravel()
    if sp.size == 0 or not np.all(np.isfinite(sp)):
        raise OptionError("set-points must be a non-empty list of finite numbers")
    j = plant.index("input", control_input)
    lo, hi = plant.inputs[j].limits
    uc = plant.nominal_input if u_center is None else plant._vec(u_center, plant.nu, "u_center")
    n_hold = int(round(hold / dt))
    N = n_hold * sp.size
    U = np.empty((N, plant.nu))
    X = np.empty((N + 1, plant.nx))
    x = plant._vec(x0, plant.nx, "x0")
    X[0] = x
    integ = 0.0
    seg = np.repeat(np.arange(sp.size), n_hold)
    r = sp[seg]
    for k in range(N):
        if k % n_hold == 0:
            integ = 0.0 if feedforward is not None else integ
        u = uc.copy()
        e = r[k] - measure(x, u)
        v = uc[j] + (feedforward(r[k]) if feedforward is not None else 0.0) + kp * e + ki * integ
        if lo < v < hi:
            integ += e * dt  # conditional integration: anti-windup
        u[j] = min(max(v, lo), hi)
        U[k] = u
        x = plant.step(x, u, dt)
        X[k + 1] = x
    pos = np.tile(np.arange(n_hold), sp.size)
    settled = pos >= int(settle * n_hold)
    return SetpointRun(U=U, X=X, r=r, segment=seg, settled=settled, dt=dt)


def rig_test_method(plant: Plant, kind: str) -> Callable[..., Experiment]:
    """The rig test protocol ``kind`` (``"friction"`` or ``"leakage"``) of ``plant``, as a bound method.

    Plants with protocols define ``friction_test(...)`` / ``leakage_test(...)`` returning an
    Experiment; this looks one up with a clear error when the plant has none.
    """
    if kind not in RIG_TESTS:
        raise OptionError(f"unknown rig test {kind!r}; use one of {', '.join(RIG_TESTS)}")
    method = getattr(plant, f"{kind}_test", None)
    if method is None:
        raise OptionError(f"{plant.name} has no {kind} test protocol")
    return method
