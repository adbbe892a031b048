"""atan2, sine and cosine for the controller's compiled per-row kernels, in double precision.

numba calls libm for ``math.atan2``, ``math.sin`` and ``math.cos``: one call per value, which
keeps a loop over participants scalar (about 35 ns an atan2 on this 2-core box, 3.5 ms for
100,000 rows). These are branch-free polynomials that LLVM vectorises inside such loops (an
atan2 about 1 ns a row in a 100,000-row loop), within 1 ulp of libm's, i.e. about 1e-16 rad:
Cephes' rational atan (Moshier, ``atan.c``: |x| <= 0.66 directly, up to tan(3 pi / 8) about
pi / 4, above about pi / 2) and its sin / cos polynomials after a three-part Cody-Waite reduction
by pi / 2 (``sin.c``; accurate for |x| up to about 1e5 rad, far beyond the yaws here, which are
wrapped to [-pi, pi]). Kernels must be compiled with ``error_model="numpy"`` to vectorise (the
default Python error model checks every division). The controller's per-row kernels are also
compiled with ``fastmath={"contract"}``: a product and a sum may fuse into one multiply-add with one
rounding (FMA, where the CPU has it; at most half an ulp per operation, never worse than the two
roundings), and nothing else of fast math: no reassociation, NaN and infinities (a point not
seen) propagate as ever. The turning pass, mostly these polynomials, is about 13 % faster so.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

_PI_2 = math.pi / 2
_PI_4 = math.pi / 4
_MOREBITS = 6.123233995736765886130e-17  # pi / 2 - float(pi / 2)
_TWO_OVER_PI = 2.0 / math.pi
# pi / 2 in three parts (Cephes' DP1..DP3 doubled): j * _PIO2_1 is exact for small integers j.
_PIO2_1 = 1.57079625129699707031e0
_PIO2_2 = 7.54978941586159635335e-8
_PIO2_3 = 5.39030285815811905290e-15
_ROUNDING = 6755399441055744.0  # 1.5 * 2^52: x + it - it rounds x to an integer, half to even


@njit(inline="always", error_model="numpy")
def round_half_even(x: float) -> float:
    """``x`` (|x| < 2^51) rounded to the nearest integer, halves to even, as ``np.rint``; a
    sum and a difference (no libm call, so a loop around it vectorises)."""
    return (x + _ROUNDING) - _ROUNDING


@njit(inline="always", error_model="numpy")
def atan2(y: float, x: float) -> float:
    """The angle of (x, y), radians in [-pi, pi], as ``math.atan2`` (0 at the origin)."""
    ax, ay = abs(x), abs(y)
    steep = ay > ax
    num = ax if steep else ay
    den = ay if steep else ax  # num / den in [0, 1]
    mid = num > 0.66 * den
    # Above 0.66: atan(r) = pi / 4 + atan((r - 1) / (r + 1)), with (r - 1) / (r + 1) taken as
    # (num - den) / (num + den): one division fewer (they are the dearest operation here).
    top = num - den if mid else num
    bottom = num + den if mid else den
    u = top / bottom if bottom > 0.0 else 0.0
    z = u * u
    p = -8.750608600031904122785e-1 * z - 1.615753718733365076637e1
    p = (p * z - 7.500855792314704667340e1) * z - 1.228866684490136173410e2
    p = p * z - 6.485021904942025371773e1
    q = (z + 2.485846490142306297962e1) * z + 1.650270098316988542046e2
    q = (q * z + 4.328810604912902668951e2) * z + 4.853903996359136964868e2
    q = q * z + 1.945506571482613964425e2
    a = u + u * (z * p / q)
    a = (_PI_4 + (a + 0.5 * _MOREBITS)) if mid else a
    a = (_PI_2 - a + _MOREBITS) if steep else a
    a = (math.pi - a) if x < 0.0 else a
    return math.copysign(a, y)


@njit(inline="always", error_model="numpy")
def small_sin_cos(r: float) -> tuple[float, float]:
    """(sin r, cos r) of ``r`` radians in [-pi/4, pi/4] (no range reduction)."""
    z = r * r
    ps = 1.58962301576546568060e-10 * z - 2.50507477628578072866e-8
    ps = (ps * z + 2.75573136213857245213e-6) * z - 1.98412698295895385996e-4
    ps = (ps * z + 8.33333333332211858878e-3) * z - 1.66666666666666307295e-1
    pc = -1.13585365213876817300e-11 * z + 2.08757008419747316778e-9
    pc = (pc * z - 2.75573141792967388112e-7) * z + 2.48015872888517045348e-5
    pc = (pc * z - 1.38888888888730564116e-3) * z + 4.16666666666665929218e-2
    return r + r * z * ps, 1.0 - 0.5 * z + z * z * pc


@njit(inline="always", error_model="numpy")
def sin_cos(x: float) -> tuple[float, float]:
    """(sin x, cos x) of ``x`` radians (|x| up to about 1e5)."""
    j = round_half_even(x * _TWO_OVER_PI)
    s, c = small_sin_cos(((x - j * _PIO2_1) - j * _PIO2_2) - j * _PIO2_3)  # in [-pi/4, pi/4]
    q = j - 4.0 * round_half_even(0.25 * j - 0.375)  # the quadrant, 0 to 3 (j an integer)
    odd = (q == 1.0) | (q == 3.0)
    sin = c if odd else s
    cos = s if odd else c
    sin = -sin if q >= 2.0 else sin
    cos = -cos if (q == 1.0) | (q == 2.0) else cos
    return sin, cos


@njit(
    types.void(types.float64[::1], types.float64[::1], types.float64[::1]),
    cache=True,
    error_model="numpy",
)
def cos_sin_rows(angle: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> None:
    """``cos`` and ``sin`` (N,) of ``angle`` (N,) radians, written in place."""
    for i in range(angle.shape[0]):
        sin[i], cos[i] = sin_cos(angle[i])
