"""Robust statistics of background cells, compiled (numba): clipped medians and widths of sorted samples.

Each row of a (cells, samples) array holds one background cell's samples,
sorted ascending with NaN last (numpy's SIMD sort, ~10× faster than a compiled
comparison sort, or a compiled counting sort for whole numbers, 1.3–1.7× faster
still). The kernels here walk the sorted rows:

* **Sorting.** Rows of values whole numbers apart (integer frames) are sorted by counting
  (:func:`sort_whole_rows`, the same sorted rows), the others by numpy.
* **Dequantised quantiles.** Integer data (8-bit JPEG/PNG frames, 16-bit
  counts) take a few distinct values across the noise; the quantile of such a
  sample jumps by whole codes, so a median or a 68 % width would be off by up
  to half a code (a bias of 0.5 DN against a filtered noise of 0.3 DN on a
  dark 8-bit sky). With the data's quantum q > 0, each sample stands for a
  uniform spread over ±q/2 (the code's bin) and the quantile inverts that
  piecewise-linear distribution: exact for a density that is flat within a bin.
* **Iterative ±k σ clipping** of each cell (SExtractor, Bertin & Arnouts
  1996, §3.1): median and σ = half the 15.87–84.13 % inter-quantile width of
  what is kept, until the kept range stops changing.
* **Censored skies.** A frame whose lowest value holds a notable share of the
  pixels was clipped there (a background-subtracted frame stored with
  negatives set to 0: its median pixel is 0). Quantiles below the floor are
  unknown, those above it are untouched, so a cell with a share f₀ of its
  samples at the floor takes its Gaussian mean and σ from two quantiles
  above it, p_a = max(½, f₀ + 0.05) and p_b = min(p_a + 0.34, 0.97):
  σ = (Q(p_b) − Q(p_a)) / (z_b − z_a), mean = Q(p_a) − σ z_a (z = Φ⁻¹(p)),
  clipping only above.

``NUMBA_DISABLE_JIT=1`` runs them as ordinary Python, for debugging.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

Q_LOW, Q_HIGH = 0.158655, 0.841345
"""Probabilities of ±1 σ of a Gaussian."""
MIN_VALID_FRACTION = 0.3
"""A cell with fewer usable samples (unmasked and kept by the clipping) than this fraction gives no statistic."""
CENSORED_SHARE = 0.1
"""A cell with at least this share of its samples at a censored frame's floor is estimated from above the floor."""
MAX_CENSORED_SHARE = 0.95
"""Above this share at the floor a cell has too few sky samples above it to measure anything."""


@njit(cache=True)
def inverse_normal(p: float) -> float:
    """Φ⁻¹(p) of the standard normal, p in (0, 1), by Newton's method on math.erf (|error| < 1e-12)."""
    z = 0.0
    for _ in range(60):
        cdf = 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))
        pdf = math.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)
        step = (cdf - p) / max(pdf, 1e-300)
        step = min(max(step, -1.0), 1.0)
        z -= step
        if abs(step) < 1e-13:
            break
    return z


@njit(cache=True)
def _lower_bound(s, lo, hi, value):
    """First index i in [lo, hi) with s[i] >= value (hi if none)."""
    while lo < hi:
        mid = (lo + hi) // 2
        if s[mid] < value:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def _upper_bound(s, lo, hi, value):
    """First index i in [lo, hi) with s[i] > value (hi if none)."""
    while lo < hi:
        mid = (lo + hi) // 2
        if s[mid] <= value:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def quantile_sorted(s, lo, hi, p, quantum):
    """p-quantile of the sorted s[lo:hi]; ``quantum`` > 0: each value spread uniformly over ±quantum/2."""
    n = hi - lo
    if n <= 0:
        return np.nan
    if quantum <= 0.0:
        position = lo + p * (n - 1)
        below = int(math.floor(position))
        above = min(below + 1, hi - 1)
        fraction = position - below
        return (1.0 - fraction) * s[below] + fraction * s[above]
    rank = p * n
    k = lo + min(int(rank), n - 1)
    value = s[k]
    half = 0.5 * quantum
    first = _lower_bound(s, lo, hi, value - half)
    last = _lower_bound(s, lo, hi, value + half)
    if last <= first:
        return value
    return value - half + quantum * (rank - (first - lo)) / (last - first)


@njit(cache=True)
def _censored_moments(s, lo, hi, floor_count, quantum):
    """Gaussian mean and σ of s[lo:hi] whose first ``floor_count`` values are censored at the floor."""
    n = hi - lo
    share = floor_count / n
    p_a = max(0.5, share + 0.05)
    p_b = min(p_a + 0.34, 0.97)
    if p_b <= p_a + 0.05:
        return np.nan, np.nan
    q_a = quantile_sorted(s, lo, hi, p_a, quantum)
    q_b = quantile_sorted(s, lo, hi, p_b, quantum)
    z_a, z_b = inverse_normal(p_a), inverse_normal(p_b)
    sigma = (q_b - q_a) / (z_b - z_a)
    return q_a - sigma * z_a, sigma


@njit(cache=True)
def clipped_statistics(samples, valid, clip_sigma, quantum, floor_value, censored, iterations):
    """Clipped median (or censored mean) and σ of each sorted row; NaN for rows without enough samples.

    Returns (level, sigma, from_floor): from_floor True where the censored estimator was used; a row with
    more than MAX_CENSORED_SHARE at the floor has level = floor and σ = NaN (no noise measurable).

    ``samples`` (cells, m) sorted with NaN last; ``valid`` (cells,) finite counts; ``floor_value``: the
    censored frame's floor (``censored`` True) — samples at or below floor + quantum/2 are censored.
    """
    n_cells, m = samples.shape
    level = np.full(n_cells, np.nan)
    sigma = np.full(n_cells, np.nan)
    from_floor = np.zeros(n_cells, dtype=np.bool_)
    least = max(3, MIN_VALID_FRACTION * m)
    for cell in range(n_cells):
        s = samples[cell]
        lo, hi = 0, valid[cell]
        if hi < least:
            continue
        floor_count = _upper_bound(s, 0, hi, floor_value + 0.5 * quantum) if censored else 0
        if floor_count > MAX_CENSORED_SHARE * hi:
            level[cell] = floor_value  # the sky sits at the floor: no noise measurable here
            from_floor[cell] = True
            continue
        use_censored = censored and floor_count >= CENSORED_SHARE * hi
        from_floor[cell] = use_censored
        mu, sd = 0.0, 0.0
        for _ in range(iterations + 1):
            if use_censored:
                mu, sd = _censored_moments(s, 0, hi, floor_count, quantum)
            else:
                mu = quantile_sorted(s, lo, hi, 0.5, quantum)
                sd = 0.5 * (quantile_sorted(s, lo, hi, Q_HIGH, quantum) - quantile_sorted(s, lo, hi, Q_LOW, quantum))
            if not (sd >= 0.0):
                break
            half = 0.5 * quantum
            new_lo = 0 if use_censored else _lower_bound(s, 0, valid[cell], mu - clip_sigma * sd - half)
            new_hi = _upper_bound(s, 0, valid[cell], mu + clip_sigma * sd + half)
            if new_lo == lo and new_hi == hi:
                break
            if new_hi - new_lo < 3 or new_hi <= floor_count:
                break
            lo, hi = new_lo, new_hi
        if hi - lo >= least and sd >= 0.0:
            level[cell], sigma[cell] = mu, sd
    return level, sigma, from_floor


@njit(cache=True)
def difference_sigma(differences, valid, quantum):
    """σ of one pixel from each sorted row of adjacent-pixel differences: (Q84 − Q16)/(2√2), dequantised."""
    n_cells, m = differences.shape
    sigma = np.full(n_cells, np.nan)
    least = max(3, MIN_VALID_FRACTION * m)
    for cell in range(n_cells):
        if valid[cell] < least:
            continue
        s = differences[cell]
        width = quantile_sorted(s, 0, valid[cell], Q_HIGH, quantum) - quantile_sorted(s, 0, valid[cell], Q_LOW, quantum)
        sigma[cell] = width / (2.0 * math.sqrt(2.0))
    return sigma


@njit(cache=True)
def sample_quantum(samples, valid):
    """(quantum, floor, floor share) of the sorted sample rows.

    quantum: the smallest gap between distinct values when every value is the floor plus a whole number
    of it (integer data, a channel mean of integers, scaled counts), else 0 (continuous data); floor: the
    smallest sample; floor share: the fraction of samples within quantum/2 of it.
    """
    n_cells = samples.shape[0]
    floor = np.inf
    top = -np.inf
    total = 0
    for cell in range(n_cells):
        if valid[cell] > 0:
            floor = min(floor, samples[cell, 0])
            top = max(top, samples[cell, valid[cell] - 1])
            total += valid[cell]
    if total == 0 or not top > floor:
        return 0.0, floor, 1.0
    gap = np.inf
    for cell in range(n_cells):
        s = samples[cell]
        for i in range(1, valid[cell]):
            d = s[i] - s[i - 1]
            if d > 0.0 and d < gap:
                gap = d
    quantum = gap
    if not quantum > 1e-6 * (top - floor):
        quantum = 0.0
    else:
        inverse = 1.0 / quantum
        for cell in range(n_cells):
            s = samples[cell]
            previous = np.nan
            for i in range(valid[cell]):
                if s[i] == previous:  # sorted: runs of one code are checked once
                    continue
                previous = s[i]
                steps = (s[i] - floor) * inverse
                if abs(steps - round(steps)) > 1e-3 + 1e-6 * steps:
                    quantum = 0.0
                    break
            if quantum == 0.0:
                break
    at_floor = 0
    for cell in range(n_cells):
        at_floor += _upper_bound(samples[cell], 0, valid[cell], floor + 0.5 * quantum)
    return quantum, floor, at_floor / total


@njit(cache=True)
def cell_samples(image, ny, nx, cell_rows, cell_cols, step, mode, surface):
    """Each cell's samples (every ``step`` px) as one row of a (ny·nx, a·b) float32 array, unsorted.

    ``mode`` 0: the pixel values; 1: the difference with the right-hand neighbour (the left-hand one
    in the last column); 2: the value minus ``surface``, a (ny·a, nx·b) array on the same sample grid.
    """
    a = (cell_rows + step - 1) // step
    b = (cell_cols + step - 1) // step
    width = image.shape[1]
    out = np.empty((ny * nx, a * b), dtype=np.float32)
    for i in range(ny):
        for j in range(nx):
            cell = i * nx + j
            for k in range(a):
                r = i * cell_rows + k * step
                for m in range(b):
                    c = j * cell_cols + m * step
                    value = image[r, c]
                    if mode == 1:
                        value = value - image[r, c + 1 if c + 1 < width else c - 1]
                    elif mode == 2:
                        value = value - surface[i * a + k, j * b + m]
                    out[cell, k * b + m] = value
    return out


@njit(cache=True)
def sort_whole_rows(rows, max_span):
    """Sort in place (ascending, NaN last) the rows of ``rows`` whose finite values lie whole numbers apart, at most
    ``max_span`` from the least, by counting (O(n + span) where a comparison sort is O(n log n)): the same sorted
    rows as ``np.sort`` gives (each value is the least plus a whole number, exactly). Returns (finite count of
    every row, which rows were sorted); the others are left as they were, for np.sort.

    Most real frames are 8- or 16-bit integers, whose cell samples and adjacent-pixel differences take a few
    hundred distinct values. Each row's counts are kept in four interleaved histograms, so that runs of one value
    do not wait on the same counter."""
    n_rows, m = rows.shape
    finite = np.empty(n_rows, dtype=np.int64)
    done = np.zeros(n_rows, dtype=np.bool_)
    counts = np.zeros((4, max_span + 1), dtype=np.int32)
    for cell in range(n_rows):
        row = rows[cell]
        lo, hi = np.inf, -np.inf
        for v in range(m):
            lo = min(lo, row[v])
            hi = max(hi, row[v])
        whole = lo <= hi and hi - lo <= max_span  # False for a row without a finite value, or with an inf
        n = 0
        if whole:
            for v in range(m):
                x = row[v]
                if x == x:
                    d = x - lo
                    k = int(d)
                    if k != d:
                        whole = False
                        break
                    counts[v & 3, k] += 1
                    n += 1
        if not whole:
            counts[:, :] = 0
            n = 0
            for v in range(m):
                n += math.isfinite(row[v])
            finite[cell] = n
            continue
        finite[cell] = n
        pos = 0
        for k in range(int(hi - lo) + 1):
            c = counts[0, k] + counts[1, k] + counts[2, k] + counts[3, k]
            if c:
                x = np.float32(lo + k)
                for t in range(pos, pos + c):
                    row[t] = x
                pos += c
                counts[0, k], counts[1, k], counts[2, k], counts[3, k] = 0, 0, 0, 0
        for t in range(pos, m):
            row[t] = np.nan
        done[cell] = True
    return finite, done


@njit(cache=True)
def grid_value(grid, step, row, col):
    """Bilinear value at numpy pixel [row, col] of a grid of samples at (m − ½)·step px in both axes (a
    :meth:`opnav.image.background.Mesh.coarse_grid`): what OpenCV's resize of the grid gives there."""
    u = (row + 0.5) / step + 0.5
    v = (col + 0.5) / step + 0.5
    m, n = int(u), int(v)
    fu, fv = u - m, v - n
    return ((1.0 - fu) * ((1.0 - fv) * grid[m, n] + fv * grid[m, n + 1])
            + fu * ((1.0 - fv) * grid[m + 1, n] + fv * grid[m + 1, n + 1]))


@njit(cache=True)
def matrix_product(a, b):
    """a·b for small float64 matrices, single-threaded (a multithreaded BLAS spins idle threads on products
    this small, which costs more CPU than the product itself)."""
    n, m = a.shape
    p = b.shape[1]
    out = np.zeros((n, p))
    for i in range(n):
        for k in range(m):
            weight = a[i, k]
            for j in range(p):
                out[i, j] += weight * b[k, j]
    return out
