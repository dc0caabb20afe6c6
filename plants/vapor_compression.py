"""Vapour-compression cycle: 11-state moving-boundary model of a 5 kW R134a split unit (PLANTS.md section 4).

Structure after Alleyne, Brennan, Rasmussen, Zhang & Zhang, "Lessons in control-oriented modeling",
*IEEE Control Systems Magazine* 23(5), 2003 (four inputs, five outputs, wall and refrigerant time
scales), with a subcritical R134a cycle in place of the article's transcritical CO2 (PLANTS.md's design
decision: accurate, smooth property fits, :mod:`plants.r134a`). The moving-boundary heat-exchanger
equations are the standard ones of He & Asada, Jensen & Skogestad and Rasmussen & Alleyne.

States ``[Le1, Pe, he2, Twe1, Twe2, Lc1, Pc, hc3, Twc1, Twc2, Twc3]``: the evaporator two-phase length,
pressure and exit enthalpy with its two wall sections; the condenser desuperheating length, pressure and
exit enthalpy with its three wall sections. The condenser two-phase length ``Lc2`` is algebraic (charge
constraint) and ``Lc3 = Lc - Lc1 - Lc2``: a closed cycle conserves its charge, which would put an exact
zero eigenvalue into a 12-state model.

Model (PLANTS.md section 4, "Nonlinear model"; the labels are used in the comments):

- (Z) zones e1 (two-phase), e2 (vapour), c1 (vapour), c2 (two-phase), c3 (liquid); mean density and
  enthalpy content per zone; the two-phase zones use the Zivi slip void fraction averaged over a linear
  quality profile in closed form, the single-phase zones the properties at the mean enthalpy.
- (B) Leibniz-rule zone balances ``dm_k/dt = mdot_in - mdot_out`` and ``dH_k/dt - A L_k dP/dt =
  mdot_in h_in - mdot_out h_out + Q_k``, the interface flows (relative to the moving boundaries) being
  unknowns. ``dm_k/dt`` and ``dH_k/dt`` are ``(d(m, H)/dx_r) xdot_r`` with ``x_r = [Le1, Pe, he2, Lc1, Pc,
  hc3]``; the partial derivatives are complex-step derivatives of the zone function, exact because every
  fit is analytic. Ten balances, nine unknowns (six ``xdot_r``, three interface flows); the subcooled-zone
  mass balance is implied by charge conservation and dropped: the 9x9 linear system ``M(x) y = r(x, u)``.
- (C) charge ``Lc2 = [M0 - m_e1 - m_e2 - m_c1 - A_c (Lc - Lc1) rho_c3] / [A_c (rho_c2 - rho_c3)]``.
- (W) walls with sections that move with the phase boundaries; the wall temperature at a boundary is the
  mean of its neighbours (smooth and energy-conserving).
- (A) cross-flow air side: ``Qa_k = eps mdot_a cp_a (L_k / L) (T_a,in - Tw_k)``,
  ``eps = 1 - exp(-UA_o / (mdot_a cp_a))``, ``UA_o ~ mdot_a^0.5``; dry evaporator coil.
- (K) compressor ``mdot_k = N V_d eta_v rho_v(Pe, he2)``, ``eta_v = 0.98 - 0.04 Pc/Pe``,
  ``h_dis = he2 + cp_eff T_suc ((Pc/Pe)^e - 1) / eta_is``.
- (V) electronic expansion valve ``mdot_v = (Cd A_max) a_v sqrt(rho_l(Pc, hc3) (Pc - Pe))``, isenthalpic.

The model does not switch zones: :class:`ZoneCollapse` is raised when a zone becomes shorter than
``L_min`` (2 cm).

Implementation. The equations are written once, in scalar style, as the functions :func:`_zones`,
:func:`_balances`, :func:`_walls` and :func:`_outputs` (``numba.extending.register_jitable``). Two
drivers run them:

- a numba kernel (:func:`_rhs_kernel`) for simulation: six complex zone evaluations give the zone
  Jacobian, a pivoted Gaussian elimination solves the 9x9 system (about 14 us per evaluation);
- numpy, vectorised over a batch of states, for the exact state Jacobian (:meth:`jacobians`): a complex
  step of the whole right-hand side, in which the zone function runs on dual numbers whose value and
  derivative parts carry the inner complex step, so that the Jacobian has no truncation error; and for
  the outputs along a trajectory.

Why numba: the issue asks for a numpy plant and numba only if numpy is too slow. A fully vectorised
numpy right-hand side (fits batched over both pressures and the six complex directions) still cost
about 0.25 ms per evaluation and 4-7 s for the 600 s PRBS record (PLANTS.md: 1.3 ms and 16-18 s); the
kernel takes about 0.3 s for the record (``bench/bench_plants_vcc.py``), and the workbench run has one
minute for all plants. The numpy driver that remains (scalar-style code applied to arrays) costs about
0.7 ms per state; tests check that the two drivers agree to rounding.

Deviations from PLANTS.md: none in the equations. The property fits are refitted by
``tools/fit_r134a.py`` (Chebyshev-node least squares, 2-D degree (6, 4)) and are 2-10x more accurate than
the ones PLANTS.md quotes; the tuned charge and valve area therefore differ from PLANTS.md's in the
fourth digit (tested).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np
import scipy.optimize
from numba import njit
from numba.extending import register_jitable
from numpy.typing import ArrayLike, NDArray

from plants._integrate import RHS_SIG
from plants.base import Channel, Integrator, OperatingPoint, Parameters, Plant, Split, kernel_array, param
from plants.r134a import load_fits, log_pressure, poly, poly2
from plants.rig import RigDefaults, Sensor
from sysid.errors import DimensionError, OptionError, PlantError

__all__ = ["VaporCompression", "VaporCompressionParams", "ZoneCollapse", "CycleState", "DesignPoint"]

Array = NDArray[np.float64]


class ZoneCollapse(PlantError):
    """A heat-exchanger zone shrank below ``L_min``: the moving-boundary model (no zone switching) is invalid."""


# ---------------------------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class VaporCompressionParams(Parameters):
    """Parameters of the R134a cycle (PLANTS.md section 4, "Parameters": a 5 kW residential split unit)."""

    # evaporator
    Le: float = param(8.0, "m", "chosen", "evaporator circuit length")
    n_e: float = param(4.0, "1", "chosen", "evaporator parallel circuits")
    D_e: float = param(8e-3, "m", "chosen", "evaporator tube inner diameter")
    alpha_e_tp: float = param(3000.0, "W/(m^2 K)", "chosen", "evaporator two-phase heat-transfer coefficient")
    alpha_e_v: float = param(400.0, "W/(m^2 K)", "chosen", "evaporator vapour heat-transfer coefficient")
    UA_e: float = param(600.0, "W/K", "chosen", "evaporator air-side conductance at m_ae_ref")
    m_ae_ref: float = param(0.35, "kg/s", "chosen", "evaporator air flow at which UA_e holds")
    cw_e: float = param(900.0, "J/(m K)", "chosen", "evaporator wall heat capacity per length (7.2 kJ/K)")
    Ta_e_in: float = param(299.85, "K", "chosen", "evaporator air inlet temperature (26.7 C)")
    # condenser
    Lc: float = param(12.0, "m", "chosen", "condenser circuit length")
    n_c: float = param(3.0, "1", "chosen", "condenser parallel circuits")
    D_c: float = param(8e-3, "m", "chosen", "condenser tube inner diameter")
    alpha_c_v: float = param(600.0, "W/(m^2 K)", "chosen", "condenser vapour heat-transfer coefficient")
    alpha_c_tp: float = param(2500.0, "W/(m^2 K)", "chosen", "condenser two-phase heat-transfer coefficient")
    alpha_c_l: float = param(500.0, "W/(m^2 K)", "chosen", "condenser liquid heat-transfer coefficient")
    UA_c: float = param(1100.0, "W/K", "chosen", "condenser air-side conductance at m_ac_ref")
    m_ac_ref: float = param(0.70, "kg/s", "chosen", "condenser air flow at which UA_c holds")
    cw_c: float = param(1000.0, "J/(m K)", "chosen", "condenser wall heat capacity per length (12 kJ/K)")
    Ta_c_in: float = param(308.15, "K", "chosen", "condenser air inlet temperature (35 C)")
    UA_exp: float = param(0.5, "1", "chosen", "air-side conductance exponent, UA ~ m_a^UA_exp")
    cpa: float = param(1006.0, "J/(kg K)", "chosen", "specific heat of air")
    # compressor
    Vd: float = param(50e-6, "m^3/rev", "chosen", "compressor displacement")
    eta_v0: float = param(0.98, "1", "chosen", "volumetric efficiency eta_v = eta_v0 - eta_v1 Pc/Pe")
    eta_v1: float = param(0.04, "1", "chosen", "volumetric efficiency slope")
    eta_is: float = param(0.70, "1", "chosen", "isentropic efficiency")
    cp_eff: float = param(
        533.0,
        "J/(kg K)",
        "fitted to CoolProp isentropic data (PLANTS.md; max error 6 %)",
        "effective cp of the isentropic-rise model",
    )
    e_is: float = param(
        0.1305,
        "1",
        "fitted to CoolProp isentropic data (PLANTS.md)",
        "pressure-ratio exponent of the isentropic-rise model",
    )
    # tuned for SH = 10 K, SC = 5 K at the nominal inputs (PLANTS.md: 0.7012 kg, 2.094e-6 m^2)
    M0: float = param(0.70107407, "kg", "derived: design_point()", "refrigerant charge")
    CdA_max: float = param(2.09441067e-06, "m^2", "derived: design_point()", "EEV discharge coefficient x full area")
    # model validity
    L_min: float = param(0.02, "m", "chosen (PLANTS.md)", "shortest zone before ZoneCollapse is raised")


#: Indices into the constant vector: the parameters in field order, then derived quantities
_DERIVED = ("A_e", "p_e", "A_c", "p_c")
P = IntEnum(
    "P", {n: i for i, n in enumerate([f.name for f in dataclasses.fields(VaporCompressionParams)] + list(_DERIVED))}
)


def _constants(p: VaporCompressionParams) -> Array:
    """The constant vector of the kernels: ``p.vector()`` followed by the derived quantities ``_DERIVED``."""
    return np.concatenate(
        [
            p.vector(),
            [
                p.n_e * math.pi * p.D_e**2 / 4,  # A_e = 2.01e-4 m^2 (PLANTS.md)
                p.n_e * math.pi * p.D_e,  # p_e = 0.1005 m
                p.n_c * math.pi * p.D_c**2 / 4,  # A_c = 1.51e-4 m^2
                p.n_c * math.pi * p.D_c,  # p_c = 0.0754 m
            ],
        ]
    )


#: Results of :func:`_zones`, in order. The first NJ need their x_r-Jacobian: the nine balanced zone
#: quantities in the row order of M, then Lc2.
_ZKEYS = (
    "m_e1", "m_e2", "H_e1", "H_e2", "m_c1", "m_c2", "H_c1", "H_c2", "H_c3", "Lc2",
    "Tsat_e", "T_e2", "T_c1", "Tsat_c", "T_c3",
    "hg_e", "hg_c", "hf_c", "rho_suc", "h_dis", "rho_v",
    "T_suc", "m_c3", "hf_e", "T_lv", "x_in", "Lc3",
)  # fmt: skip
Z = IntEnum("Z", {n: i for i, n in enumerate(_ZKEYS)})
NZ = len(Z)
NJ = 10
#: refrigerant states x_r = [Le1, Pe, he2, Lc1, Pc, hc3] in the state vector
XR = np.array([0, 1, 2, 5, 6, 7])
#: complex-step sizes relative to the state scales: inner (zone Jacobian) and outer (state Jacobian)
H_INNER = 1e-20
H_OUTER = 1e-20
#: Zivi slip ratio S = (rho_f/rho_g)^(1/3) gives gamma = x / (x + (1 - x) (rho_g/rho_f)^(2/3))
ZIVI = 2.0 / 3.0
#: energy balances are scaled by 1e-5 kg/J so that the rows of M have similar sizes for the pivoting
EW = 1e-5
ZONE_NAMES = (
    "e1 (evaporator two-phase)",
    "e2 (evaporator vapour)",
    "c1 (condenser vapour)",
    "c2 (condenser two-phase)",
    "c3 (condenser liquid)",
)


# ---------------------------------------------------------------------------------------------
# the model, written once (scalar style: numba scalars, or numpy arrays / dual numbers elementwise)
# ---------------------------------------------------------------------------------------------
@register_jitable
def _zones(Le1: Any, Pe: Any, he2: Any, Lc1: Any, Pc: Any, hc3: Any, c: Array, S: Array, FV: Array, FL: Array,
           FS: Array) -> tuple[Any, ...]:  # fmt: skip
    """Zone masses, enthalpy contents, Lc2 and the refrigerant temperatures and densities (Z), (K), (C).

    Parameters
    ----------
    Le1, Pe, he2, Lc1, Pc, hc3 : scalars or arrays of one shape (real, complex or dual)
        The refrigerant states x_r.
    c : ndarray
        Constant vector (:func:`_constants`, indexed by :class:`P`).
    S, FV, FL, FS : ndarray
        The R134a fits (:class:`plants.r134a.R134aFits` ``sat``, ``vap``, ``liq``, ``scal``).

    Returns
    -------
    tuple of NZ values, in the order of :class:`Z`
    """
    vap_span, liq_span = FS[2], FS[3]
    # saturation at both pressures (fits: 7th-order polynomials in t = scaled ln P)
    t_e = log_pressure(Pe, FS)
    t_c = log_pressure(Pc, FS)
    Tsat_e, rf_e, lrg_e = poly(S[0], t_e), poly(S[1], t_e), poly(S[2], t_e)
    hf_e, hg_e = poly(S[3], t_e), poly(S[4], t_e)
    Tsat_c, rf_c, lrg_c = poly(S[0], t_c), poly(S[1], t_c), poly(S[2], t_c)
    hf_c, hg_c = poly(S[3], t_c), poly(S[4], t_c)
    rg_e = np.exp(lrg_e)
    rg_c = np.exp(lrg_c)

    # evaporator vapour: compressor suction (Pe, he2) and zone-mean h_e2 = (h_g + he2)/2 (Z, e2);
    # vapour fit T = Tsat + q poly2, rho = rho_g exp(q poly2), q = (h - h_g)/span
    q = (he2 - hg_e) * (1.0 / vap_span)
    T_suc = Tsat_e + q * poly2(FV[0], t_e, q)
    rho_suc = rg_e * np.exp(q * poly2(FV[1], t_e, q))
    q2 = 0.5 * q
    h_e2 = 0.5 * (hg_e + he2)
    T_e2 = Tsat_e + q2 * poly2(FV[0], t_e, q2)
    rho_e2 = rg_e * np.exp(q2 * poly2(FV[1], t_e, q2))

    # compressor discharge (K): dh_is = cp_eff T_suc ((Pc/Pe)^e - 1), h_dis = he2 + dh_is / eta_is
    dh_is = c[P.cp_eff] * T_suc * (np.exp(c[P.e_is] * np.log(Pc / Pe)) - 1.0)
    h_dis = he2 + dh_is * (1.0 / c[P.eta_is])

    # condenser vapour at the c1 mean h = (h_dis + h_g)/2 (Z, c1)
    h_c1 = 0.5 * (h_dis + hg_c)
    q = (h_dis - hg_c) * (0.5 / vap_span)
    T_c1 = Tsat_c + q * poly2(FV[0], t_c, q)
    rho_c1 = rg_c * np.exp(q * poly2(FV[1], t_c, q))
    # subcooled liquid at the c3 mean h = (h_f + hc3)/2 (Z, c3) and at the valve inlet hc3 (V);
    # liquid fit T = Tsat + q poly2, rho = rho_f exp(q poly2), q = (h - h_f)/span <= 0
    h_c3 = 0.5 * (hf_c + hc3)
    q = (hc3 - hf_c) * (1.0 / liq_span)
    T_lv = Tsat_c + q * poly2(FL[0], t_c, q)
    rho_v = rf_c * np.exp(q * poly2(FL[1], t_c, q))
    q = 0.5 * q
    T_c3 = Tsat_c + q * poly2(FL[0], t_c, q)
    rho_c3 = rf_c * np.exp(q * poly2(FL[1], t_c, q))

    # two-phase zones (Z): Zivi void fraction gamma(x) = x/(mu + (1 - mu) x), mu = (rho_g/rho_f)^(2/3),
    # averaged over a linear quality profile: with F(x) = x/(1-mu) - mu ln(mu + (1-mu) x)/(1-mu)^2,
    # gamma_bar = [F(1) - F(x_lo)]/(1 - x_lo) = 1/(1-mu) + mu ln(mu + (1-mu) x_lo)/((1-mu)^2 (1 - x_lo)),
    # from x_lo = x_in (evaporator inlet, isenthalpic valve) and x_lo = 0 (condenser outlet)
    x_in = (hc3 - hf_e) / (hg_e - hf_e)
    mu = np.exp(ZIVI * (lrg_e - np.log(rf_e)))
    om = 1.0 - mu
    g_e = 1.0 / om + mu * np.log(mu + om * x_in) / (om * om * (1.0 - x_in))
    rho_e1 = rf_e + g_e * (rg_e - rf_e)  # gamma rho_g + (1 - gamma) rho_f
    rh_e1 = rf_e * hf_e + g_e * (rg_e * hg_e - rf_e * hf_e)  # gamma rho_g h_g + (1 - gamma) rho_f h_f
    mu = np.exp(ZIVI * (lrg_c - np.log(rf_c)))
    om = 1.0 - mu
    g_c = 1.0 / om + mu * np.log(mu) / (om * om)
    rho_c2 = rf_c + g_c * (rg_c - rf_c)
    rh_c2 = rf_c * hf_c + g_c * (rg_c * hg_c - rf_c * hf_c)

    # zone masses m_k = A L_k rho_k and enthalpy contents H_k = A L_k (rho h)_k (Z)
    A_e, A_c, Lc = c[P.A_e], c[P.A_c], c[P.Lc]
    m_e1 = A_e * Le1 * rho_e1
    H_e1 = A_e * Le1 * rh_e1
    m_e2 = A_e * (c[P.Le] - Le1) * rho_e2
    H_e2 = m_e2 * h_e2
    m_c1 = A_c * Lc1 * rho_c1
    H_c1 = m_c1 * h_c1
    # charge constraint (C): M0 = sum of the zone masses, linear in Lc2
    Lc2 = (c[P.M0] - m_e1 - m_e2 - m_c1 - A_c * (Lc - Lc1) * rho_c3) / (A_c * (rho_c2 - rho_c3))
    Lc3 = Lc - Lc1 - Lc2
    m_c2 = A_c * Lc2 * rho_c2
    H_c2 = A_c * Lc2 * rh_c2
    m_c3 = A_c * Lc3 * rho_c3
    H_c3 = m_c3 * h_c3
    return (
        m_e1, m_e2, H_e1, H_e2, m_c1, m_c2, H_c1, H_c2, H_c3, Lc2,
        Tsat_e, T_e2, T_c1, Tsat_c, T_c3,
        hg_e, hg_c, hf_c, rho_suc, h_dis, rho_v,
        T_suc, m_c3, hf_e, T_lv, x_in, Lc3,
    )  # fmt: skip


@register_jitable
def _air(m_a: Any, UA_ref: float, m_ref: float, c: Array) -> Any:
    """Air-side capacity rate times effectiveness (A): ``eps m_a cp_a``, ``eps = 1 - exp(-UA/(m_a cp_a))``,
    ``UA = UA_ref (m_a / m_ref)^UA_exp``."""
    C = m_a * c[P.cpa]
    UA = UA_ref * np.exp(c[P.UA_exp] * np.log(m_a / m_ref))
    return (1.0 - np.exp(-UA / C)) * C


@register_jitable
def _balances(x: Array, u: Array, V: Array, D: Array, c: Array, M: Array, r: Array) -> None:
    """Fill the 9x9 system ``M y = r`` of the zone balances (B).

    ``y = [Le1', Pe', he2', Lc1', Pc', hc3', m_e12, m_c12, m_c23]`` (the interface flows relative to the
    moving boundaries); rows ``m_e1, m_e2, H_e1, H_e2, m_c1, m_c2, H_c1, H_c2, H_c3`` (the m_c3 balance is
    implied by the charge constraint); energy rows scaled by ``EW``. ``x[i]``, ``u[i]``, ``V[k]``,
    ``D[k, j]`` are scalars (numba) or batch arrays, and ``M[i, j]``, ``r[i]`` are written accordingly.
    """
    Le1, Pe, he2, Twe1, Twe2, Lc1, Pc, hc3, Twc1, Twc2, Twc3 = (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7],
                                                                  x[8], x[9], x[10])  # fmt: skip
    A_e, A_c, p_e, p_c = c[P.A_e], c[P.A_c], c[P.p_e], c[P.p_c]
    Lc2 = V[Z.Lc2]
    Le2 = c[P.Le] - Le1
    Lc3 = c[P.Lc] - Lc1 - Lc2
    # compressor (K) and valve (V): mdot_v = CdA a_v sqrt(rho_l (Pc - Pe)); Pc > Pe in the valid range
    m_k = u[0] * c[P.Vd] * (c[P.eta_v0] - c[P.eta_v1] * Pc / Pe) * V[Z.rho_suc]
    m_v = c[P.CdA_max] * u[1] * np.sqrt(V[Z.rho_v] * (Pc - Pe))
    # heat into the refrigerant, Q_k = alpha_k p_i L_k (Tw_k - T_r,k) (B)
    Q_e1 = c[P.alpha_e_tp] * p_e * Le1 * (Twe1 - V[Z.Tsat_e])
    Q_e2 = c[P.alpha_e_v] * p_e * Le2 * (Twe2 - V[Z.T_e2])
    Q_c1 = c[P.alpha_c_v] * p_c * Lc1 * (Twc1 - V[Z.T_c1])
    Q_c2 = c[P.alpha_c_tp] * p_c * Lc2 * (Twc2 - V[Z.Tsat_c])
    Q_c3 = c[P.alpha_c_l] * p_c * Lc3 * (Twc3 - V[Z.T_c3])
    hg_e, hg_c, hf_c = V[Z.hg_e], V[Z.hg_c], V[Z.hf_c]
    # dm_k/dt = (dm_k/dx_r) xdot_r and dH_k/dt = (dH_k/dx_r) xdot_r (complex-step Jacobian D)
    for j in range(6):
        for i in range(2):
            M[i, j] = D[i, j]
            M[i + 4, j] = D[i + 4, j]
        M[2, j] = EW * D[2, j]
        M[3, j] = EW * D[3, j]
        M[6, j] = EW * D[6, j]
        M[7, j] = EW * D[7, j]
        M[8, j] = EW * D[8, j]
    # dH_k/dt - A L_k dP/dt (pressure columns: Pe = 1, Pc = 4)
    M[2, 1] = M[2, 1] - EW * A_e * Le1
    M[3, 1] = M[3, 1] - EW * A_e * Le2
    M[6, 4] = M[6, 4] - EW * A_c * Lc1
    M[7, 4] = M[7, 4] - EW * A_c * Lc2
    M[8, 4] = M[8, 4] - EW * A_c * Lc3
    # interface flows: m_e12 (column 6) leaves e1 with h_g and enters e2; m_c12 (7) leaves c1 with h_g and
    # enters c2; m_c23 (8) leaves c2 with h_f and enters c3
    M[0, 6] = 1.0
    M[1, 6] = -1.0
    M[2, 6] = EW * hg_e
    M[3, 6] = -EW * hg_e
    M[4, 7] = 1.0
    M[5, 7] = -1.0
    M[5, 8] = 1.0
    M[6, 7] = EW * hg_c
    M[7, 7] = -EW * hg_c
    M[7, 8] = EW * hf_c
    M[8, 8] = -EW * hf_c
    # the flows across the fixed ends: valve into e1 with h = hc3 (isenthalpic), compressor out of e2 with
    # he2 and into c1 with h_dis, valve out of c3 with hc3
    r[0] = m_v
    r[1] = -m_k
    r[2] = EW * (m_v * hc3 + Q_e1)
    r[3] = EW * (Q_e2 - m_k * he2)
    r[4] = m_k
    r[5] = 0.0 * m_k
    r[6] = EW * (m_k * V[Z.h_dis] + Q_c1)
    r[7] = EW * Q_c2
    r[8] = EW * (Q_c3 - m_v * hc3)


@register_jitable
def _walls(x: Array, u: Array, y: Array, V: Array, D: Array, c: Array, out: Array) -> None:
    """The state derivative from the solution ``y`` of the balances, with the wall equations (W) and (A).

    ``c_w L_1 dTw_1/dt = Qa_1 - Q_1 + c_w (Tb_12 - Tw_1) dL_1/dt``,
    ``c_w L_2 dTw_2/dt = Qa_2 - Q_2 - c_w (Tb_12 - Tw_2) dL_1/dt + c_w (Tb_23 - Tw_2) (dL_1/dt + dL_2/dt)``,
    ``c_w L_3 dTw_3/dt = Qa_3 - Q_3 - c_w (Tb_23 - Tw_3) (dL_1/dt + dL_2/dt)``, ``Tb`` the neighbours' mean;
    the evaporator uses the first two with ``dL_2/dt = -dL_1/dt``.
    """
    Le1, Twe1, Twe2, Lc1, Twc1, Twc2, Twc3 = x[0], x[3], x[4], x[5], x[8], x[9], x[10]
    p_e, p_c = c[P.p_e], c[P.p_c]
    Lc2 = V[Z.Lc2]
    Le2 = c[P.Le] - Le1
    Lc3 = c[P.Lc] - Lc1 - Lc2
    for j in range(6):
        out[XR[j]] = y[j]
    Le1_d, Lc1_d = y[0], y[3]
    # dLc2/dt = grad Lc2 . xdot_r (C)
    Lc2_d = D[9, 0] * y[0]
    for j in range(1, 6):
        Lc2_d = Lc2_d + D[9, j] * y[j]
    # air side (A) per unit coil length: eps m_a cp_a / L
    Ce = _air(u[2], c[P.UA_e], c[P.m_ae_ref], c) / c[P.Le]
    Cc = _air(u[3], c[P.UA_c], c[P.m_ac_ref], c) / c[P.Lc]
    # net heat into each wall section per unit length: Qa_k/L_k - Q_k/L_k
    q_e1 = Ce * (c[P.Ta_e_in] - Twe1) - c[P.alpha_e_tp] * p_e * (Twe1 - V[Z.Tsat_e])
    q_e2 = Ce * (c[P.Ta_e_in] - Twe2) - c[P.alpha_e_v] * p_e * (Twe2 - V[Z.T_e2])
    q_c1 = Cc * (c[P.Ta_c_in] - Twc1) - c[P.alpha_c_v] * p_c * (Twc1 - V[Z.T_c1])
    q_c2 = Cc * (c[P.Ta_c_in] - Twc2) - c[P.alpha_c_tp] * p_c * (Twc2 - V[Z.Tsat_c])
    q_c3 = Cc * (c[P.Ta_c_in] - Twc3) - c[P.alpha_c_l] * p_c * (Twc3 - V[Z.T_c3])
    # moving-boundary terms, e.g. (Tb_12 - Tw_1) dL_1/dt = (Tw_2 - Tw_1)/2 dL_1/dt
    b_e = 0.5 * (Twe2 - Twe1) * Le1_d
    b_c12 = 0.5 * (Twc2 - Twc1) * Lc1_d
    b_c23 = 0.5 * (Twc3 - Twc2) * (Lc1_d + Lc2_d)
    out[3] = q_e1 / c[P.cw_e] + b_e / Le1
    out[4] = q_e2 / c[P.cw_e] + b_e / Le2
    out[8] = q_c1 / c[P.cw_c] + b_c12 / Lc1
    out[9] = q_c2 / c[P.cw_c] + (b_c12 + b_c23) / Lc2
    out[10] = q_c3 / c[P.cw_c] + b_c23 / Lc3


@register_jitable
def _outputs(x: Array, u: Array, V: Array, c: Array, out: Array) -> None:
    """Outputs ``[SH, Pe, Pc, T_air_e, T_air_c]``: superheat and the mixed exit air temperatures (A),
    ``T_out = T_in - sum_k Qa_k / (m_a cp_a)``."""
    Le1, Lc1, Lc2 = x[0], x[5], V[Z.Lc2]
    Le, Lc = c[P.Le], c[P.Lc]
    Tw_e = (Le1 * x[3] + (Le - Le1) * x[4]) / Le  # face-weighted mean wall temperatures
    Tw_c = (Lc1 * x[8] + Lc2 * x[9] + (Lc - Lc1 - Lc2) * x[10]) / Lc
    Ce = _air(u[2], c[P.UA_e], c[P.m_ae_ref], c)
    Cc = _air(u[3], c[P.UA_c], c[P.m_ac_ref], c)
    out[0] = V[Z.T_suc] - V[Z.Tsat_e]
    out[1] = x[1]
    out[2] = x[6]
    out[3] = c[P.Ta_e_in] - Ce * (c[P.Ta_e_in] - Tw_e) / (u[2] * c[P.cpa])
    out[4] = c[P.Ta_c_in] - Cc * (c[P.Ta_c_in] - Tw_c) / (u[3] * c[P.cpa])


# ---------------------------------------------------------------------------------------------
# the compiled driver
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _solve(M: Array, r: Array) -> Array:  # pragma: no cover - compiled
    """Solve ``M y = r`` (n x n, overwritten) by Gaussian elimination with partial pivoting."""
    n = r.shape[0]
    for k in range(n):
        p = k
        for i in range(k + 1, n):
            if abs(M[i, k]) > abs(M[p, k]):
                p = i
        if p != k:
            for j in range(n):
                M[k, j], M[p, j] = M[p, j], M[k, j]
            r[k], r[p] = r[p], r[k]
        inv = 1.0 / M[k, k]
        for i in range(k + 1, n):
            f = M[i, k] * inv
            if f != 0.0:
                for j in range(k + 1, n):
                    M[i, j] -= f * M[k, j]
                r[i] -= f * r[k]
    y = np.empty(n)
    for k in range(n - 1, -1, -1):
        s = r[k]
        for j in range(k + 1, n):
            s -= M[k, j] * y[j]
        y[k] = s / M[k, k]
    return y


@njit(cache=True)
def _rhs_kernel(x, u, c, S, FV, FL, FS, h, out, L):  # pragma: no cover - compiled
    """``f(x, u)`` into ``out`` (11,). Returns -1; or the index of the first collapsed zone (lengths in
    ``L``), or 5 / 6 when Pe / Pc is outside the range of the property fits.

    The zone Jacobian is a complex step: :func:`_zones` at ``x_r + i h_k e_k`` for the six directions.
    """
    for i in range(2):  # pressures inside the range of the property fits: |t| <= 1
        if not abs(log_pressure(x[1 + 5 * i], FS)) <= 1.0 + 1e-12:
            return 5 + i
    V = np.empty(NZ)
    D = np.empty((NJ, 6))
    xr = np.empty(6, dtype=np.complex128)
    for k in range(6):
        for j in range(6):
            xr[j] = x[XR[j]]
        xr[k] += 1j * h[k]
        z = _zones(xr[0], xr[1], xr[2], xr[3], xr[4], xr[5], c, S, FV, FL, FS)
        if k == 0:
            for i in range(NZ):
                V[i] = z[i].real
        for i in range(NJ):
            D[i, k] = z[i].imag / h[k]
    L[0] = x[0]
    L[1] = c[P.Le] - x[0]
    L[2] = x[5]
    L[3] = V[Z.Lc2]
    L[4] = V[Z.Lc3]
    for i in range(5):
        if not L[i] >= c[P.L_min]:  # also NaN
            return i
    M = np.zeros((9, 9))
    r = np.empty(9)
    _balances(x, u, V, D, c, M, r)
    y = _solve(M, r)
    _walls(x, u, y, V, D, c, out)
    return -1


@njit(cache=True)
def _jac_kernel(x, u, c, S, FV, FL, FS, h, dx, J, L):  # pragma: no cover - compiled
    """Forward-difference state Jacobian ``J`` (11, 11) with steps ``dx``; returns the kernel's status."""
    n = x.size
    f0 = np.empty(n)
    f1 = np.empty(n)
    s = _rhs_kernel(x, u, c, S, FV, FL, FS, h, f0, L)
    if s >= 0:
        return s
    xp = x.copy()
    for j in range(n):
        xp[j] = x[j] + dx[j]
        s = _rhs_kernel(xp, u, c, S, FV, FL, FS, h, f1, L)
        if s >= 0:
            return s
        for i in range(n):
            J[i, j] = (f1[i] - f0[i]) / dx[j]
        xp[j] = x[j]
    return -1


#: the packed parameter vector of the RHS_SIG kernels: a header of the arrays' sizes, then the arrays
_PACK_HEADER = 11


def _pack(c: Array, fits: tuple[Array, Array, Array, Array], h: Array) -> Array:
    """``[len c, sat rows, sat cols, vap dims (3), liq dims (3), len scal, len h, c, sat, vap, liq, scal, h]``:
    the constants, property fits and inner steps in one vector (:func:`_unpack`)."""
    sat, vap, liq, scal = fits
    head = [c.size, *sat.shape, *vap.shape, *liq.shape, scal.size, h.size]
    return np.concatenate([np.asarray(head, dtype=float), c, sat.ravel(), vap.ravel(), liq.ravel(), scal, h])


@njit(cache=True)
def _unpack(p):  # pragma: no cover - compiled
    """The views ``(c, S, FV, FL, FS, h)`` of a vector made by :func:`_pack`."""
    n = [int(p[i]) for i in range(_PACK_HEADER)]
    a = _PACK_HEADER
    c = p[a : a + n[0]]
    a += n[0]
    S = p[a : a + n[1] * n[2]].reshape((n[1], n[2]))
    a += n[1] * n[2]
    FV = p[a : a + n[3] * n[4] * n[5]].reshape((n[3], n[4], n[5]))
    a += n[3] * n[4] * n[5]
    FL = p[a : a + n[6] * n[7] * n[8]].reshape((n[6], n[7], n[8]))
    a += n[6] * n[7] * n[8]
    FS = p[a : a + n[9]]
    a += n[9]
    return c, S, FV, FL, FS, p[a : a + n[10]]


def _packed_rhs(x, u, p, out):  # pragma: no cover - compiled by _packed_kernels
    """``f(x, u)`` in the :data:`plants._integrate.RHS_SIG` form on the packed vector: NaN where the
    kernel refuses the state (a collapsed zone, a pressure outside the fits; :meth:`VaporCompression.rhs`
    names it)."""
    c, S, FV, FL, FS, h = _unpack(p)
    if _rhs_kernel(x, u, c, S, FV, FL, FS, h, out, np.empty(5)) >= 0:
        out[:] = np.nan


def _packed_output(x, u, p, y):  # pragma: no cover - compiled by _packed_kernels
    """The outputs ``h(x, u)`` in the :data:`plants._integrate.RHS_SIG` form on the packed vector."""
    c, S, FV, FL, FS, _ = _unpack(p)
    z = _zones(x[XR[0]], x[XR[1]], x[XR[2]], x[XR[3]], x[XR[4]], x[XR[5]], c, S, FV, FL, FS)
    V = np.empty(NZ)
    for i in range(NZ):
        V[i] = z[i]
    _outputs(x, u, V, c, y)


@functools.cache
def _packed_kernels() -> tuple[Any, Any]:
    """``(f, h)``: :func:`_packed_rhs` and :func:`_packed_output` compiled for
    :data:`plants._integrate.RHS_SIG` on first use (not at import: the kernel takes seconds to compile
    on a cold numba cache, and only the compiled quasi-steady-state solver needs this form)."""
    return njit(RHS_SIG, cache=True)(_packed_rhs), njit(RHS_SIG, cache=True)(_packed_output)


# ---------------------------------------------------------------------------------------------
# dual numbers over the complex numbers (for the exact state Jacobian, numpy driver)
# ---------------------------------------------------------------------------------------------
class _Dual:
    """``a + b eps`` with ``eps^2 = 0``; ``a`` and ``b`` are (complex) arrays of one shape.

    The exact state Jacobian is a complex step of the right-hand side; the zone function inside it needs a
    second, independent derivative direction for its own complex step. Carrying the outer direction as a
    dual part (first-order forward-mode differentiation, exact) keeps both free of truncation and
    cancellation error. Only what :func:`_zones` and the fits use is implemented: ``+ - * /`` and the
    ufuncs ``exp`` and ``log``.
    """

    __slots__ = ("a", "b")
    __array_priority__ = 1000

    def __init__(self, a: Any, b: Any) -> None:
        self.a = a
        self.b = b

    @staticmethod
    def _parts(x: Any) -> tuple[Any, Any]:
        return (x.a, x.b) if isinstance(x, _Dual) else (x, 0.0)

    def __add__(self, o: Any) -> _Dual:
        a, b = self._parts(o)
        return _Dual(self.a + a, self.b + b)

    __radd__ = __add__

    def __sub__(self, o: Any) -> _Dual:
        a, b = self._parts(o)
        return _Dual(self.a - a, self.b - b)

    def __rsub__(self, o: Any) -> _Dual:
        a, b = self._parts(o)
        return _Dual(a - self.a, b - self.b)

    def __mul__(self, o: Any) -> _Dual:
        a, b = self._parts(o)
        return _Dual(self.a * a, self.a * b + self.b * a)

    __rmul__ = __mul__

    def __truediv__(self, o: Any) -> _Dual:
        a, b = self._parts(o)
        q = self.a / a
        return _Dual(q, (self.b - q * b) / a)

    def __rtruediv__(self, o: Any) -> _Dual:
        a, b = self._parts(o)
        q = a / self.a
        return _Dual(q, (b - q * self.b) / self.a)

    def __neg__(self) -> _Dual:
        return _Dual(-self.a, -self.b)

    def __array_ufunc__(self, ufunc: Any, method: str, *inputs: Any, **kwargs: Any) -> Any:
        if method != "__call__" or kwargs:
            return NotImplemented
        if ufunc is np.exp:
            e = np.exp(self.a)
            return _Dual(e, e * self.b)
        if ufunc is np.log:
            return _Dual(np.log(self.a), self.b / self.a)
        ops = {np.add: "add", np.subtract: "sub", np.multiply: "mul", np.true_divide: "truediv"}
        if ufunc in ops and len(inputs) == 2:
            x, y = inputs
            if isinstance(x, _Dual):
                return getattr(x, f"__{ops[ufunc]}__")(y)
            return getattr(y, f"__r{ops[ufunc]}__")(x)
        return NotImplemented


# ---------------------------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CycleState:
    """Derived cycle quantities at a state and input (:meth:`VaporCompression.cycle`). SI units.

    Attributes
    ----------
    Lc2, Lc3 : float
        Condenser two-phase and subcooled lengths [m].
    superheat, subcooling : float
        ``T(Pe, he2) - Tsat(Pe)`` and ``Tsat(Pc) - T(Pc, hc3)`` [K].
    x_in : float
        Evaporator inlet quality.
    m_comp, m_valve : float
        Compressor and valve mass flows [kg/s].
    Q_e, Q_c, W : float
        Air-side evaporator load, condenser heat rejection, compressor power [W].
    COP : float
        ``Q_e / W``.
    energy_balance : float
        ``Q_e + W - Q_c`` [W] from the air sides and the compressor (zero at a steady state).
    T_dis : float
        Discharge temperature [K].
    charge : dict
        Zone masses [kg] (``m_e1 ... m_c3``).
    """

    Lc2: float
    Lc3: float
    superheat: float
    subcooling: float
    x_in: float
    m_comp: float
    m_valve: float
    Q_e: float
    Q_c: float
    W: float
    COP: float
    energy_balance: float
    T_dis: float
    charge: Mapping[str, float]


@dataclass(frozen=True)
class DesignPoint:
    """Result of :meth:`VaporCompression.design_point`.

    Attributes
    ----------
    M0 : float
        Charge [kg] that gives the target superheat and subcooling at the inputs.
    CdA_max : float
        EEV ``Cd * A_max`` [m^2].
    params : VaporCompressionParams
        The parameters with the tuned ``M0`` and ``CdA_max``.
    operating_point : OperatingPoint
        The steady state of the tuned plant.
    superheat, subcooling : float
        Achieved values [K].
    """

    M0: float
    CdA_max: float
    params: VaporCompressionParams
    operating_point: OperatingPoint
    superheat: float
    subcooling: float


# ---------------------------------------------------------------------------------------------
# the plant
# ---------------------------------------------------------------------------------------------
_SENSORS = {
    # Each 1 Hz sample is the mean of a 1 kHz acquisition, which divides the per-reading noise by
    # sqrt(1000) ~ 32; the figures below are per 1 Hz sample and keep a margin for drift and pick-up
    # over that ideal. (With per-reading noise -- 0.05 % FS on the transducers, 0.05 K on the
    # thermocouples -- the sensors alone cap the measured fit of Pc at 77 % and of T_air_c at 61-69 %
    # for any model, the exact linearisation included: sysid/recipes.py, vapor_compression.)
    # superheat from a suction RTD and the Pe transducer
    "SH": Sensor(noise_std=0.02, resolution=0.001),
    # 0-10 bar and 0-30 bar pressure transducers (0.05 % FS per reading), 16-bit ADC
    "Pe": Sensor(noise_std=100.0, resolution=15.0),
    "Pc": Sensor(noise_std=300.0, resolution=45.0),
    # RTDs on the air outlets (mixed-air grids)
    "T_air_e": Sensor(noise_std=0.01, resolution=0.001),
    "T_air_c": Sensor(noise_std=0.01, resolution=0.001),
}


class VaporCompression(Plant):
    """11-state moving-boundary R134a vapour-compression cycle (PLANTS.md section 4).

    Inputs ``N`` (compressor speed, rev/s), ``a_v`` (EEV opening), ``m_ae``, ``m_ac`` (evaporator and
    condenser air flows, kg/s); outputs the superheat ``SH`` [K], ``Pe``, ``Pc`` [Pa] and the air exit
    temperatures ``T_air_e``, ``T_air_c`` [K]. See the module docstring for the model.

    Attributes
    ----------
    splits : dict
        PLANTS.md's fast/slow variants, name -> fast states: ``"SP6"`` (recommended: walls and Le1
        slow), ``"SP5*"`` (Twc1 fast as well), ``"SP5-walls"`` (the article's walls-only split).
    """

    name = "vapor_compression"
    title = "R134a vapour-compression cycle, 11-state moving-boundary model"
    reference = (
        "Alleyne, Brennan, Rasmussen, Zhang & Zhang, IEEE Control Systems Magazine 23(5), 2003 (structure); "
        "He & Asada; Jensen & Skogestad; Rasmussen & Alleyne (moving-boundary heat exchangers)"
    )
    Params = VaporCompressionParams
    states = (
        Channel("Le1", "m", "evaporator two-phase length", scale=0.5, limits=(0.0, 8.0), nominal=6.976),
        Channel("Pe", "Pa", "evaporator pressure", scale=1e4, limits=(1.5e5, 20e5), nominal=3.560e5),
        Channel("he2", "J/kg", "evaporator exit enthalpy", scale=5e3, limits=(3.0e5, 5.5e5), nominal=4.1094e5),
        Channel("Twe1", "K", "evaporator wall, two-phase zone", scale=1.0, limits=(230.0, 400.0), nominal=280.93),
        Channel("Twe2", "K", "evaporator wall, vapour zone", scale=1.0, limits=(230.0, 400.0), nominal=291.30),
        Channel("Lc1", "m", "condenser desuperheating length", scale=0.1, limits=(0.0, 12.0), nominal=1.588),
        Channel("Pc", "Pa", "condenser pressure", scale=2e4, limits=(1.5e5, 20e5), nominal=1.3171e6),
        Channel("hc3", "J/kg", "condenser exit enthalpy", scale=2e3, limits=(1.0e5, 3.5e5), nominal=2.6385e5),
        Channel("Twc1", "K", "condenser wall, vapour zone", scale=1.0, limits=(230.0, 400.0), nominal=321.45),
        Channel("Twc2", "K", "condenser wall, two-phase zone", scale=1.0, limits=(230.0, 400.0), nominal=320.17),
        Channel("Twc3", "K", "condenser wall, liquid zone", scale=1.0, limits=(230.0, 400.0), nominal=313.75),
    )
    inputs = (
        Channel("N", "rev/s", "compressor speed", scale=2.5, limits=(15.0, 100.0), nominal=50.0),
        Channel("a_v", "1", "EEV opening", scale=0.015, limits=(0.05, 1.0), nominal=0.5),
        Channel("m_ae", "kg/s", "evaporator air flow", scale=0.0175, limits=(0.05, 0.8), nominal=0.35),
        Channel("m_ac", "kg/s", "condenser air flow", scale=0.035, limits=(0.1, 1.5), nominal=0.70),
    )
    outputs = (
        Channel("SH", "K", "evaporator exit superheat", scale=1.0),
        Channel("Pe", "Pa", "evaporator pressure", scale=1e4),
        Channel("Pc", "Pa", "condenser pressure", scale=2e4),
        Channel("T_air_e", "K", "evaporator exit air temperature (mixed)", scale=0.3),
        Channel("T_air_c", "K", "condenser exit air temperature (mixed)", scale=0.3),
    )
    #: SP6, PLANTS.md's recommended split: the refrigerant states except the evaporator liquid inventory Le1
    fast_states = ("Pe", "he2", "Lc1", "Pc", "hc3")
    splits: ClassVar[dict[str, Split]] = {
        "SP6": Split(slow=("Le1", "Twe1", "Twe2", "Twc1", "Twc2", "Twc3"), fast=("Pe", "he2", "Lc1", "Pc", "hc3"),
                     note="walls + Le1 slow (recommended)"),
        "SP5*": Split(slow=("Le1", "Twe1", "Twe2", "Twc2", "Twc3"), fast=("Pe", "he2", "Lc1", "Pc", "hc3", "Twc1"),
                      note="5 states: the desuperheater wall Twc1 traded for Le1"),
        "SP5-walls": Split(slow=("Twe1", "Twe2", "Twc1", "Twc2", "Twc3"), fast=("Le1", "Pe", "he2", "Lc1", "Pc", "hc3"),
                           recommended=False, note="article-style walls only: fails in SH and the evaporator air"),
    }
    default_split: ClassVar[str | None] = "SP6"
    # LSODA, error test on about 1e-6 state scales (and 1e-7 of the values): the 600 s PRBS record lies
    # within 2e-5 of the output ranges of an rtol 1e-11 reference (tests and bench/bench_plants_vcc.py)
    integrator = Integrator(method="LSODA", rtol=1e-7, atol_scale=1e-6)
    rig_defaults = RigDefaults(
        dt=1.0,
        duration=600.0,
        amplitude={"N": 2.5, "a_v": 0.015, "m_ae": 0.0175, "m_ac": 0.035},  # +/-5 %, 3 %, 5 %, 5 %
        clock=10.0,
        sensors=_SENSORS,
        validation_duration=600.0,
        order=7,  # PLANTS.md: independent 7-bit PRBS per input
    )

    def __init__(self, params: VaporCompressionParams | None = None) -> None:
        super().__init__(params)
        fits = load_fits()
        self._c = _constants(self.params)
        self._fits = (fits.sat, fits.vap, fits.liq, fits.scal)
        self._xs = self.state_scale
        self._us = self.input_scale
        self._h = H_INNER * self._xs[XR]  # inner complex steps
        self._L = np.empty(5)
        self._packed = _pack(self._c, self._fits, self._h)

    # -- the compiled driver --------------------------------------------------------------------
    def _collapse(self, k: int, L: Array, x: Array) -> PlantError:
        """The error for a kernel status ``k`` (zone index, or 5 / 6 for a pressure outside the fits)."""
        if k >= 5:
            nm = ("Pe", "Pc")[k - 5]
            return PlantError(
                f"{self.name}: {nm}={float(np.real(x[1 + 5 * (k - 5)])):.6g} Pa is outside the 1.5-20 bar range of the "
                "R134a property fits; keep the cycle inside it (lower the excitation amplitude)"
            )
        return ZoneCollapse(
            f"{self.name}: zone {ZONE_NAMES[k]} is {float(L[k]):.4g} m long, below L_min = {self.params.L_min:g} m "
            "(the model does not switch zones); lower the excitation amplitude or move the operating point"
        )

    def rhs(self, t: float, x: Array, u: Array) -> Array:
        """State derivative ``f(x, u)``, shape (11,) (compiled kernel).

        Raises
        ------
        ZoneCollapse
            A zone is shorter than ``L_min``.
        PlantError
            A pressure outside the 1.5-20 bar of the property fits.
        DimensionError
            ``x`` or ``u`` of the wrong size (the kernel does not check bounds).
        """
        x, u = kernel_array(x), kernel_array(u)
        if x.shape != (11,) or u.shape != (4,):
            raise DimensionError(f"x and u have shapes {x.shape} and {u.shape} but {self.name} needs (11,) and (4,)")
        out = np.empty(11)
        s = _rhs_kernel(x, u, self._c, *self._fits, self._h, out, self._L)
        if s >= 0:
            raise self._collapse(s, self._L, x)
        return out

    def compiled_model(self) -> tuple[Any, Any, Array]:
        """``(f, h, p)``: the model in the :data:`plants._integrate.RHS_SIG` form on a packed parameter
        vector (see :meth:`plants.base.Plant.compiled_model`); a refused state gives NaN rates."""
        f, h = _packed_kernels()
        return f, h, self._packed

    def _jac_fun(self) -> Any:
        """State Jacobian for the stiff solver: compiled forward differences (steps ``1e-7 * scale``).

        The solver only needs an approximate Jacobian for its Newton iterations; this one costs twelve
        compiled right-hand-side evaluations and has a relative error of about 1e-7.
        """
        dx = 1e-7 * self._xs

        def jac(x: Array, u: Array) -> Array:
            J = np.empty((11, 11))
            s = _jac_kernel(kernel_array(x), kernel_array(u), self._c, *self._fits, self._h, dx, J, self._L)
            if s >= 0:
                raise self._collapse(s, self._L, x)
            return J

        return jac

    # -- the numpy driver ---------------------------------------------------------------------
    def _zone_values(self, xr: Any) -> tuple[Any, ...]:
        """:func:`_zones` at ``xr`` (6, ...) (real or complex, no derivatives)."""
        return _zones(xr[0], xr[1], xr[2], xr[3], xr[4], xr[5], self._c, *self._fits)

    def _zone_jacobian(self, xr: Array) -> tuple[Array, Array]:
        """Zone results ``V`` (NZ, B) and their ``x_r``-Jacobian ``D`` (NJ, 6, B) at ``xr`` (6, B).

        ``xr`` real: a batched complex step (six complex points per column). ``xr`` complex (the outer
        complex step of :meth:`jacobians`): :func:`_zones` runs on dual numbers that carry the outer
        direction, and ``V`` and ``D`` come back complex.
        """
        h = self._h
        outer = np.iscomplexobj(xr)
        a = (xr.real if outer else xr)[:, :, None] + 1j * np.diag(h)[:, None, :]  # (6 variables, B, 6 directions)
        if outer:
            b = np.broadcast_to((xr.imag / H_OUTER)[:, :, None], a.shape)
            z = self._zone_values(tuple(_Dual(a[j], b[j]) for j in range(6)))
            z = [_Dual(v.a, np.broadcast_to(v.b, v.a.shape)) for v in z]
            V = np.array([v.a[:, 0].real + 1j * H_OUTER * v.b[:, 0].real for v in z])
            D = np.array([((v.a.imag + 1j * H_OUTER * v.b.imag) / h).T for v in z[:NJ]])
        else:
            z = self._zone_values(a)
            V = np.array([v[:, 0].real for v in z])
            D = np.array([(v.imag / h).T for v in z[:NJ]])
        return V, D

    def _check_pressures(self, X: Array) -> None:
        t = np.abs(log_pressure(X[[1, 6]].real, self._fits[3])).reshape(2, -1)
        bad = ~(t <= 1.0 + 1e-12)
        if bad.any():
            k, b = (int(v) for v in np.argwhere(bad)[0])
            raise self._collapse(5 + k, self._L, X.reshape(11, -1)[:, b])

    def _check_lengths(self, X: Array, V: Array) -> None:
        L = np.array([X[0], self.params.Le - X[0], X[5], V[Z.Lc2], V[Z.Lc3]]).real.reshape(5, -1)
        bad = ~(L >= self.params.L_min)
        if bad.any():
            k = int(np.argwhere(bad)[0, 0])
            raise self._collapse(k, L.min(axis=1), X)

    def _rhs_numpy(self, X: Array, U: Array) -> Array:
        """``f`` for a batch: ``X`` (11, B), ``U`` (4, B), real or complex (outer complex step); (11, B)."""
        self._check_pressures(X)
        V, D = self._zone_jacobian(X[XR])
        self._check_lengths(X, V)
        B = X.shape[1]
        dtype = complex if (np.iscomplexobj(X) or np.iscomplexobj(U)) else float
        M = np.zeros((9, 9, B), dtype=dtype)
        r = np.zeros((9, B), dtype=dtype)
        _balances(X, U, V, D, self._c, M, r)
        y = np.linalg.solve(M.transpose(2, 0, 1), r.T[..., None])[..., 0].T
        out = np.empty((11, B), dtype=dtype)
        _walls(X, U, y, V, D, self._c, out)
        return out

    def _outputs_numpy(self, X: Array, U: Array) -> Array:
        """Outputs for a batch ``X`` (11, B), ``U`` (4, B) (real or complex); (5, B)."""
        V = self._zone_values(X[XR])
        out = np.empty((5, X.shape[1]), dtype=complex if (np.iscomplexobj(X) or np.iscomplexobj(U)) else float)
        _outputs(X, U, V, self._c, out)
        return out

    def output(self, x: Array, u: Array) -> Array:
        """Outputs ``[SH, Pe, Pc, T_air_e, T_air_c]``, shape (5,)."""
        x = self._vec(x, self.nx, "x")
        u = self._vec(u, self.nu, "u")
        return self._outputs_numpy(x[:, None], u[:, None])[:, 0]

    def outputs_of(self, X: Array, U: Array) -> Array:
        """Outputs along a trajectory in one vectorised evaluation: ``X`` (N, 11), ``U`` (N, 4) -> (N, 5)."""
        X = np.asarray(X, dtype=float)
        U = self._check_inputs(U)
        if X.ndim != 2 or X.shape[1] != self.nx or X.shape[0] != U.shape[0]:
            raise DimensionError(
                f"states have shape {X.shape} but should be ({U.shape[0]}, {self.nx}) for these inputs"
            )
        return self._outputs_numpy(X.T, U.T).T

    def jacobians(self, x: Array, u: Array) -> tuple[Array, Array, Array, Array]:
        """Exact ``(A, B, C, D)`` by complex step (the zone Jacobian inside on dual numbers).

        One batched right-hand-side evaluation (numpy driver) over the 15 directions
        ``x + i h s_j e_j`` and ``u + i h s_j e_j``; no truncation error (compare
        :meth:`numerical_jacobians`).
        """
        x = self._vec(x, self.nx, "x")
        u = self._vec(u, self.nu, "u")
        n = self.nx
        hs = np.concatenate([self._xs, self._us]) * H_OUTER
        E = 1j * np.diag(hs)
        X = x[:, None] + E[:n]
        U = u[:, None] + E[n:]
        F = self._rhs_numpy(X, U).imag / hs  # column j: df/dz_j
        Y = self._outputs_numpy(X, U).imag / hs
        return F[:, :n].copy(), F[:, n:].copy(), Y[:, :n].copy(), Y[:, n:].copy()

    # -- cycle quantities ---------------------------------------------------------------------------
    def cycle(self, x: ArrayLike, u: ArrayLike) -> CycleState:
        """Derived quantities (zone lengths, superheat, subcooling, flows, heat loads, COP) at ``(x, u)``."""
        x = self._vec(x, self.nx, "x")
        u = self._vec(u, self.nu, "u")
        c, p = self._c, self.params
        V = np.array(self._zone_values(x[XR]), dtype=float)
        Le1, Pe, he2, Twe1, Twe2, Lc1, Pc, hc3, Twc1, Twc2, Twc3 = x
        N, a_v, m_ae, m_ac = u
        Lc2, Lc3 = float(V[Z.Lc2]), float(V[Z.Lc3])
        Ce = _air(m_ae, p.UA_e, p.m_ae_ref, c)
        Cc = _air(m_ac, p.UA_c, p.m_ac_ref, c)
        Q_e = Ce * (Le1 * (p.Ta_e_in - Twe1) + (p.Le - Le1) * (p.Ta_e_in - Twe2)) / p.Le
        Q_c = -Cc * (Lc1 * (p.Ta_c_in - Twc1) + Lc2 * (p.Ta_c_in - Twc2) + Lc3 * (p.Ta_c_in - Twc3)) / p.Lc
        m_k = N * p.Vd * (p.eta_v0 - p.eta_v1 * Pc / Pe) * V[Z.rho_suc]
        m_v = p.CdA_max * a_v * math.sqrt(V[Z.rho_v] * (Pc - Pe))
        W = m_k * (V[Z.h_dis] - he2)
        T_dis = float(load_fits().vapour(Pc, V[Z.h_dis]).T)  # vapour at (Pc, h_dis), range-checked
        return CycleState(
            Lc2=Lc2,
            Lc3=Lc3,
            superheat=float(V[Z.T_suc] - V[Z.Tsat_e]),
            subcooling=float(V[Z.Tsat_c] - V[Z.T_lv]),
            x_in=float(V[Z.x_in]),
            m_comp=float(m_k),
            m_valve=float(m_v),
            Q_e=float(Q_e),
            Q_c=float(Q_c),
            W=float(W),
            COP=float(Q_e / W),
            energy_balance=float(Q_e + W - Q_c),
            T_dis=T_dis,
            charge=MappingProxyType({k: float(V[Z[k]]) for k in ("m_e1", "m_e2", "m_c1", "m_c2", "m_c3")}),
        )

    # -- design point ---------------------------------------------------------------------------
    def design_point(
        self, *, superheat: float = 10.0, subcooling: float = 5.0, u0: ArrayLike | None = None
    ) -> DesignPoint:
        """Tune the charge ``M0`` and the valve ``CdA_max`` for a superheat and subcooling at ``u0``.

        Solves the 11 steady-state equations together with ``SH = superheat`` and ``SC = subcooling``
        for the 11 states, ``M0`` and ``CdA_max`` (PLANTS.md: 10 K and 5 K give 0.7012 kg and
        2.094e-6 m^2).

        Parameters
        ----------
        superheat, subcooling : float
            Targets [K], in (0, 40).
        u0 : array_like, shape (4,), optional
            Inputs (default the nominal ones).

        Raises
        ------
        OptionError
            Targets out of range.
        PlantError
            No design point found near the nominal state.
        """
        for nm, v in (("superheat", superheat), ("subcooling", subcooling)):
            if not (isinstance(v, int | float) and math.isfinite(v) and 0 < v < 40):
                raise OptionError(f"{nm}={v!r} K must be a temperature difference in (0, 40) K")
        u = self.nominal_input if u0 is None else self._vec(u0, self.nu, "u0")
        p0 = self.params
        x0 = self.initial_guess(u)
        pscale = np.array([0.01 * p0.M0, 0.01 * p0.CdA_max])

        def plant_at(z: Array) -> tuple[VaporCompression, Array]:
            x = x0 + z[: self.nx] * self._xs
            pr = p0.replace(M0=p0.M0 + z[-2] * pscale[0], CdA_max=p0.CdA_max + z[-1] * pscale[1])
            return VaporCompression(pr), x

        A = self._jac_fun()(x0, u)
        row = np.abs(A) @ self._xs
        row = np.where(row > 0, row, 1.0)

        def resid(z: Array) -> Array:
            pl, x = plant_at(z)
            cs = pl.cycle(x, u)
            return np.concatenate([pl.rhs(0.0, x, u) / row, [cs.superheat - superheat, cs.subcooling - subcooling]])

        try:
            sol = scipy.optimize.root(resid, np.zeros(self.nx + 2), method="hybr", options={"xtol": 1e-13})
            r = float(np.max(np.abs(resid(sol.x))))
        except PlantError as e:
            raise PlantError(f"{self.name}: the design-point search left the valid range ({e})") from e
        if not (np.isfinite(r) and r < 1e-9):
            raise PlantError(
                f"{self.name}: no design point for superheat {superheat} K and subcooling {subcooling} K "
                f"(residual {r:.2e}); choose targets nearer 10 K / 5 K"
            )
        pl, x = plant_at(sol.x)
        op = pl.operating_point(u, x_guess=x)
        cs = pl.cycle(op.x, u)
        return DesignPoint(
            M0=pl.params.M0,
            CdA_max=pl.params.CdA_max,
            params=pl.params,
            operating_point=op,
            superheat=cs.superheat,
            subcooling=cs.subcooling,
        )
