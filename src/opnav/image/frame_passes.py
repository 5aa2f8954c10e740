"""Compiled (numba) passes over a whole frame that do in one read what numpy does in several.

A star-ID detection of a 0.5-Mpx frame costs about 10 ms, and every full-frame numpy pass
(a conversion, a reduction) costs 0.1–0.3 ms of it, more when the frame is no longer in the
cache (opnav starid between frames); each pass here gives the same numbers as the numpy
calls it replaces. ``NUMBA_DISABLE_JIT=1`` runs them as plain Python.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def float32_copy(pixels, out):
    """``out[...] = pixels`` rounded to float32 (as ``pixels.astype(np.float32)``); returns whether every value is
    finite after the rounding (a float64 beyond float32's range becomes inf, as numpy makes it)."""
    height, width = pixels.shape
    bad = False
    for i in range(height):
        for j in range(width):
            value = np.float32(pixels[i, j])
            out[i, j] = value
            bad |= not math.isfinite(value)
    return not bad
