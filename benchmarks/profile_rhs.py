"""The single plant's right-hand side, law by law, against a per-operation bound.

Times each law of :func:`stewart_pin.sim_kernels._rhs_lanes` on its own, in a compiled
loop over the six cylinders (as the right-hand side evaluates it), and the whole
right-hand side; beside each, the law's operation count and the time those operations
take at best on one core (``--ghz`` and the cycles per operation below, from Agner Fog's
instruction tables for AMD Zen 3: FP add/mul/FMA 0.5 cycle, division 4.5, square root
6, libm's exp ~20 and sin/cos ~40 cycles of throughput).  Reports per-evaluation CPU
times (ns) and the ratio measured / bound; the sum of the laws against the whole shows
what composition costs on top (loads, stores, the accumulations).

Run: ``python benchmarks/profile_rhs.py [--n 200000] [--ghz 2.45]`` (numba compiles first).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import tyro
from numba import njit

from stewart_pin import hydraulics as H
from stewart_pin import sim_kernels as K
from stewart_pin.hydraulics import ActuatorParams
from stewart_pin.leg_kernels import leg_jacobian_row, leg_vector, rotation_entries
from stewart_pin.params import Geometry

CYCLES = {"flop": 0.5, "div": 4.5, "sqrt": 6.0, "exp": 20.0, "trig": 40.0}
"""Throughput cycles per scalar operation (AMD Zen 3, Agner Fog; libm's exp, sin, cos)."""

# operations per right-hand-side evaluation, counted from the laws' source (flops: add,
# sub, mul, FMA, min/max, selects)
OPS = {
    "rotation (6 sin/cos, 9 entries)": {"trig": 6, "flop": 16},
    "leg geometry and Jacobian ×6": {"flop": 6 * 38, "div": 6 * 3, "sqrt": 6},
    "actuator force (friction, stops) ×6": {"flop": 6 * 24, "div": 6 * 2, "exp": 6},
    "valve flow ×6": {"flop": 6 * 26, "sqrt": 6 * 4, "div": 6 * 2},
    "damping, leakage, volumes ×6": {"flop": 6 * 22, "div": 6},
    "chamber pressure rates ×12": {"flop": 12 * 16, "div": 12 * 3, "exp": 12},
    "spool ×6": {"flop": 6 * 14, "div": 6},
    "supply": {"flop": 8, "div": 2},
    "rigid platform": {"flop": 150},
    "Cholesky solve 6×6": {"flop": 130, "sqrt": 6, "div": 6},
}


@dataclass
class Args:
    n: int = 200000
    """Evaluations per timing."""
    ghz: float = 2.45
    """The core's clock for the bound, GHz."""
    repeat: int = 3
    """Timings per law (best taken)."""


GEOMETRY = Geometry()
BASE = np.ascontiguousarray(GEOMETRY.base_hinges_m)
PLAT = np.ascontiguousarray(GEOMETRY.platform_hinges_m)
LEG0 = np.ascontiguousarray(GEOMETRY.initial_leg_lengths_m)
PK = ActuatorParams().packed(GEOMETRY.stroke_m)
PP = np.array([1000.0, 58.0, 63.0, 101.0, 0.01, -0.02, 0.15])


def _state() -> np.ndarray:
    from stewart_pin import kinematics as kin

    s = np.zeros(K.N_STATE)
    s[0:6] = kin.mid_stroke_pose() + np.array([0.01, -0.02, 0.01, 0.03, -0.02, 0.04])
    s[6:12] = [0.05, -0.1, 0.02, 0.1, -0.2, 0.05]
    s[12:18] = [-0.5, -0.2, 0.1, 0.3, 0.6, 0.9]
    s[18:24] = 3.0
    s[24:30] = np.linspace(5e6, 9e6, 6)
    s[30:36] = np.linspace(8e6, 4e6, 6)
    s[36:42] = 1e5
    s[42] = 13.9e6
    return s


@njit(cache=True)
def _rotation(n, s):
    acc = 0.0
    for k in range(n):
        r = rotation_entries(s[3] + 1e-9 * k, s[4], s[5])
        acc += r[0] + r[4] + r[8]
    return acc


@njit(cache=True)
def _legs(n, s, base, plat):
    acc = 0.0
    r = rotation_entries(s[3], s[4], s[5])
    for k in range(n):
        x = s[0] + 1e-12 * k
        for i in range(6):
            ax, ay, az, lx, ly, lz, length = leg_vector(
                x, s[1], s[2], r, plat[i, 0], plat[i, 1], plat[i, 2],
                base[i, 0], base[i, 1], base[i, 2],
            )  # fmt: skip
            ux, uy, uz, j3, j4, j5 = leg_jacobian_row(ax, ay, az, lx, ly, lz, length)
            acc += ux * s[6] + uy * s[7] + uz * s[8] + j3 * s[9] + j4 * s[10] + j5 * s[11]
    return acc


@njit(cache=True)
def _force(n, s, pk):
    acc = 0.0
    for k in range(n):
        for i in range(6):
            acc += H.actuator_force_1(0.1 + 1e-9 * k, 0.01 * (i - 2.5), s[24 + i], s[30 + i], pk)
    return acc


@njit(cache=True)
def _valve(n, s, pk):
    acc = 0.0
    for k in range(n):
        for i in range(6):
            qa, qb, qp = H.valve_flow_1(s[12 + i], s[24 + i] + k, s[30 + i], s[42], pk)
            acc += qa + qb + qp
    return acc


@njit(cache=True)
def _damping(n, s, pk):
    acc = 0.0
    for k in range(n):
        for i in range(6):
            qd, dpd = H.damping_flow_1(s[24 + i] + k, s[30 + i], s[36 + i], pk)
            va, vb = H.chamber_volumes_1(0.1 + 1e-9 * k, pk)
            na, nb = H.port_flows_1(s[24 + i], s[30 + i], 1e-4, -1e-4, qd, pk)
            acc += qd + dpd + va + vb + na + nb
    return acc


@njit(cache=True)
def _chambers(n, s, pk):
    acc = 0.0
    for k in range(n):
        for i in range(6):
            acc += H.chamber_pressure_rate(s[24 + i] + k, 2e-4, 1e-4, pk)
            acc += H.chamber_pressure_rate(s[30 + i] + k, 3e-4, -1e-4, pk)
    return acc


@njit(cache=True)
def _spool(n, s, pk):
    acc = 0.0
    for k in range(n):
        for i in range(6):
            dx, dxd = H.spool_rates_1(s[12 + i] + 1e-9 * k, s[18 + i], 12.0, pk)
            acc += dx + dxd
    return acc


@njit(cache=True)
def _supply(n, s, pk):
    acc = 0.0
    for k in range(n):
        acc += H.supply_pressure_rate(s[42] + k, 1e-3, pk)
    return acc


@njit(cache=True)
def _platform(n, s, pp):
    m = np.zeros(36)
    h = np.zeros(6)
    r = rotation_entries(s[3], s[4], s[5])
    for k in range(n):
        K.add_platform(r, s[9] + 1e-9 * k, s[10], s[11], pp, 0, 1, m, 0, h, 0, 1)
    return m[0] + h[0]


@njit(cache=True)
def _cholesky(n, m0):
    o = np.zeros(K.O_ROWS)
    acc = 0.0
    for k in range(n):
        for a in range(36):
            o[K.OM + a] = m0[a]
        for a in range(6):
            o[K.OW + a] = 1.0 + 1e-9 * k
        K._cholesky_lanes(o, 1)
        acc += o[K.OW]
    return acc


@njit(cache=True)
def _whole(n, g, o):
    acc = 0.0
    for _ in range(n):
        g[K.GX] += 1e-12
        K._rhs_one(g, o, True)
        acc += o[K.OD + 7]
    return acc


def _cpu(fn, *args) -> float:
    t = time.process_time()
    fn(*args)
    return time.process_time() - t


def main(args: Args) -> None:
    s = _state()
    m_p, _ = K.platform_dynamics(s[0:6], s[6:12], PP)
    m0 = (m_p + 50.0 * np.eye(6)).ravel().copy()
    g = np.zeros(K.G_ROWS)
    o = np.zeros(K.O_ROWS)
    K._put_plant(g, 0, 1, PK, BASE, PLAT, LEG0, PP)
    K._put_legs(g, 0, 1, 50.0 * np.eye(6), np.zeros(6))
    g[K.GX : K.GX + K.N_STATE] = s
    g[K.GC : K.GC + 6] = 10.0
    runs = {
        "rotation (6 sin/cos, 9 entries)": (_rotation, s),
        "leg geometry and Jacobian ×6": (_legs, s, BASE, PLAT),
        "actuator force (friction, stops) ×6": (_force, s, PK),
        "valve flow ×6": (_valve, s, PK),
        "damping, leakage, volumes ×6": (_damping, s, PK),
        "chamber pressure rates ×12": (_chambers, s, PK),
        "spool ×6": (_spool, s, PK),
        "supply": (_supply, s, PK),
        "rigid platform": (_platform, s, PP),
        "Cholesky solve 6×6": (_cholesky, m0),
    }
    print(f"{'law':40s} {'ns':>7s} {'bound ns':>9s} {'ratio':>6s}")
    total = total_bound = 0.0
    for name, (fn, *a) in runs.items():
        fn(10, *a)
        ns = min(_cpu(fn, args.n, *a) for _ in range(args.repeat)) / args.n * 1e9
        bound = sum(CYCLES[k] * v for k, v in OPS[name].items()) / args.ghz
        total += ns
        total_bound += bound
        print(f"{name:40s} {ns:7.1f} {bound:9.1f} {ns / bound:6.2f}")
    _whole(10, g, o)
    whole = min(_cpu(_whole, args.n, g, o) for _ in range(args.repeat)) / args.n * 1e9
    print(f"{'sum of the laws':40s} {total:7.1f} {total_bound:9.1f} {total / total_bound:6.2f}")
    print(
        f"{'whole right-hand side (_rhs_one)':40s} {whole:7.1f} {total_bound:9.1f} {whole / total_bound:6.2f}"
    )
    assert math.isfinite(o[K.OD + 7])


if __name__ == "__main__":
    main(tyro.cli(Args))
