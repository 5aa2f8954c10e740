"""Compiled per-frame steps of star identification around the search and the verification.

Each of these is a handful of numpy operations on arrays of 10–100 elements; in
numpy every operation costs a few µs of call overhead, which made them (with the
Python around them) most of a lost-in-space solve on a centroid list (about
0.3 of 0.6 ms, benchmarks/bench_starid.py). Compiled by numba like
opnav.starid.kernels (``cache=True``, once per installation; opnav.starid.warmup).

:func:`usable_centroids` — the usable detections, brightest first, with their σ
(opnav.starid.inputs); :func:`pinhole_directions` — their camera-frame unit
vectors through a distortion-free camera (the formulas of
opnav.camera.PinholeCamera.pixel_to_uvw; a distorted camera goes through that
method, which removes the distortion iteratively); :func:`trial_vectors` — the
directions at a trial plate scale (opnav.starid.lost_in_space);
:func:`edge_fov` — the edge-to-edge field of view of a fitted camera and its
gradient, :func:`radial_moments` — the sums behind the pinhole-equivalent field of
view (opnav.starid.verify); :func:`band_cone` — the catalog stars that may lie
in a cone, from an index of declination bands sorted by right ascension (the
KD-tree's ball query cost 30–100 µs a candidate, more than the compiled refit).

Conventions are opnav's: pixels x right, y down, origin at the upper-left
corner; camera frame uvw (u boresight, v left, w up); angles in radians unless
a name says degrees.
"""

from __future__ import annotations

import numpy as np
from numba import njit

EDGE_OK, EDGE_FOLDED = 0, 1
"""Status of :func:`edge_fov`: the radial model folds over inside the image (no camera)."""


@njit(cache=True, error_model="numpy")
def usable_centroids(x, y, sigma_px, brightness, excluded, width_px, height_px, default_sigma_px, sigma_floor_px,
                     pixel_scale_rad, catalog_sigma_rad):
    """The usable centroids, brightest first, with their errors (opnav.starid.inputs.prepare_centroids).

    Usable: finite, inside the image (0 ≤ x ≤ width, 0 ≤ y ≤ height, pixels) and not ``excluded``. Sorted by
    ``brightness`` (descending, stable; NaN last). ``sigma_px`` (per axis, pixels) replaced by
    ``default_sigma_px`` where not finite and positive, then combined with ``sigma_floor_px`` in quadrature; the
    direction σ (radians) adds ``catalog_sigma_rad`` in quadrature to σ_px · ``pixel_scale_rad``. Returns (rows
    of the input, x, y, σ_px, σ_rad, number of non-finite centroids).
    """
    n = x.shape[0]
    rows = np.empty(n, np.int64)
    n_usable = 0
    n_bad = 0
    for i in range(n):
        if not (np.isfinite(x[i]) and np.isfinite(y[i])):
            n_bad += 1
        elif 0.0 <= x[i] <= width_px and 0.0 <= y[i] <= height_px and not excluded[i]:
            rows[n_usable] = i
            n_usable += 1
    rows = rows[:n_usable]
    key = np.empty(n_usable)
    for k in range(n_usable):
        b = brightness[rows[k]]
        key[k] = -b if np.isfinite(b) else np.inf
    rows = rows[np.argsort(key, kind="mergesort")]
    out_x, out_y = np.empty(n_usable), np.empty(n_usable)
    total, sigma_rad = np.empty(n_usable), np.empty(n_usable)
    for k in range(n_usable):
        i = rows[k]
        out_x[k], out_y[k] = x[i], y[i]
        s = sigma_px[i]
        if not (np.isfinite(s) and s > 0.0):
            s = default_sigma_px
        total[k] = np.sqrt(s * s + sigma_floor_px * sigma_floor_px)
        angle = total[k] * pixel_scale_rad
        sigma_rad[k] = np.sqrt(angle * angle + catalog_sigma_rad * catalog_sigma_rad)
    return rows, out_x, out_y, total, sigma_rad, n_bad


@njit(cache=True, error_model="numpy")
def pinhole_directions(x, y, focal_x_px, focal_y_px, center_x_px, center_y_px):
    """(N, 3) camera-frame unit vectors of pixels (x, y) through a pinhole without distortion (the paper's
    Eq. 7: S_x' = (c_x − x)/f_x, S_y' = (c_y − y)/f_y, S_u = 1/√(1 + S_x'² + S_y'²), S_v = S_x'·S_u,
    S_w = S_y'·S_u)."""
    n = x.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        sx = (center_x_px - x[i]) / focal_x_px
        sy = (center_y_px - y[i]) / focal_y_px
        su = 1.0 / np.sqrt(1.0 + sx * sx + sy * sy)
        out[i, 0], out[i, 1], out[i, 2] = su, sx * su, sy * su
    return out


@njit(cache=True, error_model="numpy")
def trial_vectors(vectors_uvw, sigma_rad, rows, scale, model_sigma_rad):
    """The directions of detections ``rows`` with their focal plane scaled by 1/``scale`` (plate scale
    g = f / f_nominal) and the σ (rad) the pattern tolerances use: each detection's with the systematic
    ``model_sigma_rad`` in quadrature, over ``scale`` (opnav.starid.lost_in_space)."""
    n = rows.shape[0]
    vectors = np.empty((n, 3))
    sigma = np.empty(n)
    for k in range(n):
        i = rows[k]
        v1 = vectors_uvw[i, 1] / vectors_uvw[i, 0] / scale
        v2 = vectors_uvw[i, 2] / vectors_uvw[i, 0] / scale
        norm = np.sqrt(1.0 + v1 * v1 + v2 * v2)
        vectors[k, 0], vectors[k, 1], vectors[k, 2] = 1.0 / norm, v1 / norm, v2 / norm
        sigma[k] = np.sqrt(sigma_rad[i] ** 2 + model_sigma_rad * model_sigma_rad) / scale
    return vectors, sigma


@njit(cache=True, error_model="numpy")
def _radial_inverse(xd, k1, k2, k3):
    """x with x·(1 + k₁x² + k₂x⁴ + k₃x⁶) = xd (Newton, started from the first-order inverse), the derivative
    of that map at x, and False where the model folds over (its slope not positive)."""
    if k1 == 0.0 and k2 == 0.0 and k3 == 0.0:
        return xd, 1.0, True
    x2 = xd * xd
    x = xd * (1.0 - x2 * (k1 + x2 * k2))
    for _ in range(30):
        x2 = x * x
        slope = 1.0 + x2 * (3.0 * k1 + x2 * (5.0 * k2 + 7.0 * k3 * x2))
        if not slope > 0.0:
            return x, slope, False
        step = (x * (1.0 + x2 * (k1 + x2 * (k2 + x2 * k3))) - xd) / slope
        x -= step
        if abs(step) < 1e-14 * abs(xd):
            break
    x2 = x * x
    return x, 1.0 + x2 * (3.0 * k1 + x2 * (5.0 * k2 + 7.0 * k3 * x2)), True


@njit(cache=True, error_model="numpy")
def edge_fov(focal_px, center_px, size_px, k1, k2, k3, rc2, gradient):
    """Full field of view edge to edge through the principal point along one axis, radial distortion included
    (tangential terms neglected), degrees, and its gradient (degrees per unit) in (ln g, a₁, a₂, δc) into
    ``gradient`` (4,) (opnav.starid.camera_fit θ: a₁ = k₁ρ_c², a₂ = k₂ρ_c⁴, ``rc2`` = ρ_c²). Returns
    (field of view, status EDGE_OK or EDGE_FOLDED)."""
    total = 0.0
    for k in range(4):
        gradient[k] = 0.0
    for side in range(2):
        edge = size_px - center_px if side == 0 else center_px
        sign = 1.0 if side == 0 else -1.0
        xd = edge / focal_px
        x, slope, ok = _radial_inverse(xd, k1, k2, k3)
        if not ok:
            return np.nan, EDGE_FOLDED
        total += np.arctan(x)
        scale = 1.0 / ((1.0 + x * x) * slope)  # dθ/dxd at fixed distortion, dθ/d(−∂D) otherwise
        gradient[0] -= xd * scale
        gradient[1] -= x ** 3 / rc2 * scale
        gradient[2] -= x ** 5 / (rc2 * rc2) * scale
        gradient[3] -= sign / focal_px * scale
    for k in range(4):
        gradient[k] = np.degrees(gradient[k])
    return np.degrees(total), EDGE_OK


@njit(cache=True, error_model="numpy")
def radial_moments(directions, matrix, sigma_px, system_variance, k1, k2, k3):
    """Σ w r², Σ w r² (k₁r² + k₂r⁴ + k₃r⁶), Σ w r⁴ and Σ w r⁶ over stars of ICRF unit vectors ``directions`` (n, 3)
    seen through ``matrix`` (ICRF → camera uvw), r² = (v² + w²)/u² their squared tangent-plane radius, weights
    w = 1/(σ² + ``system_variance``) from the centroid σ ``sigma_px`` (px; opnav.starid.verify.pinhole_equivalent_fov)."""
    s2 = 0.0
    s_poly = 0.0
    s4 = 0.0
    s6 = 0.0
    for i in range(directions.shape[0]):
        u = matrix[0, 0] * directions[i, 0] + matrix[0, 1] * directions[i, 1] + matrix[0, 2] * directions[i, 2]
        v = matrix[1, 0] * directions[i, 0] + matrix[1, 1] * directions[i, 1] + matrix[1, 2] * directions[i, 2]
        w = matrix[2, 0] * directions[i, 0] + matrix[2, 1] * directions[i, 1] + matrix[2, 2] * directions[i, 2]
        r2 = (v * v + w * w) / (u * u)
        weight = 1.0 / (sigma_px[i] * sigma_px[i] + system_variance)
        s2 += weight * r2
        s_poly += weight * r2 * r2 * (k1 + r2 * (k2 + r2 * k3))
        s4 += weight * r2 * r2
        s6 += weight * r2 * r2 * r2
    return s2, s_poly, s4, s6


@njit(cache=True, error_model="numpy")
def band_cone(band_start, band_ra, band_star, band_width_rad, center, radius_rad):
    """Ascending catalog positions of every star of a declination-band index (opnav.starid.resources.SkyIndex)
    within ``radius_rad`` of the ICRF unit vector ``center``, and possibly a few more (a superset: the callers
    keep the exact ones): the bands the cone's declinations touch, and in each the right ascensions within the
    cone's extent, asin(sin r / cos δ₀) either side of the centre (all of them when the cone holds a pole)."""
    n_bands = band_start.shape[0] - 1
    dec = np.arcsin(min(1.0, max(-1.0, center[2])))
    ra = np.arctan2(center[1], center[0]) % (2.0 * np.pi)
    lo = max(0, int(np.floor((dec - radius_rad + 0.5 * np.pi) / band_width_rad)))
    hi = min(n_bands - 1, int(np.floor((dec + radius_rad + 0.5 * np.pi) / band_width_rad)))
    whole = abs(dec) + radius_rad >= 0.5 * np.pi - 1e-9
    half = np.pi
    if not whole:
        half = np.arcsin(min(1.0, np.sin(radius_rad) / np.cos(dec))) + 1e-9
        whole = half >= np.pi
    total = 0
    for b in range(lo, hi + 1):
        total += band_start[b + 1] - band_start[b]
    out = np.empty(total, np.int64)
    n = 0
    for b in range(lo, hi + 1):
        start, stop = band_start[b], band_start[b + 1]
        if whole:
            for k in range(start, stop):
                out[n] = band_star[k]
                n += 1
            continue
        # the window [ra − half, ra + half], split where it wraps through 0
        for part in range(2):
            if part == 0:
                a, z = ra - half, ra + half
            elif ra - half < 0.0:
                a, z = ra - half + 2.0 * np.pi, 2.0 * np.pi
            elif ra + half > 2.0 * np.pi:
                a, z = 0.0, ra + half - 2.0 * np.pi
            else:
                break
            first = start + np.searchsorted(band_ra[start:stop], max(a, 0.0))
            last = start + np.searchsorted(band_ra[start:stop], min(z, 2.0 * np.pi), side="right")
            for k in range(first, last):
                out[n] = band_star[k]
                n += 1
    result = out[:n]
    result.sort()
    return result
