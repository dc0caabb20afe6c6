"""Hydraulic load emulator of an earthmoving power train (Alleyne et al., IEEE CSM 2003, "resistive control").

The rig (docs/seed_systems.md, section 1) emulates the load that a machine's power train feels. An
electric drive with a droop governor (the *engine emulator*) turns a variable-displacement axial
piston pump; the pump feeds a fixed-displacement hydraulic motor through a flow valve; the motor
shaft drives a gear pump whose outlet (the *load loop*) discharges to tank through a two-stage,
pilot-operated proportional pressure-relief valve (the *load valve*). The load valve sets the
load-loop pressure and so the torque ``D_g P_L`` that brakes the shaft. It can only absorb power:
``P_L >= 0`` and the shaft turns one way, so the emulator is *resistive* — it cannot drive the
shaft.

States ``x = [omega_e, theta, P_1, P_2, omega, P_L, x_m, p_c]`` (drive speed [rad/s], pump
displacement fraction [-], pump and motor-inlet pressures [Pa], shaft speed [rad/s], load-loop
pressure [Pa], main-poppet lift [m], pilot pressure setting [Pa]); inputs ``u = [u_s, i]`` (pump
displacement command [-], load-valve current [A]); outputs ``omega, P_L, P_2, P_1, omega_e``.
Pressures are gauge pressures (the pressure drop to the tank, PLANTS.md section 0's "difference").
The model, one line per state (Merritt, *Hydraulic Control Systems*, 1967, for the orifice,
displacement-machine and compressibility laws; Manring, *Hydraulic Control Systems*, 2005, for
the pilot-operated relief valve)::

    J_e domega_e/dt = K_g (omega_set - omega_e) - D_p theta P_1 - b_e omega_e          (E1 droop drive)
    tau_sw dtheta/dt = u_s - theta                                                    (E2 displacement control)
    (V_1/beta) dP_1/dt = D_p theta omega_e - C_lp P_1 - K_fv ssqrt(P_1 - P_2)          (E3 pump line)
    (V_2/beta) dP_2/dt = K_fv ssqrt(P_1 - P_2) - D_m omega - C_lm P_2                 (E4 motor line)
    J domega/dt = D_m P_2 - D_g P_L - b omega - T_c tanh(omega / omega_eps)           (E5 shaft)
    (V_L/beta) dP_L/dt = D_g omega - C_lg P_L - K_r x_m ssqrt(P_L)                     (E6 load loop)
    tau_m dx_m/dt = k_x dp_s softplus((P_L - p_c - p_0) / dp_s) - x_m                 (E7 main stage)
    tau_p dp_c/dt = K_i i - p_c                                                       (E8 pilot stage)

with the main-stage orifice coefficient ``K_r = C_d pi d_m sqrt(2 / rho)``: the sharp-edged orifice
law ``Q = C_d A sqrt(2 dp / rho)`` (Merritt 1967) with the poppet's annular opening
``A = pi d_m x_m``.

The roles of the CSM 2003 lesson:

* **source** ``G_S``: E1-E5, from the displacement command ``u_s`` to the shaft speed ``omega``
  (the *driving signal*);
* **actuator** ``G_a``: E6-E8 from the valve current ``i`` to ``P_L`` with ``omega`` held;
* **open-loop (passive) load** ``G_p``: E6-E8 from ``omega`` to ``P_L`` with ``i`` held — the
  relief valve's own pressure-flow characteristic, which is there whatever the controller does;
* **actual load** ``G_L``: what the emulator must reproduce (rolling resistance, grade, bearing
  friction, with the soft-soil sinkage lag of the rolling resistance): :class:`ActualLoadParams`,
  :func:`actual_load_model`.

E6-E8 depend on the rest of the plant only through ``omega``: the load loop is exactly a
two-input system ``P_L = G_p omega + G_a i``, which is what :mod:`sysid.seed_systems` identifies and
designs on.

Choices (the article gives the architecture, not the numbers; every value is "chosen" in the
parameter table with its reasoning, and docs/seed_systems.md repeats them):

* The main stage is first order (its damping orifice dominates the poppet inertia), and opens only
  for an overpressure above the spring preload ``p_0``: the lift target is a softplus of width
  ``dp_s`` = 20 kPa, so ``x_m >= 0`` always and the seat is a smooth corner, not a switch.
* The pilot stage (proportional solenoid and pilot poppet) is a first-order lag of 20 ms from the
  current to the pressure setting: it is the actuator bandwidth (50 rad/s, 8 Hz), typical of
  proportional relief valves.
* Coulomb friction of the shaft is smoothed with ``tanh(omega / 1e-3 rad/s)`` (PLANTS.md section
  0); the emulator always runs far from rest, where the smoothing has no slope.
* **Integrator.** Compiled RK4 at 0.1 ms (10 substeps at 1 kHz). The fastest mode, the two line
  volumes equalising through the flow valve (E3-E4), is at 5.5e3 1/s (``|lambda h|`` = 0.55, inside
  RK4's interval of 2.78); the step is checked against a Radau reference in the tests.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import control
import numpy as np
from numba import float64, njit
from numpy.typing import ArrayLike, NDArray

from plants._friction import dssqrt, logistic, softplus, ssqrt  # the overflow-safe softplus and its derivative
from plants._integrate import RHS_SIG
from plants.base import Channel, CompiledPlant, Integrator, OperatingPoint, Parameters, Split, param
from plants.rig import RigDefaults, Sensor
from sysid.errors import OptionError
from sysid.models import statespace

__all__ = [
    "LoadEmulatorParams",
    "LoadEmulator",
    "ActualLoadParams",
    "actual_load_model",
    "actual_load_pressure",
    "load_loop_model",
    "LOAD_LOOP_STATES",
]

Array = NDArray[np.float64]

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class LoadEmulatorParams(Parameters):
    """Parameters of the load-emulator rig (module docstring, eqs. E1-E8), SI units.

    The CSM 2003 article describes the rig's architecture only; every value is chosen for a
    laboratory emulator of about 2.5 kW absorbed at the shaft, and its reasoning is in the
    description.
    """

    omega_set: float = param(
        188.5, "rad/s", "chosen", "drive speed set-point: 1800 rpm, a 4-pole 60 Hz motor and a diesel's rated speed"
    )
    J_e: float = param(0.4, "kg m^2", "chosen", "drive rotor, coupling and pump rotating group")
    K_g: float = param(
        6.0, "N m s/rad", "chosen", "droop-governor gain: 5 % speed droop (9.4 rad/s) at the drive's 56 N m rating"
    )
    b_e: float = param(0.02, "N m s/rad", "chosen", "drive windage and bearing loss")
    D_p: float = param(
        28e-6 / _TWO_PI, "m^3/rad", "chosen", "pump displacement at full stroke (28 cm^3/rev, open-circuit piston pump)"
    )
    tau_sw: float = param(
        0.02, "s", "chosen", "displacement-control lag (8 Hz: an electrohydraulic swashplate control)"
    )
    C_lp: float = param(
        1e-12, "m^3/(s Pa)", "chosen", "pump leakage (0.6 l/min at 10 MPa, 1.2 % of the 50 l/min rated flow)"
    )
    beta: float = param(1.2e9, "Pa", "chosen", "effective bulk modulus: mineral oil softened by hoses and air")
    V_1: float = param(4e-4, "m^3", "chosen", "pump-to-flow-valve hose volume (0.4 l)")
    K_fv: float = param(
        7.0e-7, "m^3/(s Pa^0.5)", "chosen", "flow-valve orifice coefficient: 0.5 MPa drop at 29 l/min (fully open)"
    )
    V_2: float = param(1.5e-4, "m^3", "chosen", "flow-valve-to-motor volume (0.15 l)")
    D_m: float = param(16e-6 / _TWO_PI, "m^3/rad", "chosen", "hydraulic-motor displacement (16 cm^3/rev)")
    C_lm: float = param(1e-12, "m^3/(s Pa)", "chosen", "motor leakage to case")
    J: float = param(0.012, "kg m^2", "chosen", "shaft inertia: motor, torque meter, coupling, gear pump")
    b: float = param(0.01, "N m s/rad", "chosen", "shaft viscous friction (bearings, churning)")
    T_c: float = param(0.2, "N m", "chosen", "shaft Coulomb friction (seals)")
    omega_eps: float = param(
        1e-3, "rad/s", "chosen (PLANTS.md section 0)", "Coulomb sign smoothing tanh(omega/omega_eps)"
    )
    D_g: float = param(8e-6 / _TWO_PI, "m^3/rad", "chosen", "gear-pump displacement (8 cm^3/rev)")
    C_lg: float = param(5e-13, "m^3/(s Pa)", "chosen", "gear-pump slip (internal leakage)")
    V_L: float = param(1.5e-4, "m^3", "chosen", "load-loop volume between gear pump and load valve (0.15 l)")
    C_d: float = param(0.62, "1", "chosen", "main-poppet discharge coefficient (sharp-edged orifice)")
    rho: float = param(870.0, "kg/m^3", "chosen", "oil density")
    d_m: float = param(0.012, "m", "chosen", "main-poppet seat diameter (a 12 mm, NG10 cartridge)")
    k_x: float = param(
        1.4e-10, "m/Pa", "chosen", "main-poppet lift per overpressure A_m/k_m: 0.5 MPa override at 15 l/min"
    )
    p_0: float = param(0.3e6, "Pa", "chosen", "main-stage spring preload (opening overpressure)")
    dp_s: float = param(2e4, "Pa", "chosen", "smoothing width of the seat contact (softplus)")
    tau_m: float = param(2e-3, "s", "chosen", "main-stage lag (damping orifice of the main poppet)")
    tau_p: float = param(
        0.02, "s", "chosen", "pilot-stage lag: solenoid and pilot poppet (8 Hz, a proportional relief valve)"
    )
    K_i: float = param(20e6, "Pa/A", "chosen", "pilot pressure setting per current: 0-1 A sets 0-20 MPa")

    def derived(self) -> dict[str, float]:
        """``K_r = C_d pi d_m sqrt(2/rho)`` [m^2/s per sqrt(Pa) per m of lift] (E6)."""
        return {"K_r": _orifice_coefficient(self.vector())}


_FIELDS = {f.name: j for j, f in enumerate(dataclasses.fields(LoadEmulatorParams))}
# parameter-vector indices, one per field (numba freezes these module globals as constants)
I_WSET = _FIELDS["omega_set"]
I_JE = _FIELDS["J_e"]
I_KG = _FIELDS["K_g"]
I_BE = _FIELDS["b_e"]
I_DP = _FIELDS["D_p"]
I_TSW = _FIELDS["tau_sw"]
I_CLP = _FIELDS["C_lp"]
I_BETA = _FIELDS["beta"]
I_V1 = _FIELDS["V_1"]
I_KFV = _FIELDS["K_fv"]
I_V2 = _FIELDS["V_2"]
I_DM = _FIELDS["D_m"]
I_CLM = _FIELDS["C_lm"]
I_J = _FIELDS["J"]
I_B = _FIELDS["b"]
I_TC = _FIELDS["T_c"]
I_WEPS = _FIELDS["omega_eps"]
I_DG = _FIELDS["D_g"]
I_CLG = _FIELDS["C_lg"]
I_VL = _FIELDS["V_L"]
I_CD = _FIELDS["C_d"]
I_RHO = _FIELDS["rho"]
I_DMP = _FIELDS["d_m"]
I_KX = _FIELDS["k_x"]
I_P0 = _FIELDS["p_0"]
I_DPS = _FIELDS["dp_s"]
I_TM = _FIELDS["tau_m"]
I_TP = _FIELDS["tau_p"]
I_KI = _FIELDS["K_i"]

#: state indices
X_WE, X_TH, X_P1, X_P2, X_W, X_PL, X_XM, X_PC = range(8)
#: the load-loop subsystem (E6-E8): it sees the rest of the plant only through omega
LOAD_LOOP_STATES: tuple[str, ...] = ("P_L", "x_m", "p_c")


@njit(float64(float64[::1]), cache=True)
def _orifice_coefficient(p):  # pragma: no cover - compiled
    """``K_r = C_d pi d_m sqrt(2/rho)``: main-stage flow per lift per sqrt(Pa) (E6)."""
    return p[I_CD] * math.pi * p[I_DMP] * math.sqrt(2.0 / p[I_RHO])


@njit(RHS_SIG, cache=True)
def _rhs(x, u, p, dx):  # pragma: no cover - compiled
    # x = [omega_e, theta, P_1, P_2, omega, P_L, x_m, p_c]; u = [u_s, i]
    we, th, P1, P2, w, PL, xm, pc = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]
    beta = p[I_BETA]
    # E1: droop-governed drive (the engine emulator) against the pump torque D_p theta P_1
    dx[0] = (p[I_KG] * (p[I_WSET] - we) - p[I_DP] * th * P1 - p[I_BE] * we) / p[I_JE]
    # E2: displacement control, first order
    dx[1] = (u[0] - th) / p[I_TSW]
    # E3, E4: pump line and motor line; the flow valve is an orifice, ssqrt (PLANTS.md section 0)
    q_fv = p[I_KFV] * ssqrt(P1 - P2)
    dx[2] = beta / p[I_V1] * (p[I_DP] * th * we - p[I_CLP] * P1 - q_fv)
    dx[3] = beta / p[I_V2] * (q_fv - p[I_DM] * w - p[I_CLM] * P2)
    # E5: shaft, motor torque against the gear pump's D_g P_L and friction
    dx[4] = (p[I_DM] * P2 - p[I_DG] * PL - p[I_B] * w - p[I_TC] * math.tanh(w / p[I_WEPS])) / p[I_J]
    # E6: load loop, gear-pump flow out through the main poppet Q_r = K_r x_m ssqrt(P_L)
    q_r = _orifice_coefficient(p) * xm * ssqrt(PL)
    dx[5] = beta / p[I_VL] * (p[I_DG] * w - p[I_CLG] * PL - q_r)
    # E7: main stage opens for P_L - p_c above the preload p_0 (smooth seat: softplus)
    x_target = p[I_KX] * p[I_DPS] * softplus((PL - pc - p[I_P0]) / p[I_DPS])
    dx[6] = (x_target - xm) / p[I_TM]
    # E8: pilot stage, proportional solenoid
    dx[7] = (p[I_KI] * u[1] - pc) / p[I_TP]


@njit(RHS_SIG, cache=True)
def _out(x, u, p, y):  # pragma: no cover - compiled
    y[0] = x[X_W]  # shaft speed [rad/s]: the driving signal
    y[1] = x[X_PL]  # load-loop pressure [Pa]
    y[2] = x[X_P2]  # motor-inlet (drive) pressure [Pa]
    y[3] = x[X_P1]  # pump pressure [Pa]
    y[4] = x[X_WE]  # drive (engine-emulator) speed [rad/s]


#: 1024-line encoder read by a 1 MHz period counter: speed noise about 0.05 rad/s at 190 rad/s
SPEED = Sensor(noise_std=0.05)
#: 25 MPa strain-gauge transducer, 0.02 % FS white noise after the 1 kHz anti-alias filter
PRESSURE = Sensor(noise_std=5e3)


class LoadEmulator(CompiledPlant):
    """Hydraulic load emulator with a two-stage relief valve as the (resistive) load actuator.

    See the module docstring for the equations. Operating point (nominal inputs ``u_s = 0.6``,
    ``i = 0.45 A``): drive 185.3 rad/s, shaft 189.8 rad/s, ``P_L`` = 9.78 MPa (12.5 N m, 2.4 kW
    absorbed), ``P_2`` = 5.72 MPa, ``P_1`` = 6.20 MPa.
    """

    name = "load_emulator"
    title = "hydraulic load emulator: pump-motor power train braked by a two-stage relief valve"
    reference = (
        "Alleyne, Brennan, Rasmussen, Zhang & Zhang, 'Lessons in control-oriented modeling', IEEE CSM, "
        "Oct. 2003 (hydraulic load emulation, resistive control); docs/seed_systems.md section 1"
    )
    Params = LoadEmulatorParams
    states = (
        Channel("omega_e", "rad/s", "drive (engine-emulator) speed", 2.0, (0.0, 300.0), 185.0),
        Channel("theta", "1", "pump displacement fraction", 0.01, (0.0, 1.0), 0.6),
        Channel("P_1", "Pa", "pump outlet pressure (gauge)", 1e5, (-0.1e6, 35e6), 6.2e6),
        Channel("P_2", "Pa", "motor inlet pressure (gauge)", 1e5, (-0.1e6, 35e6), 5.7e6),
        Channel("omega", "rad/s", "shaft speed (motor and gear pump)", 2.0, (0.0, 400.0), 190.0),
        Channel("P_L", "Pa", "load-loop pressure (gauge)", 1e5, (-0.1e6, 35e6), 9.8e6),
        Channel("x_m", "m", "main-poppet lift", 5e-6, (0.0, 2e-3), 7e-5),
        Channel("p_c", "Pa", "pilot pressure setting", 1e5, (0.0, 21e6), 9.0e6),
    )
    inputs = (
        Channel("u_s", "1", "pump displacement command", 0.01, (0.0, 1.0), 0.6),
        Channel("i", "A", "load-valve (pilot solenoid) current", 0.01, (0.0, 1.0), 0.45),
    )
    outputs = (
        Channel("omega", "rad/s", "shaft speed (encoder)", 2.0),
        Channel("P_L", "Pa", "load-loop pressure (transducer)", 1e5),
        Channel("P_2", "Pa", "motor inlet pressure (transducer)", 1e5),
        Channel("P_1", "Pa", "pump pressure (transducer)", 1e5),
        Channel("omega_e", "rad/s", "drive speed (encoder)", 2.0),
    )
    #: the states of the default split that are residualised as themselves (the relief valve's main
    #: stage and the load-loop volume); the split's third fast coordinate is the combination ``dP``
    fast_states = ("P_L", "x_m")
    #: Fast/slow splits. The linearisation's modes at the operating point (participation factors in
    #: brackets): -14.7 (drive), -3.2 +/- 34.8j (the line compliance against the shaft inertia: P_1
    #: 0.36, P_2 0.14, omega 0.49), -50 twice (displacement control, pilot stage), -300 +/- 1387j
    #: (the main stage against the load-loop volume: P_L 0.50, x_m 0.50), -5520 (the two line
    #: volumes equalising through the flow valve: P_2 0.73, P_1 0.27). The pressures are not all
    #: fast: their mean carries the 5.5 Hz resonance with the shaft.
    splits = {
        "valve": Split(
            slow=("omega_e", "theta", "P_2", "omega", "p_c"),
            fast=("dP", "P_L", "x_m"),
            note="the flow valve's pressure drop dP = P_1 - P_2 and the relief valve's main stage with the "
            "load-loop volume quasi-steady; poles -14.7, -2.9 +/- 34.8j, -50, -50 (full: -14.7, "
            "-3.2 +/- 34.8j, -50, -50); epsilon 0.035; FRF error 9.7 % to 22 Hz",
        ),
        "relief": Split(
            slow=("omega_e", "theta", "P_1", "P_2", "omega", "p_c"),
            fast=("P_L", "x_m"),
            note="the relief valve alone: FRF error 4.3 % to 22 Hz, but the 5.5e3 1/s line mode stays "
            "(epsilon 3.9: not a separation of time scales)",
        ),
        "pressures": Split(
            slow=("omega_e", "theta", "omega", "p_c"),
            fast=("P_1", "P_2", "P_L", "x_m"),
            recommended=False,
            note="every pressure fast removes the 5.5 Hz line-shaft resonance, which is slow: epsilon 64, "
            "H-infinity error 100 %",
        ),
    }
    default_split = "valve"
    kernels = (_rhs, _out)
    integrator = Integrator(method="rk4", max_step=1e-4)
    rig_defaults = RigDefaults(
        dt=1e-3,
        duration=20.0,
        amplitude={"u_s": 0.03, "i": 0.05},
        clock=0.002,
        sensors={"omega": SPEED, "P_L": PRESSURE, "P_2": PRESSURE, "P_1": PRESSURE, "omega_e": SPEED},
        validation_duration=10.0,
    )

    def coordinate_combos(self, op: OperatingPoint) -> dict[str, dict[str, float]]:
        """The ``valve`` split's fast coordinate ``dP = P_1 - P_2``, the flow valve's pressure drop.

        It takes the place of ``P_1``: with ``dP`` quasi-steady the valve passes the pump's flow
        (E3-E4: ``K_fv ssqrt(dP) = D_p theta omega_e - C_lp P_1``), and the kept ``P_2`` carries
        both line volumes' compliance against the shaft.
        """
        return {"dP": {"P_1": 1.0, "P_2": -1.0}}

    def jacobians(self, x: ArrayLike, u: ArrayLike) -> tuple[Array, Array, Array, Array]:
        """Exact ``(A, B, C, D)`` of eqs. E1-E8 at ``(x, u)``, shapes (8, 8), (8, 2), (5, 8), (5, 2)."""
        x = self._vec(x, self.nx, "x")
        self._vec(u, self.nu, "u")
        p = self.params
        we, th, P1, P2, w, PL, xm, pc = x
        K_r = _orifice_coefficient(self._p)
        A = np.zeros((8, 8))
        B = np.zeros((8, 2))
        # E1
        A[0, 0] = -(p.K_g + p.b_e) / p.J_e
        A[0, 1] = -p.D_p * P1 / p.J_e
        A[0, 2] = -p.D_p * th / p.J_e
        # E2
        A[1, 1] = -1.0 / p.tau_sw
        B[1, 0] = 1.0 / p.tau_sw
        # E3, E4: d ssqrt(dP)/d dP = 1 / (2 sqrt|dP|)
        g_fv = p.K_fv * dssqrt(P1 - P2)
        k1, k2 = p.beta / p.V_1, p.beta / p.V_2
        A[2, 0] = k1 * p.D_p * th
        A[2, 1] = k1 * p.D_p * we
        A[2, 2] = -k1 * (p.C_lp + g_fv)
        A[2, 3] = k1 * g_fv
        A[3, 2] = k2 * g_fv
        A[3, 3] = -k2 * (g_fv + p.C_lm)
        A[3, 4] = -k2 * p.D_m
        # E5: the Coulomb slope T_c sech^2(omega/eps)/eps vanishes away from rest
        th_w = math.tanh(w / p.omega_eps)
        A[4, 3] = p.D_m / p.J
        A[4, 4] = -(p.b + p.T_c * (1.0 - th_w * th_w) / p.omega_eps) / p.J
        A[4, 5] = -p.D_g / p.J
        # E6
        kL = p.beta / p.V_L
        A[5, 4] = kL * p.D_g
        A[5, 5] = -kL * (p.C_lg + K_r * xm * dssqrt(PL))
        A[5, 6] = -kL * K_r * ssqrt(PL)
        # E7: d/dz softplus = logistic
        s = logistic((PL - pc - p.p_0) / p.dp_s)
        A[6, 5] = p.k_x * s / p.tau_m
        A[6, 6] = -1.0 / p.tau_m
        A[6, 7] = -p.k_x * s / p.tau_m
        # E8
        A[7, 7] = -1.0 / p.tau_p
        B[7, 1] = p.K_i / p.tau_p
        C = np.zeros((5, 8))
        for row, col in enumerate((X_W, X_PL, X_P2, X_P1, X_WE)):
            C[row, col] = 1.0
        return A, B, C, np.zeros((5, 2))

    def load_torque(self, P_L: ArrayLike) -> Array:
        """Torque ``D_g P_L`` [N m] with which the load loop brakes the shaft (E5), for pressures [Pa]."""
        return self.params.D_g * np.asarray(P_L, dtype=float)

    def absorbed_power(self, x: ArrayLike) -> Array:
        """Hydraulic power ``D_g omega P_L`` [W] absorbed by the load loop, for states ``x`` (nx,) or (N, nx)."""
        X = np.asarray(x, dtype=float)
        return self.params.D_g * X[..., X_W] * X[..., X_PL]


def load_loop_model(plant: LoadEmulator, op: OperatingPoint | None = None) -> control.StateSpace:
    """The linearised load loop ``P_L = G_p omega + G_a i`` (E6-E8) at ``op`` (default: the operating point).

    Returns
    -------
    control.StateSpace
        Continuous, states ``P_L, x_m, p_c``, inputs ``omega`` [rad/s] and ``i`` [A] (deviations),
        output ``P_L`` [Pa]; named ``load_loop``. Column ``omega`` is the passive load ``G_p``,
        column ``i`` the actuator ``G_a``.
    """
    if not isinstance(plant, LoadEmulator):
        raise OptionError(f"plant must be a LoadEmulator, got {type(plant).__name__}")
    if op is None:
        op = plant.operating_point()
    A, B, _, _ = plant.jacobians(op.x, op.u)
    idx = [X_PL, X_XM, X_PC]
    Bs = np.column_stack([A[idx, X_W], B[idx, 1]])
    return statespace(
        A[np.ix_(idx, idx)],
        Bs,
        [[1.0, 0.0, 0.0]],
        [[0.0, 0.0]],
        0,
        input_names=["omega", "i"],
        output_names=["P_L"],
        state_names=list(LOAD_LOOP_STATES),
        name="load_loop",
    )


# ---------------------------------------------------------------------------------------------
# the actual load that the emulator reproduces (G_L)
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ActualLoadParams(Parameters):
    """The machine load felt at the emulator's shaft (docs/seed_systems.md, "actual load G_L").

    Torques are reflected to the motor shaft (through the machine's wheels and final drives). The
    torque at shaft speed ``omega`` is

        T_L = T_roll + T_grade + (b_bearing + c_roll) omega + T_soil,   tau_soil dT_soil/dt = c_soil omega - T_soil

    (rolling resistance with a speed-proportional tyre-hysteresis part, the grade, bearing and
    seal friction, and the soft-soil part of the rolling resistance, which builds up as the tyres
    sink in, with the sinkage time constant ``tau_soil``). Small signal: ``G_L(s) = [b_bearing +
    c_roll + c_soil / (tau_soil s + 1)] / D_g`` in load-loop pressure per shaft speed.
    """

    T_roll: float = param(
        3.5, "N m", "chosen", "speed-independent rolling resistance at the shaft (with T_grade: the rig's nominal load)"
    )
    T_grade: float = param(
        2.5, "N m", "chosen", "grade torque at the shaft; T_L(190 rad/s) = 12.45 N m, the rig's nominal operating load"
    )
    b_bearing: float = param(0.008, "N m s/rad", "chosen", "axle bearings, seals and final drives, reflected")
    c_roll: float = param(0.006, "N m s/rad", "chosen", "speed-proportional rolling resistance (tyre hysteresis)")
    c_soil: float = param(0.02, "N m s/rad", "chosen", "soft-soil rolling resistance per speed, after sinkage")
    tau_soil: float = param(
        0.5, "s", "chosen", "sinkage time constant of the soft-soil resistance (half a second at working speed)"
    )


def _check_load(load: ActualLoadParams | None, plant_params: LoadEmulatorParams | None):
    load = ActualLoadParams() if load is None else load
    pp = LoadEmulatorParams() if plant_params is None else plant_params
    if not isinstance(load, ActualLoadParams):
        raise OptionError(f"load must be ActualLoadParams, got {type(load).__name__}")
    if not isinstance(pp, LoadEmulatorParams):
        raise OptionError(f"plant_params must be LoadEmulatorParams, got {type(pp).__name__}")
    for n in ("b_bearing", "c_roll", "c_soil", "T_roll", "T_grade"):
        if getattr(load, n) < 0:
            raise OptionError(f"load parameter {n}={getattr(load, n)!r} must be >= 0: a resistive load absorbs power")
    if not load.tau_soil > 0:
        raise OptionError(f"tau_soil={load.tau_soil!r} must be positive (seconds)")
    return load, pp


def actual_load_pressure(
    omega: ArrayLike, *, load: ActualLoadParams | None = None, plant_params: LoadEmulatorParams | None = None
) -> Array:
    """Steady load-loop pressure ``T_L(omega) / D_g`` [Pa] that emulates the load at constant shaft speeds [rad/s]."""
    load, pp = _check_load(load, plant_params)
    w = np.asarray(omega, dtype=float)
    T = load.T_roll + load.T_grade + (load.b_bearing + load.c_roll + load.c_soil) * w
    return T / pp.D_g


def actual_load_model(
    load: ActualLoadParams | None = None, plant_params: LoadEmulatorParams | None = None
) -> control.StateSpace:
    """The reference load model ``G_L(s)`` from shaft speed to load-loop pressure (small signal).

    ``G_L(s) = [b_bearing + c_roll + c_soil / (tau_soil s + 1)] / D_g`` (see
    :class:`ActualLoadParams`): realised with the soil torque as its state.

    Returns
    -------
    control.StateSpace
        Continuous, input ``omega`` [rad/s], output ``P_L_ref`` [Pa], state ``T_soil`` [N m];
        named ``actual_load``.
    """
    load, pp = _check_load(load, plant_params)
    a = -1.0 / load.tau_soil
    return statespace(
        [[a]],
        [[load.c_soil / load.tau_soil]],
        [[1.0 / pp.D_g]],
        [[(load.b_bearing + load.c_roll) / pp.D_g]],
        0,
        input_names=["omega"],
        output_names=["P_L_ref"],
        state_names=["T_soil"],
        name="actual_load",
    )
