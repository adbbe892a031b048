"""A sine the compiler can vectorise: :func:`sines` of a contiguous array.

``math.sin`` in a numba loop is a call into libm per element (about 30 ns here), and numba has
no vector sine without Intel's SVML (which this machine's llvmlite is not built with): the
simulated crowd's three sway sines per member were two thirds of its 25,000-member sample.
This is fdlibm's (Sun, 1993) method without its branches, so LLVM compiles the loop to AVX2:
the argument reduced by the nearest multiple of pi/2 in two parts (Cody & Waite 1980: 33 bits
of pi/2, then the next 53), then fdlibm's minimax polynomials for sine and cosine on
[-pi/4, pi/4], the quadrant choosing one and its sign. Against ``numpy.sin``: within 2e-16
absolute, and 1 unit in the last place where ``|sin x| > 1e-3`` (tested); for ``|x| >=``
:data:`EXACT_BELOW`, where the reduction would lose bits, :func:`sines` calls ``math.sin``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

EXACT_BELOW = 2.0**19 * math.pi / 2
"""Largest ``|x|`` the two-part reduction keeps exact: ``k * PIO2_HI`` is exact for ``|k| <
2**20`` (33 bits times 20)."""

_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_HI = 1.57079632673412561417e00  # the first 33 bits of pi/2
_PIO2_LO = 6.07710050650619224932e-11  # pi/2 - _PIO2_HI
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


@njit(inline="always", fastmath={"contract"})
def _sine(x: float) -> float:
    k = math.floor(x * _TWO_OVER_PI + 0.5)
    r = (x - k * _PIO2_HI) - k * _PIO2_LO  # in [-pi/4, pi/4], up to rounding
    z = r * r
    sin = r + z * r * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    w = z * z
    tail = z * z * (_C1 + z * (_C2 + z * _C3)) + w * w * z * (_C4 + z * (_C5 + z * _C6))
    half = 0.5 * z
    big = 1.0 - half
    cos = big + (((1.0 - big) - half) + tail)
    quadrant = k - 4.0 * math.floor(0.25 * k)  # 0, 1, 2 or 3
    value = cos if quadrant == 1.0 or quadrant == 3.0 else sin
    return -value if quadrant >= 2.0 else value


@njit(cache=True, nogil=True, error_model="numpy", fastmath={"contract"})
def sines(x: np.ndarray, out: np.ndarray) -> None:
    """``out[:] = sin(x)`` for contiguous 1-D float64 arrays of one length, radians: one
    vectorised pass, then ``math.sin`` for the elements with ``|x| >=`` :data:`EXACT_BELOW`."""
    for i in range(x.shape[0]):
        out[i] = _sine(x[i])
    for i in range(x.shape[0]):
        if abs(x[i]) >= EXACT_BELOW:
            out[i] = math.sin(x[i])
