"""Electro-hydraulic actuators: servo valve, four-way flow law, single-rod cylinder.

One valve-controlled cylinder per leg, all six evaluated vectorised.  Pressures are gauge
pressures in Pa, flows in m³/s, forces in N, displacements in m; the valve input is the
coil current in mA (the only non-SI quantity, at the valve interface).

Model
-----
Valve spool (normalised position ``x``, ``x = i / i_rated`` at rest), second order with
natural frequency ``ω_v`` and damping ``ζ_v`` (the paper's 80 Hz response), between
inelastic mechanical stops at ``±x_max`` (``spool_stroke`` ≥ 1, the rated opening)::

    ẍ = ω_v² (i / i_rated − x) − 2 ζ_v ω_v ẋ,      |x| ≤ x_max

Zero-lapped, matched and symmetric four-way valve with the turbulent orifice law
``Q = K_v x √Δp`` (``K_v = Q_rated / √Δp_rated``) on the opening edges, both spool
directions, and the laminar null leakage ``g Δp`` of the radial clearance on all four
edges (P→A, A→T, P→B, B→T) whatever the spool position::

    x ≥ 0:  Q_A =  K_v x s(p_S − p_A) + g (p_S − p_A) − g (p_A − p_T)
            Q_B = −K_v x s(p_B − p_T) + g (p_S − p_B) − g (p_B − p_T)
    x < 0:  likewise with the roles of the edges swapped

where ``s(Δp) = Δp / (Δp² + p_lam²)^¼`` is the signed square root made smooth below the
laminar transition pressure ``p_lam`` (a reversed pressure drop reverses the flow).

Single-rod cylinder, chamber A (piston side, area ``A_A``) extends the rod, chamber B
(annulus, ``A_B``) retracts it; ``y`` = ΔL is the piston displacement, ``v = ẏ``::

    V_A = V_A0 + A_A y,                    V_B = V_B0 + A_B (stroke − y)
    ṗ_A = β_e(p_A) / V_A (Q_A − A_A v − C_i (p_A − p_B) − Q_d − C_e p_A − Q_relief,A)
    ṗ_B = β_e(p_B) / V_B (Q_B + A_B v + C_i (p_A − p_B) + Q_d − C_e p_B − Q_relief,B)
    F   = p_A A_A − p_B A_B − c_v v − F_c tanh(v / v_c) + F_stop(y, v)

The effective bulk modulus is a function of pressure alone, ``β_e = −v / (dv/dp)``, from
the volume ``v(p)`` of oil with free air (Merritt 1967, Hydraulic Control Systems, §2.3;
Gholizadeh, Burton & Schoenau 2011, Int. J. Fluid Power 12(3), the "Merritt" model with
Henry's-law release)::

    v(p) = exp(−(p_abs − p_atm) / β) + x_air(p) (p_atm / p_abs)^(1/n)
    x_air(p) = α_e + α_r max(0, 1 − p_abs / p_atm)

(entrained air ``α_e`` and air released below atmospheric pressure ``α_r``, as volumes
at atmospheric pressure per volume of oil; polytropic index ``n``).  A chamber of volume
V holds oil of atmospheric volume ``V / v(p)``, which only the port flows change: any
closed cycle of volume returns to the starting pressure, and near vacuum ``β_e → n p_abs``
(the expanding air), so a drained chamber stays above absolute zero — gaseous
cavitation without a floor parameter.  On an end stop the chamber volumes are held.

The transient-flow damping network carries ``Q_d = C_d (p_A − p_B − p_d)`` from A to B,
where ``p_d`` (one state per cylinder) follows the pressure difference with time
constant ``τ_d``: ``ṗ_d = (p_A − p_B − p_d) / τ_d``.  At rest it carries no flow.

Supply: one pressure state ``p_S`` shared by the six valves, fed by a
pressure-compensated pump and an accumulator of capacitance ``C_S``::

    ṗ_S = (Q_pump clip((p_set − p_S) / Δp_reg, 0, 1) − Σ Q_P,i − Q_relief,S) / C_S

where ``Q_P,i`` is the flow valve i takes from its P port (metering flow and the null
leakage of both P edges).  ``ideal_supply=True`` holds ``p_S`` at the setting.

Above ``relief_pressure_pa`` a relief valve bleeds the chamber to tank with a linear
flow gain, capping the pressure.  Outside [0, stroke] stiff, damped end stops push the
piston back; the simulator records their force and reports any contact.

The kernels are compiled with numba (``@njit``) and take the parameters packed into a
float array by :meth:`ActuatorParams.packed`; they are equally callable from Python on
NumPy arrays of shape (6,) (or any shape that broadcasts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from stewart_pin.validation import ParameterError, Range, require, validate

ATMOSPHERE_PA = 101325.0
"""Atmospheric pressure, Pa: gauge pressures are relative to it, the air law is absolute."""

__all__ = [
    "ActuatorParams",
    "ATMOSPHERE_PA",
    "valve_flows",
    "supply_flows",
    "spool_acceleration",
    "spool_rates",
    "effective_bulk_modulus",
    "bulk_modulus",
    "specific_volume",
    "mixture_volume",
    "port_flows",
    "relief_flow",
    "supply_pressure_rate",
    "chamber_volumes",
    "pressure_rates",
    "damping_flow",
    "friction_force",
    "end_stop_force",
    "actuator_force",
    "steady_velocity",
    "rest_state",
    "P_SUPPLY",
]

MAX_VALVE_FREQUENCY_HZ = 1000.0
"""Largest spool natural frequency, Hz: high-response servo valves reach a few hundred Hz
at -90° phase, piezo-driven pilot stages about 1 kHz; the paper's valve is 80 Hz. The
simulator also bounds it by its RK4 step (``Simulator``: a spool faster than the step
can follow is integrated unstably; at 1e9 Hz the platform never rises)."""


@dataclass(frozen=True)
class ActuatorParams:
    """Servo valve and cylinder parameters (one set, the same for all six legs).

    The paper gives only the rated current (40 mA) and the valve response (80 Hz).  Every
    other default is a plausible value for a 1000 kg payload, 0.3 m stroke platform with
    its source or reasoning beside it; the values marked *calibrated* were then chosen
    within their plausible range so that the fixed-gain PID baseline reproduces the
    paper's PID errors (see ``tests/test_calibration.py`` and the README).
    """

    supply_pressure_pa: float = 14e6
    """p_S, gauge.  14 MPa (140 bar) is a common industrial supply for servo axes; the
    rough model in REFERENCE.md uses it.  (calibrated, 7–21 MPa plausible)"""
    pump_max_flow_m3s: float = 150.0 / 60000
    """Q_pump: maximum flow of the pressure-compensated pump, 150 L/min (a 37 kW power
    unit at 14 MPa).  The six legs draw up to ~170 L/min at the peaks of the paper's
    case 2 and of the rise, so the supply sags a little there and the accumulator carries
    the difference; in case 1 they draw < 30 L/min and the supply stays at its setting."""
    pump_regulation_pa: float = 0.5e6
    """Δp_reg: the pump's flow falls linearly from Q_pump to zero over this band below
    ``supply_pressure_pa`` (the compensator's regulation band)."""
    accumulator_capacitance_m3_per_pa: float = 1.5e-10
    """C_S = dV/dp of the supply accumulator and lines at the supply setting: a 4 L
    bladder accumulator precharged to 9 MPa holds 2.6 L of gas at 14 MPa, and
    adiabatically dV/dp = V / (1.4 p) = 1.3e-10 m³/Pa; lines and hoses add the rest."""
    ideal_supply: bool = False
    """True: the supply stays at ``supply_pressure_pa`` whatever the flow (no pump limit)."""
    tank_pressure_pa: float = 0.2e6
    """p_T, gauge: return-line back pressure (filter and cooler), 1–3 bar typical."""
    piston_diameter_m: float = 0.063
    """Bore, an ISO 3320 size.  The paper's Fig. 16 fixes the annulus: cylinder 3's
    rod-side flow reaches −0.00044 m³/s in case 2 while it moves at up to ~0.176 m/s, so
    A_B ≈ 2.5e-3 m², a 63/28 mm cylinder (with it our flow minimum is 1.02× the paper's;
    80/45 mm gave 1.43×, ``scripts/bore_study.py``).  1000 kg on six legs needs ~2 kN per
    leg static.  (calibrated, 63–100 mm plausible)"""
    rod_diameter_m: float = 0.028
    """Rod, the ISO 3320 first rod for a 63 mm bore (buckling over 0.3 m stroke needs
    ≥ 25 mm); area ratio A_B/A_A = 0.80."""
    dead_volume_a_m3: float = 6e-5
    """V_A0: oil between valve and piston with the rod retracted (manifold-mounted valve,
    drilled passages and cylinder end cap), 60 cm³."""
    dead_volume_b_m3: float = 6e-5
    """V_B0: oil between valve and annulus with the rod extended, 60 cm³."""
    bulk_modulus_pa: float = 1.0e9
    """β: effective bulk modulus of oil, cylinder walls and passages.  Merritt (1967,
    Hydraulic Control Systems, §2.3) recommends ~0.7 GPa for design; pure mineral oil is
    1.4–1.6 GPa.  (calibrated)"""
    rated_current_ma: float = 40.0
    """Rated valve current (the paper's Table 1): full spool opening, PID saturation."""
    rated_flow_m3s: float = 24.0 / 60000
    """Q_rated: flow at rated current and ``rated_pressure_drop_pa``, 24 L/min (servo
    valves of the Moog D633/D634 class are rated 5–100 L/min).  With 63/28 mm it gives
    0.21 m/s no-load extension at 40 mA (0.19 m/s retraction), i.e. a loop gain of
    ~41 1/s at kp = 8000, which lands the paper's PID errors.  (calibrated)"""
    rated_pressure_drop_pa: float = 3.5e6
    """Δp at which ``rated_flow_m3s`` is quoted: 35 bar per metering edge (70 bar over
    the valve), the servo-valve catalogue convention (ISO 10770-1)."""
    laminar_pressure_pa: float = 0.05e6
    """p_lam: below this pressure drop the orifice law is smoothed to laminar (linear)
    flow, which also keeps the right-hand side Lipschitz at Δp = 0."""
    valve_frequency_hz: float = 80.0
    """Spool natural frequency (the paper's Table 1: 80 Hz servo valve response)."""
    valve_damping: float = 0.7
    """ζ_v, spool damping ratio.  0.6–0.8 is typical of servo valve frequency responses
    (−90° phase near the natural frequency)."""
    spool_stroke: float = 1.0
    """Mechanical stroke of the spool either side of null, as a fraction of the rated
    opening (≥ 1).  Direct-drive servo valves of the Moog D633/D634 class are rated at
    100 % spool stroke: the rated current drives the spool to its stop, so the stop is the
    valve's flow limit, ``Q_rated √(Δp / Δp_rated)``.  The spool hits it inelastically
    (its velocity into the stop is taken up) and the metering opening never exceeds it."""
    null_leakage_m3s: float = 0.6 / 60000
    """Leakage through the valve at null with the control ports blocked, P → T, at the
    supply setting: 0.6 L/min, ~2.5 % of the rated flow, typical of a zero-lapped
    direct-drive servo valve of this size (Moog D633-class catalogues quote their null
    leakage at 140 bar; the wear of the metering edges is what makes it).  Modelled as
    laminar flow through the radial clearance of each of the four metering edges,
    conductance ``g = Q_null / (p_S − p_T)`` per edge whatever the spool position (the
    leakage of a practical critical-centre valve; Merritt 1967, ch. 5): the flow-pressure
    coefficient at null is ``K_c0 = g``, and at rest the chambers sit near half the supply
    pressure, where a real servo valve puts them, instead of at the load pressure."""
    internal_leakage_m3_per_s_pa: float = 2e-13
    """C_i, piston-seal leakage A ↔ B.  0.12 L/min at 10 MPa: a worn-in servo cylinder
    (Merritt gives 1e-13–1e-12 m³/(s·Pa) for clearance-sealed pistons)."""
    damping_orifice_m3_per_s_pa: float = 3.5e-11
    """C_d, laminar orifice of the transient-flow damping network across the piston
    (orifice in series with a floating-piston accumulator; Merritt 1967, Hydraulic
    Control Systems, ch. 7, "transient flow stabilization"): it passes flow only while
    the pressure difference changes, so it damps the resonances without a static leak
    (which would give a steady position error).  Needed: without it the platform's sway
    and yaw modes (19 and 34 Hz, the legs are steep) have ζ ≈ 0.02 (valve null
    coefficient, seal leakage, viscous friction) and P control is stable only for a loop
    gain K < 2 ζ ω ≈ 5 1/s; the network's leakage pole
    4 β C_d / V_t must exceed K (41 1/s at kp = 8000, 57 1/s at 11000); the mode table
    (``scripts/hydraulic_modes.py``, README) gives the damping with and without it.
    (calibrated)"""
    damping_time_constant_s: float = 1.0
    """τ_d of the damping network (accumulator compliance / orifice conductance): the
    network acts as the leak C_d above 1/τ_d = 1 rad/s and is nearly closed at the
    paper's case-1 frequency (0.47 rad/s).  It also softens the legs under the
    fluctuating loads of case 2 (1.65 rad/s and harmonics), which is how the calibrated
    model gets the paper's larger errors on the lightly moving cylinders there.
    (calibrated, 0.05–1 s plausible)"""
    external_leakage_m3_per_s_pa: float = 1e-15
    """C_e, leakage past the rod seal to the outside (near zero for modern seals)."""
    viscous_friction_ns_per_m: float = 2000.0
    """c_v: viscous friction of seals and guide (1–5 kN·s/m typical of PTFE-seal servo
    cylinders, e.g. Jelali & Kroll 2003, Hydraulic Servo-systems) for a 63 mm bore."""
    coulomb_friction_n: float = 150.0
    """F_c: Coulomb (breakaway-free) seal friction, 100–300 N for a 63 mm low-friction
    servo cylinder (Jelali & Kroll 2003)."""
    coulomb_velocity_m_s: float = 2e-3
    """v_c: velocity over which the Coulomb term tanh(v / v_c) reaches 76 %; smooth."""
    entrained_air_fraction: float = 0.005
    """α_e: free (undissolved) air carried in the oil, as volume at atmospheric pressure
    per volume of oil, 0.5 %.  Merritt (1967, Hydraulic Control Systems, §2.3) and
    Gholizadeh, Burton & Schoenau (2011, "Fluid bulk modulus: a literature survey",
    Int. J. Fluid Power 12(3) 5–15) give 0.1–1 % for a de-aerated servo system; it is what
    softens the oil at low pressure and holds a chamber above vacuum (with no free air
    the liquid law would let the pressure fall through absolute zero).  Must be > 0."""
    released_air_fraction: float = 0.01
    """α_r: air that comes out of solution, in equilibrium, as the absolute pressure falls
    from atmospheric to vacuum (Henry's law, linear in pressure), as volume at atmospheric
    pressure per volume of oil.  Mineral oil holds ~9 % dissolved air at saturation
    (Gholizadeh et al. 2011, §2); only a part of it is released within the milliseconds a
    servo chamber cavitates, 1 %.  Released air is taken as a function of pressure (its
    release and re-absorption, which take seconds, are not modelled), so the oil's
    volume is a function of its pressure and any closed cycle of volume returns to the
    starting pressure."""
    air_polytropic_index: float = 1.0
    """n of the free air's compression ``p V^n = const``: 1 isothermal to 1.4 adiabatic
    (Gholizadeh et al. 2011).  Isothermal: entrained bubbles (tens of µm) exchange heat
    with the surrounding oil within a fraction of a millisecond."""
    relief_pressure_pa: float = 17.5e6
    """Cross-port relief setting, gauge: 25 % above the supply (a chamber can exceed the
    supply by intensification or load)."""
    relief_flow_gain_m3_per_s_pa: float = 3e-10
    """Relief flow per Pa above the setting (0.3 L/s per MPa: a direct relief valve)."""
    end_stop_stiffness_n_per_m: float = 5e7
    """Stiffness of the end stops outside [0, stroke] (steel on steel through a thin
    cushion; stiff enough that 10 kN penetrates 0.2 mm)."""
    end_stop_damping_ns_per_m: float = 2e4
    """Damping of the end stops while penetrated."""

    def __post_init__(self) -> None:
        positive = (
            "supply_pressure_pa",
            "piston_diameter_m",
            "rod_diameter_m",
            "dead_volume_a_m3",
            "dead_volume_b_m3",
            "bulk_modulus_pa",
            "rated_current_ma",
            "rated_flow_m3s",
            "rated_pressure_drop_pa",
            "laminar_pressure_pa",
            "valve_frequency_hz",
            "valve_damping",
            "coulomb_velocity_m_s",
            "entrained_air_fraction",
            "damping_time_constant_s",
            "pump_max_flow_m3s",
            "pump_regulation_pa",
            "accumulator_capacitance_m3_per_pa",
            "relief_flow_gain_m3_per_s_pa",
            "end_stop_stiffness_n_per_m",
        )
        nonnegative = (
            "internal_leakage_m3_per_s_pa",
            "null_leakage_m3s",
            "released_air_fraction",
            "damping_orifice_m3_per_s_pa",
            "external_leakage_m3_per_s_pa",
            "viscous_friction_ns_per_m",
            "coulomb_friction_n",
            "end_stop_damping_ns_per_m",
        )
        validate(
            self,
            {f: Range(gt=0) for f in positive}
            | {f: Range(ge=0) for f in nonnegative}
            | {"valve_frequency_hz": Range(gt=0, le=MAX_VALVE_FREQUENCY_HZ)},
        )
        checks = (
            (
                "rod_diameter_m",
                self.rod_diameter_m < self.piston_diameter_m,
                f"< piston_diameter_m = {self.piston_diameter_m}",
            ),
            (
                "tank_pressure_pa",
                self.tank_pressure_pa < self.supply_pressure_pa,
                f"< supply_pressure_pa = {self.supply_pressure_pa}",
            ),
            (
                "tank_pressure_pa",
                self.tank_pressure_pa > -ATMOSPHERE_PA,
                f"> {-ATMOSPHERE_PA} Pa gauge (absolute vacuum)",
            ),
            (
                "spool_stroke",
                self.spool_stroke >= 1.0,
                ">= 1 (the rated opening: the rated current must reach the rated flow)",
            ),
            (
                "entrained_air_fraction",
                self.entrained_air_fraction < 0.5,
                "< 0.5 (a fraction of the oil volume)",
            ),
            (
                "released_air_fraction",
                self.released_air_fraction < 0.5,
                "< 0.5 (a fraction of the oil volume)",
            ),
            (
                "air_polytropic_index",
                1.0 <= self.air_polytropic_index <= 1.4,
                "in [1, 1.4] (isothermal to adiabatic air)",
            ),
            (
                "relief_pressure_pa",
                self.relief_pressure_pa > self.supply_pressure_pa,
                f"> supply_pressure_pa = {self.supply_pressure_pa}",
            ),
            ("valve_damping", self.valve_damping < 10, "< 10"),
        )
        for field, ok, limit in checks:
            require(self, field, ok, limit)

    @property
    def piston_area_m2(self) -> float:
        """A_A, piston-side area, m²."""
        return math.pi * self.piston_diameter_m**2 / 4

    @property
    def annulus_area_m2(self) -> float:
        """A_B, rod-side (annulus) area, m²."""
        return math.pi * (self.piston_diameter_m**2 - self.rod_diameter_m**2) / 4

    @property
    def null_leakage_conductance_m3_per_s_pa(self) -> float:
        """g: laminar leakage conductance of each metering edge, m³/(s·Pa) (= K_c0)."""
        return self.null_leakage_m3s / (self.supply_pressure_pa - self.tank_pressure_pa)

    @property
    def valve_flow_gain(self) -> float:
        """K_v = Q_rated / √Δp_rated, m³/(s·√Pa) at full opening."""
        return self.rated_flow_m3s / math.sqrt(self.rated_pressure_drop_pa)

    def packed(self, stroke_m: float) -> np.ndarray:
        """The parameters as the float array the compiled kernels take (index constants ``P_*``)."""
        out = np.empty(_N_PACKED)
        out[P_SUPPLY] = self.supply_pressure_pa
        out[P_TANK] = self.tank_pressure_pa
        out[P_AREA_A] = self.piston_area_m2
        out[P_AREA_B] = self.annulus_area_m2
        out[P_V0A] = self.dead_volume_a_m3
        out[P_V0B] = self.dead_volume_b_m3
        out[P_BETA] = self.bulk_modulus_pa
        out[P_IRATED] = self.rated_current_ma
        out[P_KV] = self.valve_flow_gain
        out[P_PLAM] = self.laminar_pressure_pa
        out[P_WV] = 2 * math.pi * self.valve_frequency_hz
        out[P_ZV] = self.valve_damping
        out[P_CI] = self.internal_leakage_m3_per_s_pa
        out[P_QPUMP] = self.pump_max_flow_m3s
        out[P_DPREG] = self.pump_regulation_pa
        out[P_CSUP] = self.accumulator_capacitance_m3_per_pa
        out[P_IDEAL] = 1.0 if self.ideal_supply else 0.0
        out[P_CD] = self.damping_orifice_m3_per_s_pa
        out[P_TAUD] = self.damping_time_constant_s
        out[P_CE] = self.external_leakage_m3_per_s_pa
        out[P_CV] = self.viscous_friction_ns_per_m
        out[P_FC] = self.coulomb_friction_n
        out[P_VC] = self.coulomb_velocity_m_s
        out[P_AIR_E] = self.entrained_air_fraction
        out[P_AIR_R] = self.released_air_fraction
        out[P_NPOLY] = self.air_polytropic_index
        out[P_XSTOP] = self.spool_stroke
        out[P_GLEAK] = self.null_leakage_conductance_m3_per_s_pa
        out[P_PRELIEF] = self.relief_pressure_pa
        out[P_KRELIEF] = self.relief_flow_gain_m3_per_s_pa
        out[P_KSTOP] = self.end_stop_stiffness_n_per_m
        out[P_CSTOP] = self.end_stop_damping_ns_per_m
        out[P_STROKE] = stroke_m
        return out


(
    P_SUPPLY,
    P_TANK,
    P_AREA_A,
    P_AREA_B,
    P_V0A,
    P_V0B,
    P_BETA,
    P_IRATED,
    P_KV,
    P_PLAM,
    P_WV,
    P_ZV,
    P_CI,
    P_CE,
    P_CV,
    P_FC,
    P_VC,
    P_AIR_E,
    P_AIR_R,
    P_PRELIEF,
    P_KRELIEF,
    P_KSTOP,
    P_CSTOP,
    P_STROKE,
    P_CD,
    P_TAUD,
    P_QPUMP,
    P_DPREG,
    P_CSUP,
    P_IDEAL,
    P_NPOLY,
    P_XSTOP,
    P_GLEAK,
) = range(33)
_N_PACKED = 33


# ---------------------------------------------------------------- the laws (one cylinder, scalars)
# Every law below is written once, as a scalar, branch-free function (selects, no early
# returns) that numba inlines into its caller: the single plant's right-hand side, the
# many-plant (SIMD) right-hand side of stewart_pin.batch_kernels, the controllers' models
# and the array wrappers further down all run these same lines.  ``pk`` is one plant's
# :meth:`ActuatorParams.packed` array, or the tuple of the same values (what the batch
# passes for each plant: an array handed into an inlined function inside the loop over
# plants costs reference counting that stops the compiler vectorising the loop).
# ``simd=True`` (the batch) takes the exponential as :func:`vexp`, a polynomial the
# compiler vectorises, and isothermal air (``air_polytropic_index = 1``, which the batch
# requires); ``simd=False`` libm's ``exp`` and any polytropic index.


_EXP_TAYLOR = (
    2.08767569878681e-09,
    2.505210838544172e-08,
    2.755731922398589e-07,
    2.7557319223985893e-06,
    2.48015873015873e-05,
    0.0001984126984126984,
    0.001388888888888889,
    0.008333333333333333,
    0.041666666666666664,
    0.16666666666666666,
    0.5,
    1.0,
    1.0,
)
"""1/12! … 1/0!: the Horner coefficients of :func:`vexp` after its leading 1/13!."""


@njit(cache=True, inline="always", error_model="numpy")
def vexp(x):
    """exp(x) without a call (so that a loop over plants vectorises): ``x = k ln 2 + r``
    (Cody–Waite, |r| ≤ ln 2 / 2), a degree-13 Taylor polynomial for exp(r) (truncation
    < 1e-17 relative) and 2^k by the binary digits of k (exact).  Within 2 ulp of libm's
    exp for x in [−708, 709], clamped outside."""
    x = min(max(x, -708.0), 709.0)
    k = math.floor(x * 1.4426950408889634 + 0.5)
    r = (x - k * 0.6931471803691238) - k * 1.9082149292705877e-10
    p = 1.6059043836821613e-10  # 1/13!, then Horner down to 1/0!
    for c in _EXP_TAYLOR:  # a tuple of constants: unrolled by the compiler
        p = p * r + c
    a = abs(k)
    two = 2.0 if k >= 0.0 else 0.5
    s = 1.0
    for _ in range(10):  # the ten binary digits of |k| <= 1023, lowest first
        half = math.floor(a * 0.5)
        s = s * two if a - 2.0 * half > 0.5 else s
        two *= two
        a = half
    return p * s


@njit(cache=True, inline="always", error_model="numpy")
def _exp(x, simd):
    """exp(x): :func:`vexp` in the vectorised batch, libm's otherwise."""
    return vexp(x) if simd else math.exp(x)


@njit(cache=True, inline="always", error_model="numpy")
def _signed_sqrt(dp, p_lam):
    """√|Δp| sign(Δp), smoothed to a linear law for |Δp| ≲ p_lam.

    The quarter power as two square roots: the same value to a few ulp, at a fraction of
    the cost of ``x ** 0.25`` (a general ``pow``), in the hottest line of the simulator."""
    return dp / math.sqrt(math.sqrt(dp * dp + p_lam * p_lam))


@njit(cache=True, inline="always", error_model="numpy")
def valve_flow_1(x, pa, pb, ps, pk):
    """(Q_A, Q_B, Q_P) of one valve at supply pressure ``ps``, m³/s.

    Q_A, Q_B flow into chambers A and B; Q_P is the flow the valve takes from its supply
    port (the metering flow P → A or P → B plus the null leakage of both P edges).  The
    opening is the spool position, bounded by the spool stroke.
    """
    kv = pk[P_KV]
    lam = pk[P_PLAM]
    g = pk[P_GLEAK]
    pt = pk[P_TANK]
    stop = pk[P_XSTOP]
    x = min(max(x, -stop), stop)
    opens_a = x >= 0.0  # P → A and B → T meter; else A → T and P → B
    edge_1 = kv * x * _signed_sqrt(ps - pa if opens_a else pa - pt, lam)
    edge_2 = kv * x * _signed_sqrt(pb - pt if opens_a else ps - pb, lam)
    # laminar leakage of the four edges: P → A, A → T, P → B, B → T
    p_a = g * (ps - pa)
    a_t = g * (pa - pt)
    p_b = g * (ps - pb)
    b_t = g * (pb - pt)
    p_a = p_a + edge_1 if opens_a else p_a
    b_t = b_t + edge_2 if opens_a else b_t
    a_t = a_t if opens_a else a_t - edge_1
    p_b = p_b if opens_a else p_b - edge_2
    return p_a - a_t, p_b - b_t, p_a + p_b


@njit(cache=True, inline="always", error_model="numpy")
def spool_acceleration_1(x, xd, current_ma, pk):
    """ẍ of one free normalised spool for the coil current (mA), 1/s² (stop not applied)."""
    w = pk[P_WV]
    return w * w * (current_ma / pk[P_IRATED] - x) - 2.0 * pk[P_ZV] * w * xd


@njit(cache=True, inline="always", error_model="numpy")
def spool_rates_1(x, xd, current_ma, pk):
    """(ẋ, ẍ) of one spool with its mechanical stops at ± ``spool_stroke``.

    On a stop the spool can only leave it: motion and acceleration into the stop are
    removed, and a velocity into it (left inside an integration stage) is taken up at
    the spool's own rate 4 ω_v.  The integrator also projects the state onto the stroke
    after every step (:func:`spool_stop_1`): an inelastic stop.
    """
    acc = spool_acceleration_1(x, xd, current_ma, pk)
    stop = pk[P_XSTOP]
    w = pk[P_WV]
    at_hi, at_lo = x >= stop, x <= -stop
    rate = min(xd, 0.0) if at_hi else (max(xd, 0.0) if at_lo else xd)
    acc = (
        min(acc, 0.0) - 4.0 * w * max(xd, 0.0)
        if at_hi
        else (max(acc, 0.0) - 4.0 * w * min(xd, 0.0) if at_lo else acc)
    )
    return rate, acc


@njit(cache=True, inline="always", error_model="numpy")
def spool_stop_1(x, xd, pk):
    """(x, ẋ) projected onto the stroke: on or past a stop, at the stop with no velocity into it."""
    stop = pk[P_XSTOP]
    at_hi, at_lo = x >= stop, x <= -stop
    return (
        stop if at_hi else (-stop if at_lo else x),
        min(xd, 0.0) if at_hi else (max(xd, 0.0) if at_lo else xd),
    )


@njit(cache=True, inline="always", error_model="numpy")
def _mixture(p, pk, simd):
    """(v, −dv/dp) of the oil–air mixture at gauge pressure ``p`` (Pa): its volume per
    unit volume of its oil at atmospheric pressure and that volume's compliance (1/Pa).

    ``v = exp(−(p_abs − p_atm)/β) + x(p) (p_atm / p_abs)^(1/n)`` with the free air
    ``x(p) = α_e + α_r max(0, 1 − p_abs/p_atm)`` (Merritt 1967, §2.3; released air by
    Henry's law in equilibrium, Gholizadeh et al. 2011); the absolute pressure is kept
    above 1 Pa (the gas law's pole).  Three divisions: the right-hand side evaluates it
    twelve times."""
    pa = max(p + ATMOSPHERE_PA, 1.0)
    inv_pa = 1.0 / pa
    inv_beta = 1.0 / pk[P_BETA]
    n = pk[P_NPOLY]
    ratio = ATMOSPHERE_PA * inv_pa
    ratio = ratio if simd or n == 1.0 else ratio ** (1.0 / n)  # isothermal: no power
    liquid = _exp(-(pa - ATMOSPHERE_PA) * inv_beta, simd)
    air_r = pk[P_AIR_R]
    low = pa < ATMOSPHERE_PA  # below atmospheric pressure air comes out of solution
    free = pk[P_AIR_E] + (air_r * (1.0 - pa * (1.0 / ATMOSPHERE_PA)) if low else 0.0)
    release = air_r * (1.0 / ATMOSPHERE_PA) * ratio if low else 0.0
    gas = free * ratio
    return liquid + gas, liquid * inv_beta + gas * inv_pa / n + release


@njit(cache=True, inline="always", error_model="numpy")
def specific_volume(p, pk):
    """v(p): volume of the oil–air mixture per unit volume of its oil at atmospheric pressure.

    ``v = exp(−(p_abs − p_atm)/β) + x(p) (p_atm / p_abs)^(1/n)`` with the free air
    ``x(p) = α_e + α_r max(0, 1 − p_abs/p_atm)`` (Merritt 1967, §2.3; released air by
    Henry's law in equilibrium, Gholizadeh et al. 2011).  A chamber of volume V holds
    oil of atmospheric volume ``V / v(p)``: what mass conservation is stated in.
    """
    return _mixture(p, pk, False)[0]


@njit(cache=True, inline="always", error_model="numpy")
def effective_bulk_modulus(p, pk):
    """β_e(p) = −v / (dv/dp) of the oil–air mixture at gauge pressure ``p`` (Pa).

    A function of the pressure alone (no hysteresis), so ``ṗ = β_e(p) / V · (Q − V̇)``
    conserves the oil: any closed cycle of volume returns to the starting pressure.  It
    equals the oil's ``β`` at high pressure and falls towards ``n p_abs`` as the free
    air expands near vacuum, which holds a drained chamber above absolute zero.
    """
    v, compliance = _mixture(p, pk, False)
    return v / compliance


@njit(cache=True, inline="always", error_model="numpy")
def chamber_pressure_rate(p, volume, net_flow, pk, simd=False):
    """ṗ = β_e(p) / V · Q_net (Pa/s) of a chamber of ``volume`` (m³) at gauge pressure ``p``.

    :func:`effective_bulk_modulus` over the volume times the flow, with one division more
    than the mixture's law (``_mixture``)."""
    v, compliance = _mixture(p, pk, simd)
    return v * net_flow / (compliance * volume)


@njit(cache=True, inline="always", error_model="numpy")
def relief_flow(p, pk):
    """Flow out of a chamber through its relief valve (m³/s, ≥ 0)."""
    over = p - pk[P_PRELIEF]
    return pk[P_KRELIEF] * over if over > 0.0 else 0.0


@njit(cache=True, inline="always", error_model="numpy")
def chamber_volumes_1(y, pk):
    """(V_A, V_B) in m³ at piston displacement ``y`` (m); never below the dead volumes."""
    stroke = pk[P_STROKE]
    y_in = min(max(y, 0.0), stroke)
    return (
        pk[P_V0A] + pk[P_AREA_A] * y_in,
        pk[P_V0B] + pk[P_AREA_B] * (stroke - y_in),
    )


@njit(cache=True, inline="always", error_model="numpy")
def damping_flow_1(pa, pb, pd, pk):
    """(Q_d, ṗ_d): flow A → B through the damping network (m³/s) and its state's rate (Pa/s)."""
    diff = pa - pb - pd
    return pk[P_CD] * diff, diff / pk[P_TAUD]


@njit(cache=True, inline="always", error_model="numpy")
def port_flows_1(pa, pb, qa, qb, qd, pk):
    """(Q_net,A, Q_net,B): flow into each chamber through everything but the piston, m³/s.

    Valve flows, seal leakage (internal A → B and external), damping network, relief.
    """
    leak = pk[P_CI] * (pa - pb) + qd
    ce = pk[P_CE]
    return (
        qa - leak - ce * pa - relief_flow(pa, pk),
        qb + leak - ce * pb - relief_flow(pb, pk),
    )


@njit(cache=True, inline="always", error_model="numpy")
def pressure_rates_1(y, v, pa, pb, qa, qb, qd, pk, simd=False):
    """(ṗ_A, ṗ_B) in Pa/s of one cylinder: ``β_e(p)/V · (Q_net − V̇)`` for each chamber.

    ``V̇ = ±A v`` while the piston is inside its stroke; on an end stop the chamber
    volume is held (the stop takes the motion), consistent with :func:`chamber_volumes_1`.
    """
    va, vb = chamber_volumes_1(y, pk)
    net_a, net_b = port_flows_1(pa, pb, qa, qb, qd, pk)
    inside = 0.0 <= y <= pk[P_STROKE]
    net_a = net_a - pk[P_AREA_A] * v if inside else net_a
    net_b = net_b + pk[P_AREA_B] * v if inside else net_b
    return (
        chamber_pressure_rate(pa, va, net_a, pk, simd),
        chamber_pressure_rate(pb, vb, net_b, pk, simd),
    )


@njit(cache=True, inline="always", error_model="numpy")
def end_stop_force_1(y, v, pk):
    """Force of the end stops on one piston (N, + extends); zero inside [0, stroke]."""
    k, c, stroke = pk[P_KSTOP], pk[P_CSTOP], pk[P_STROKE]
    below = -k * y - c * min(v, 0.0)
    above = -k * (y - stroke) - c * max(v, 0.0)
    return below if y < 0.0 else (above if y > stroke else 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def fast_tanh(x, simd=False):
    """tanh(x) to a few ulp from one ``exp`` (libm's tanh goes through ``expm1``, ~4× the
    cost of ``exp``, and was a tenth of the right-hand side): a Taylor series below
    |x| = 1/64 (truncation < 1e-17 relative), ``(1 − e)/(1 + e)``, ``e = exp(−2|x|)``,
    above (rounding < 1e-14 relative at |x| = 1/64, falling as |x| grows)."""
    a = abs(x)
    a2 = a * a
    taylor = a * (1.0 + a2 * (-1.0 / 3.0 + a2 * (2.0 / 15.0 + a2 * (-17.0 / 315.0))))
    e = _exp(-2.0 * a, simd)
    t = taylor if a < 0.015625 else (1.0 - e) / (1.0 + e)
    return t if x >= 0.0 else -t


@njit(cache=True, inline="always", error_model="numpy")
def friction_force_1(v, pk, simd=False):
    """Seal friction of one piston opposing its velocity (N, same sign as ``v``)."""
    return pk[P_CV] * v + pk[P_FC] * fast_tanh(v / pk[P_VC], simd)


@njit(cache=True, inline="always", error_model="numpy")
def actuator_force_1(y, v, pa, pb, pk, simd=False):
    """Net force of one cylinder on its leg (N, + pushes the platform away from the base)."""
    return (
        pa * pk[P_AREA_A]
        - pb * pk[P_AREA_B]
        - friction_force_1(v, pk, simd)
        + end_stop_force_1(y, v, pk)
    )


@njit(cache=True, inline="always", error_model="numpy")
def supply_pressure_rate(p_s, draw, pk):
    """ṗ_S (Pa/s) of the supply: pump flow minus the valves' draw, over the accumulator.

    ``draw`` is the total flow the six valves take from the supply (m³/s, their Q_P).  The
    pressure-compensated pump delivers ``Q_pump · clip((p_set − p_S) / Δp_reg, 0, 1)``;
    above the relief setting the supply relief opens.  Zero with an ideal supply.
    """
    frac = (pk[P_SUPPLY] - p_s) / pk[P_DPREG]
    frac = min(max(frac, 0.0), 1.0)
    rate = (pk[P_QPUMP] * frac - draw - relief_flow(p_s, pk)) / pk[P_CSUP]
    return 0.0 if pk[P_IDEAL] > 0.5 else rate


@njit(cache=True, inline="always", error_model="numpy")
def cylinder_rates(y, v, spool, spool_rate, pa, pb, pd, ps, current_ma, pk, simd=False):
    """One cylinder and its valve, composed from the laws above: (F (N), Q_P (m³/s), ẋ, ẍ,
    ṗ_A, ṗ_B, ṗ_d) at piston displacement ``y`` (m) and velocity ``v`` (m/s), spool
    ``spool`` and its rate, chamber pressures ``pa, pb``, damping state ``pd``, supply
    ``ps`` (Pa) and coil current ``current_ma``: what the right-hand side needs of it."""
    force = actuator_force_1(y, v, pa, pb, pk, simd)
    qa, qb, qp = valve_flow_1(spool, pa, pb, ps, pk)
    qd, dpd = damping_flow_1(pa, pb, pd, pk)
    dpa, dpb = pressure_rates_1(y, v, pa, pb, qa, qb, qd, pk, simd)
    dx, dxd = spool_rates_1(spool, spool_rate, current_ma, pk)
    return force, qp, dx, dxd, dpa, dpb, dpd


# ---------------------------------------------------------------- array wrappers (six cylinders)
@njit(cache=True)
def valve_flows(spool, p_a, p_b, p_s, pk):
    """Flows (Q_A, Q_B) into chambers A and B through the four-way valves, m³/s.

    ``spool`` is the normalised spool position (+1 full opening P→A, B→T); pressures in Pa
    (arrays of one shape, e.g. (6,)); ``p_s`` the supply pressure (scalar, Pa).
    """
    q_a = np.empty_like(spool)
    q_b = np.empty_like(spool)
    for i in range(spool.size):
        q_a.flat[i], q_b.flat[i], _ = valve_flow_1(spool.flat[i], p_a.flat[i], p_b.flat[i], p_s, pk)
    return q_a, q_b


@njit(cache=True)
def supply_flows(spool, p_a, p_b, p_s, pk):
    """Flow Q_P each valve takes from the supply (metering and null leakage), m³/s."""
    out = np.empty_like(spool)
    for i in range(spool.size):
        _, _, out.flat[i] = valve_flow_1(spool.flat[i], p_a.flat[i], p_b.flat[i], p_s, pk)
    return out


@njit(cache=True)
def spool_acceleration(spool, spool_rate, current_ma, pk):
    """ẍ of the free normalised spools (stops not applied) for the coil currents (mA), 1/s²."""
    out = np.empty_like(spool)
    for i in range(spool.size):
        out.flat[i] = spool_acceleration_1(
            spool.flat[i], spool_rate.flat[i], current_ma.flat[i], pk
        )
    return out


@njit(cache=True)
def spool_rates(spool, spool_rate, current_ma, pk):
    """(ẋ, ẍ) of the normalised spools with their stops, for the coil currents (mA)."""
    dx = np.empty_like(spool)
    dxd = np.empty_like(spool)
    for i in range(spool.size):
        dx.flat[i], dxd.flat[i] = spool_rates_1(
            spool.flat[i], spool_rate.flat[i], current_ma.flat[i], pk
        )
    return dx, dxd


@njit(cache=True)
def bulk_modulus(p, pk):
    """β_e (Pa) of the oil–air mixture at the gauge pressures ``p`` (Pa), any shape."""
    out = np.empty_like(p)
    for i in range(p.size):
        out.flat[i] = effective_bulk_modulus(p.flat[i], pk)
    return out


@njit(cache=True)
def mixture_volume(p, pk):
    """v(p) (:func:`specific_volume`) at the gauge pressures ``p`` (Pa), any shape."""
    out = np.empty_like(p)
    for i in range(p.size):
        out.flat[i] = specific_volume(p.flat[i], pk)
    return out


@njit(cache=True)
def port_flows(p_a, p_b, q_a, q_b, q_d, pk):
    """(Q_net,A, Q_net,B) of :func:`port_flows_1` for arrays of one shape, m³/s."""
    na = np.empty_like(p_a)
    nb = np.empty_like(p_a)
    for i in range(p_a.size):
        na.flat[i], nb.flat[i] = port_flows_1(
            p_a.flat[i], p_b.flat[i], q_a.flat[i], q_b.flat[i], q_d.flat[i], pk
        )
    return na, nb


@njit(cache=True)
def chamber_volumes(y, pk):
    """(V_A, V_B) in m³ at piston displacements ``y`` (m)."""
    va = np.empty_like(y)
    vb = np.empty_like(y)
    for i in range(y.size):
        va.flat[i], vb.flat[i] = chamber_volumes_1(y.flat[i], pk)
    return va, vb


@njit(cache=True)
def damping_flow(p_a, p_b, p_d, pk):
    """(Q_d, ṗ_d) of the six damping networks."""
    q = np.empty_like(p_a)
    r = np.empty_like(p_a)
    for i in range(p_a.size):
        q.flat[i], r.flat[i] = damping_flow_1(p_a.flat[i], p_b.flat[i], p_d.flat[i], pk)
    return q, r


@njit(cache=True)
def pressure_rates(y, v, p_a, p_b, q_a, q_b, q_d, pk):
    """(ṗ_A, ṗ_B) in Pa/s from the valve flows, piston motion, leakage, damping network, relief."""
    dpa = np.empty_like(p_a)
    dpb = np.empty_like(p_b)
    for i in range(p_a.size):
        dpa.flat[i], dpb.flat[i] = pressure_rates_1(
            y.flat[i],
            v.flat[i],
            p_a.flat[i],
            p_b.flat[i],
            q_a.flat[i],
            q_b.flat[i],
            q_d.flat[i],
            pk,
        )
    return dpa, dpb


@njit(cache=True)
def friction_force(v, pk):
    """Seal friction opposing the piston velocities (N, same sign as ``v``)."""
    out = np.empty_like(v)
    for i in range(v.size):
        out.flat[i] = friction_force_1(v.flat[i], pk)
    return out


@njit(cache=True)
def end_stop_force(y, v, pk):
    """Force of the end stops on the pistons (N, + extends); zero inside [0, stroke]."""
    out = np.empty_like(y)
    for i in range(y.size):
        out.flat[i] = end_stop_force_1(y.flat[i], v.flat[i], pk)
    return out


@njit(cache=True)
def actuator_force(y, v, p_a, p_b, pk):
    """Net force of each cylinder on its leg (N, + pushes the platform away from the base)."""
    out = np.empty_like(y)
    for i in range(y.size):
        out.flat[i] = actuator_force_1(y.flat[i], v.flat[i], p_a.flat[i], p_b.flat[i], pk)
    return out


def rest_state(
    params: ActuatorParams, force_n, p_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(spool, p_A, p_B) that hold each cylinder at rest under the load ``force_n`` (N).

    With null leakage a valve at null puts both chambers near half the supply pressure,
    whose force on a single-rod piston is not the load: the spool sits at the small
    offset (its null bias) at which the valve's flows into both chambers balance the
    seal leakage with ``p_A A_A − p_B A_B = F``.  Arrays of shape (n,) in, SI units;
    the damping network carries no flow at rest.  Raises ValueError if no rest exists
    (a load beyond what the supply can hold).  ``p_s`` is the supply pressure, Pa.
    """
    from scipy.optimize import root

    pk = params.packed(1.0)  # the stroke does not enter the flows
    a_a, a_b = params.piston_area_m2, params.annulus_area_m2
    force = np.atleast_1d(np.asarray(force_n, float))
    if params.null_leakage_m3s == 0.0:
        # an ideal critically lapped valve: closed at null, the seal leakage balances
        # with p_A = p_B (the external leakage's slow drift aside)
        p = force / (a_a - a_b)
        return np.zeros_like(force), p, p.copy()
    out = np.empty((3, force.size))
    mid = 0.5 * (p_s + params.tank_pressure_pa)
    for i, f in enumerate(force):

        def residual(u, f=f):
            x, pa, pb = u[0] * 1e-3, u[1] * 1e6, u[2] * 1e6
            qa, qb, _ = valve_flow_1(x, pa, pb, p_s, pk)
            na, nb = port_flows_1(pa, pb, qa, qb, 0.0, pk)
            return [na * 1e6, nb * 1e6, (pa * a_a - pb * a_b - f) * 1e-3]

        pa0 = (f + 2 * mid * a_b) / (a_a + a_b)
        sol = root(residual, [0.0, pa0 / 1e6, (2 * mid - pa0) / 1e6], method="hybr", tol=1e-12)
        res = np.abs(residual(sol.x))
        if not (sol.success or res.max() < 1e-9) or abs(sol.x[0] * 1e-3) >= 1.0:
            raise ParameterError(
                f"no rest state for cylinder {i + 1} under {f:.1f} N at supply {p_s:.3g} Pa "
                "(the valve cannot hold this load: the leg is too flat or the pressure too "
                f"low): {' '.join(str(sol.message).split())}"
            )
        out[:, i] = sol.x[0] * 1e-3, sol.x[1] * 1e6, sol.x[2] * 1e6
    return out[0], out[1], out[2]


def steady_velocity(params: ActuatorParams, spool: float, load_force_n: float = 0.0) -> float:
    """Steady piston velocity (m/s) at a fixed spool opening and load, leakage neglected.

    Closed form of the flow law for the matched valve: extending (spool > 0),
    ``A_A v = K x √(p_S − p_A)`` and ``A_B v = K x √(p_B − p_T)`` with
    ``p_A A_A − p_B A_B = F`` give ``v = K x √((p_S A_A − p_T A_B − F) / (A_A³ + A_B³))``;
    retracting, likewise with the chambers' roles swapped.  Valid while the laminar
    smoothing is negligible (pressure drops ≫ ``laminar_pressure_pa``) and the friction
    is included in ``load_force_n``.
    """
    a_a, a_b = params.piston_area_m2, params.annulus_area_m2
    k = params.valve_flow_gain * abs(spool)
    ps, pt = params.supply_pressure_pa, params.tank_pressure_pa
    if spool >= 0:
        drive = ps * a_a - pt * a_b - load_force_n
        return k * math.sqrt(max(drive, 0.0) / (a_a**3 + a_b**3))
    drive = ps * a_b - pt * a_a + load_force_n
    return -k * math.sqrt(max(drive, 0.0) / (a_a**3 + a_b**3))
