"""sin and cos as the FMUs compute them, vectorized in numpy, bit for bit.

The FMUs take their transcendental functions from the Rust `libm` crate (src/math.rs: musl's
fdlibm algorithms), so their results are the same on every platform. A host that evaluates the
paper's reference sin(2 pi t) itself (``scenarios.sine_reference``, for armfmu.study) must get those
same bits, or a closed loop with the reference computed here would differ in the last bit from one
with the TrajectoryGenerator FMU. numpy's sin is the C library's, and differs from libm's in about one
value in six. This is libm's `sin`/`cos` (k_sin, k_cos, rem_pio2 up to |x| < 2^20 pi/2) in
elementwise IEEE operations (numpy never fuses a*b+c); tests/python/fmu/test_trajectory_generator.py
checks it against the FMU over dense grids.
"""

from __future__ import annotations

import numpy as np

_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11

_TO_INT = 1.5 / 2.2204460492503131e-16
_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_1, _PIO2_1T = 1.57079632673412561417e00, 6.07710050650619224932e-11
_PIO2_2, _PIO2_2T = 6.07710050630396597660e-11, 2.02226624879595063154e-21
_PIO2_3, _PIO2_3T = 2.02226624871116645580e-21, 8.47842766036889956997e-32


def _k_sin(x, y):
    """k_sin(x, y, iy = 1); with y = 0 it equals k_sin(x, 0, 0) bit for bit only where libm
    uses it so (|x| < pi/4 calls go through _k_sin0)."""
    z = x * x
    w = z * z
    r = _S2 + z * (_S3 + z * _S4) + z * w * (_S5 + z * _S6)
    v = z * x
    return x - ((z * (0.5 * y - v * r) - y) - v * _S1)


def _k_sin0(x):
    z = x * x
    w = z * z
    r = _S2 + z * (_S3 + z * _S4) + z * w * (_S5 + z * _S6)
    v = z * x
    return x + v * (_S1 + z * r)


def _k_cos(x, y):
    z = x * x
    w = z * z
    r = z * (_C1 + z * (_C2 + z * _C3)) + w * w * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * r - x * y))


def _high_word(x):
    return ((x.view(np.uint64) >> np.uint64(32)) & np.uint64(0x7FFFFFFF)).astype(np.int64)


def _exponent(x):
    return ((x.view(np.uint64) >> np.uint64(52)) & np.uint64(0x7FF)).astype(np.int64)


def _refine(f_n, r, p, pt):
    """One more round of rem_pio2's Cody-Waite reduction with pi/2 = ... + p + pt: (r, w, y0)."""
    w = f_n * p
    r2 = r - w
    w = f_n * pt - ((r - r2) - w)
    return r2, w, r2 - w


def _medium(x, ix):
    f_n = (x * _INV_PIO2 + _TO_INT) - _TO_INT
    n = f_n.astype(np.int64)
    r = x - f_n * _PIO2_1
    w = f_n * _PIO2_1T  # 1st round, good to 85 bits
    y0 = r - w
    ex = ix >> 20
    # 2nd round (118 bits) where the 1st cancelled more than 16 bits, 3rd (151 bits) past 49
    for p, pt, lost in ((_PIO2_2, _PIO2_2T, 16), (_PIO2_3, _PIO2_3T, 49)):
        more = ex - _exponent(y0) > lost
        if not more.any():
            break
        r2, w2, y02 = _refine(f_n, r, p, pt)
        r, w, y0 = np.where(more, r2, r), np.where(more, w2, w), np.where(more, y02, y0)
    y1 = (r - y0) - w
    return n, y0, y1


def _near(x, k):
    """x - k pi/2 in two parts, for the small multiples rem_pio2 handles without rint."""
    pos = x > 0
    a, at = k * _PIO2_1, k * _PIO2_1T
    z = np.where(pos, x - a, x + a)
    y0 = np.where(pos, z - at, z + at)
    y1 = np.where(pos, (z - y0) - at, (z - y0) + at)
    return np.where(pos, k, -k), y0, y1


def _rem_pio2(x):
    """libm's rem_pio2 for 0 < |x| < 2^20 pi/2: (n, y0, y1) with x - n pi/2 = y0 + y1."""
    ix = _high_word(x)
    n, y0, y1 = _medium(x, ix)
    cases = [  # (mask, k): rem_pio2's shortcuts; the cancellation cases stay on _medium
        ((ix <= 0x4002D97C) & ((ix & 0xFFFFF) != 0x921FB), 1),
        ((ix > 0x4002D97C) & (ix <= 0x400F6A7A) & ((ix & 0xFFFFF) != 0x921FB), 2),
        ((ix > 0x400F6A7A) & (ix <= 0x4015FDBC) & (ix != 0x4012D97C), 3),
        ((ix > 0x4015FDBC) & (ix <= 0x401C463B) & (ix != 0x401921FB), 4),
    ]
    for mask, k in cases:
        if mask.any():
            nk, a, b = _near(x, float(k))
            n, y0, y1 = np.where(mask, nk.astype(np.int64), n), np.where(mask, a, y0), np.where(mask, b, y1)
    return n, y0, y1


def sin_cos(x):
    """(sin x, cos x) with libm's bits, elementwise; |x| must be below 2^20 pi/2 (1.6e6)."""
    x = np.asarray(x, dtype=np.float64)
    shape = x.shape
    x = np.ascontiguousarray(x).reshape(-1)
    if not np.all(np.isfinite(x)) or np.any(np.abs(x) >= 1.6e6):
        raise ValueError("armfmu.libm.sin_cos: arguments must be finite and below 1.6e6 in magnitude")
    ix = _high_word(x)
    small = ix <= 0x3FE921FB  # |x| ~< pi/4
    with np.errstate(all="ignore"):
        n, y0, y1 = _rem_pio2(np.where(small, 1.0, x))
        s, c = _k_sin(y0, y1), _k_cos(y0, y1)
        q = n & 3
        sin = np.select([q == 0, q == 1, q == 2], [s, c, -s], -c)
        cos = np.select([q == 0, q == 1, q == 2], [c, -s, -c], s)
        sin = np.where(small, np.where(ix < 0x3E500000, x, _k_sin0(x)), sin)
        cos = np.where(small, np.where(ix < 0x3E46A09E, 1.0, _k_cos(x, 0.0)), cos)
    return sin.reshape(shape), cos.reshape(shape)
