"""Compiled inner loops of star identification: the pattern search and the candidate matching.

Why compiled: a lost-in-space solve is a few hundred operations on arrays of
4–50 elements. In numpy each costs a few µs of call overhead whatever its
size, which kept a solve at 1–2 ms (benchmarks/bench_starid.py); the same
loops compiled by numba run in tens of µs. Both functions are plain loops
over small arrays in numba's nopython mode, compiled on first use and cached
on disk (``cache=True``: once per installation, in ``__pycache__``).
``NUMBA_DISABLE_JIT=1`` runs them as ordinary Python, for debugging.

:func:`search_patterns` — the Tetra search (Brown & Stubis 2017; see
``opnav.starid.database`` for the hash): for each detection quadruple, the six
edge angles, the sorted ratios, their quantization within the propagated
tolerance (every corner of the bin box), the patterns of those keys whose size
and ratios agree, and for each such hit the 4-star attitude (SVD, Markley 1988)
with a test that all four stars fit it.

:func:`usable_centroids` — the input step: finite centroids inside the image,
brightest first, with their σ in pixels and radians.

:func:`match_refined` — the verification's matching (``opnav.starid.verify``):
project catalog stars with a candidate attitude through the pinhole +
Brown–Conrady camera (opnav.camera, same formulas), pair each with the nearest
unused detection within the match radius (one-to-one, closest pairs first),
refit the attitude to those pairs (weighted SVD), and match again;
:func:`verify_candidate` adds the catalog stars carried to the epoch before it and
the final fit after it (opnav.wahba_core.fit_core).

Conventions are opnav's: camera frame uvw (u boresight, v left, w up), pixel x
right / y down with the origin at the image's upper-left corner, attitude
matrix A with v_camera = A @ v_icrf, angles in radians.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from opnav.wahba_core import WAHBA_OK, fit_core, svd_rotation, weighted_profile

SQRT2 = np.sqrt(2.0)


@njit(cache=True)
def _cdf_at(x: float, grid_start: float, grid_step: float, cdf: np.ndarray) -> float:
    """Linear interpolation of ``cdf`` tabulated on the uniform grid grid_start + i·grid_step (as np.interp)."""
    if grid_step <= 0.0:
        return cdf[-1] if x >= grid_start else cdf[0]
    t = (x - grid_start) / grid_step
    if t <= 0.0:
        return cdf[0]
    last = cdf.shape[0] - 1
    if t >= last:
        return cdf[last]
    i = int(t)
    return cdf[i] + (cdf[i + 1] - cdf[i]) * (t - i)


@njit(cache=True)
def search_patterns(vectors, sigma_rad, quads, span_rad, n_sigma, fov_tolerance_frac, key_start, rank_terms,
                    db_log_edges, db_ratios, db_patterns, star_vectors, cdf_start, cdf_step, cdf, max_hits):
    """Candidate attitudes from the detection quadruples ``quads`` (module docstring).

    ``vectors`` (n, 3) detection unit vectors (camera frame), ``sigma_rad`` (n,) their 1-σ per-axis
    errors; ``quads`` (Q, 4) positions, in search order; ``span_rad`` the largest pattern edge
    accepted; ``n_sigma`` the tolerance in propagated σ; ``fov_tolerance_frac`` the plate-scale
    tolerance; the database arrays (patterns sorted by key, ``key_start`` the first pattern of every
    key, ``rank_terms`` (5, bins) the key terms); the tabulated distribution of ln(largest edge)
    (``cdf`` on the grid cdf_start + i·cdf_step); at most ``max_hits`` hits are taken.

    Returns (matrices (H, 3, 3) of the hits whose four stars fit one rotation, in search order;
    quadruples looked up; hits found; hits taken; expected chance hits summed over the lookups).
    """
    n = vectors.shape[0]
    angles = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            d2 = 0.0
            for k in range(3):
                d = vectors[i, k] - vectors[j, k]
                d2 += d * d
            angles[i, j] = angles[j, i] = 2.0 * np.arcsin(min(np.sqrt(d2) * 0.5, 1.0))
    bins = rank_terms.shape[1]
    half_bin = 0.5 / bins
    n_total = max(db_log_edges.shape[0], 1)
    hit_quad = np.empty(max(max_hits, 0), np.int64)
    hit_pattern = np.empty(max(max_hits, 0), np.int64)
    hit_sigma = np.empty(max(max_hits, 0))
    edges = np.empty(6)
    ratios = np.empty(5)
    tol = np.empty(5)
    lo = np.empty(5, np.int64)
    hi = np.empty(5, np.int64)
    chosen = np.empty(5, np.int64)
    n_looked_up = 0
    n_hits = 0
    expected = 0.0
    for q in range(quads.shape[0]):
        a, b, c, d = quads[q, 0], quads[q, 1], quads[q, 2], quads[q, 3]
        edges[0], edges[1], edges[2] = angles[a, b], angles[a, c], angles[a, d]
        edges[3], edges[4], edges[5] = angles[b, c], angles[b, d], angles[c, d]
        for i in range(1, 6):  # insertion sort of six numbers
            value = edges[i]
            j = i - 1
            while j >= 0 and edges[j] > value:
                edges[j + 1] = edges[j]
                j -= 1
            edges[j + 1] = value
        largest = edges[5]
        sigma_edge = SQRT2 * max(max(sigma_rad[a], sigma_rad[b]), max(sigma_rad[c], sigma_rad[d]))
        if not (largest <= span_rad and largest > 20.0 * sigma_edge):
            continue
        n_looked_up += 1
        box = 1.0
        for i in range(5):
            r = edges[i] / largest
            t = min(n_sigma * sigma_edge * np.sqrt(1.0 + r * r) / largest + 1e-4, half_bin)
            ratios[i] = r
            tol[i] = t
            lo[i] = int(min(max((r - t) * bins, 0.0), bins - 1.0))
            hi[i] = int(min(max((r + t) * bins, 0.0), bins - 1.0))
            box *= 2.0 * t * bins / (hi[i] - lo[i] + 1)
        log_edge = np.log(largest)
        log_tol = n_sigma * sigma_edge / largest + fov_tolerance_frac
        coarse = 0
        for corner in range(32):
            key = 0
            valid = True
            for i in range(5):
                if (corner >> (4 - i)) & 1:
                    if hi[i] == lo[i]:
                        valid = False  # repeats the corner taking "lo" here
                        break
                    chosen[i] = hi[i]
                else:
                    chosen[i] = lo[i]
                if i > 0 and chosen[i] < chosen[i - 1]:
                    valid = False  # decreasing bins: the key of no sorted ratios
                    break
                key += rank_terms[i, chosen[i]]
            if not valid:
                continue
            first, last = key_start[key], key_start[key + 1]
            coarse += last - first
            for p in range(first, last):
                if abs(db_log_edges[p] - log_edge) > log_tol:
                    continue
                close = True
                for i in range(5):
                    if abs(db_ratios[p, i] - ratios[i]) > tol[i]:
                        close = False
                        break
                if not close:
                    continue
                if n_hits < max_hits:
                    hit_quad[n_hits] = q
                    hit_pattern[n_hits] = p
                    hit_sigma[n_hits] = sigma_edge
                n_hits += 1
        in_scale = (_cdf_at(log_edge + log_tol, cdf_start, cdf_step, cdf)
                    - _cdf_at(log_edge - log_tol, cdf_start, cdf_step, cdf))
        expected += (coarse + 1.0) * box * min(1.0, in_scale + 1.0 / n_total)
    n_taken = min(n_hits, max_hits)
    matrices = np.empty((n_taken, 3, 3))
    n_ok = 0
    body = np.empty((4, 3))
    reference = np.empty((4, 3))
    equal_weights = np.ones(4)
    distance = np.empty(4)
    centre = np.empty(3)
    order = np.empty(4, np.int64)
    for h in range(n_taken):
        quad = quads[hit_quad[h]]
        # canonical order: by distance from the pattern centroid (stable), as in the database
        for k in range(3):
            centre[k] = 0.25 * (vectors[quad[0], k] + vectors[quad[1], k] + vectors[quad[2], k] + vectors[quad[3], k])
        for m in range(4):
            distance[m] = 0.0
            for k in range(3):
                distance[m] += (vectors[quad[m], k] - centre[k]) ** 2
        for m in range(4):
            order[m] = m
        for i in range(1, 4):
            m = order[i]
            j = i - 1
            while j >= 0 and distance[order[j]] > distance[m]:
                order[j + 1] = order[j]
                j -= 1
            order[j + 1] = m
        stars = db_patterns[hit_pattern[h]]
        for m in range(4):
            for k in range(3):
                body[m, k] = vectors[quad[order[m]], k]
                reference[m, k] = star_vectors[stars[m], k]
        rotation = svd_rotation(weighted_profile(body, reference, equal_weights))
        # the four stars must fit the rotation within their errors (a wrong correspondence or a
        # mirrored pattern does not)
        misfit = 0.0
        for m in range(4):
            d2 = 0.0
            for i in range(3):
                rotated = rotation[i, 0] * reference[m, 0] + rotation[i, 1] * reference[m, 1] + \
                    rotation[i, 2] * reference[m, 2]
                d2 += (body[m, i] - rotated) ** 2
            misfit = max(misfit, np.sqrt(d2))
        if misfit <= 2.0 * n_sigma * hit_sigma[h]:
            matrices[n_ok] = rotation
            n_ok += 1
    return matrices[:n_ok], n_looked_up, n_hits, n_taken, expected


@njit(cache=True)
def _project(directions, matrix, camera, x_out, y_out):
    """Pixel positions of ICRF ``directions`` (S, 3) with attitude ``matrix``; returns a mask of those in the image.

    ``camera``: (focal_x, focal_y, centre_x, centre_y, width, height, k1, k2, k3, p1, p2), pixels
    (opnav.camera.PinholeCamera.uvw_to_pixel and in_frame, same formulas).
    """
    fx, fy, cx, cy, width, height = camera[0], camera[1], camera[2], camera[3], camera[4], camera[5]
    k1, k2, k3, p1, p2 = camera[6], camera[7], camera[8], camera[9], camera[10]
    inside = np.zeros(directions.shape[0], np.bool_)
    for s in range(directions.shape[0]):
        u = matrix[0, 0] * directions[s, 0] + matrix[0, 1] * directions[s, 1] + matrix[0, 2] * directions[s, 2]
        if u <= 1e-6:
            continue
        v = matrix[1, 0] * directions[s, 0] + matrix[1, 1] * directions[s, 1] + matrix[1, 2] * directions[s, 2]
        w = matrix[2, 0] * directions[s, 0] + matrix[2, 1] * directions[s, 1] + matrix[2, 2] * directions[s, 2]
        x, y = -v / u, -w / u  # image x right, y down: v is left, w is up
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        px, py = cx + fx * xd, cy + fy * yd
        x_out[s], y_out[s] = px, py
        inside[s] = (px >= 0.0) and (px <= width) and (py >= 0.0) and (py <= height)
    return inside


@njit(cache=True)
def _match(x, y, inside, det_x, det_y, radius_px, star_out, det_out):
    """One-to-one pairs (star, detection) closer than ``radius_px``, closest first; returns their number."""
    n_det = det_x.shape[0]
    limit = radius_px * radius_px
    count = 0
    for s in range(x.shape[0]):
        if inside[s]:
            for d in range(n_det):
                dx, dy = x[s] - det_x[d], y[s] - det_y[d]
                if dx * dx + dy * dy < limit:
                    count += 1
    pair_star = np.empty(count, np.int64)
    pair_det = np.empty(count, np.int64)
    pair_d2 = np.empty(count)
    count = 0
    for s in range(x.shape[0]):
        if inside[s]:
            for d in range(n_det):
                dx, dy = x[s] - det_x[d], y[s] - det_y[d]
                d2 = dx * dx + dy * dy
                if d2 < limit:
                    pair_star[count], pair_det[count], pair_d2[count] = s, d, d2
                    count += 1
    order = np.argsort(pair_d2, kind="mergesort")
    star_used = np.zeros(x.shape[0], np.bool_)
    det_used = np.zeros(n_det, np.bool_)
    n = 0
    for k in order:
        s, d = pair_star[k], pair_det[k]
        if star_used[s] or det_used[d]:
            continue
        star_used[s] = True
        det_used[d] = True
        star_out[n], det_out[n] = s, d
        n += 1
    return n


@njit(cache=True)
def match_refined(directions, matrix, camera, det_x, det_y, det_vectors, det_sigma_rad, radius_px, min_stars):
    """Match with ``matrix``, refit (weighted SVD) and match again (module docstring).

    ``directions`` (S, 3) ICRF directions of the catalog stars near the field; ``camera`` as for
    :func:`_project`; detections' pixel positions, camera-frame unit vectors and 1-σ errors (radians).
    Returns (star positions, detection positions) of the final pairs and the number of stars the
    refined attitude puts in the image; no pairs when fewer than ``min_stars`` match at either stage.
    """
    n_stars = directions.shape[0]
    x = np.empty(n_stars)
    y = np.empty(n_stars)
    star_pos = np.empty(n_stars, np.int64)
    det_pos = np.empty(n_stars, np.int64)
    inside = _project(directions, matrix, camera, x, y)
    n = _match(x, y, inside, det_x, det_y, radius_px, star_pos, det_pos)
    if n < min_stars:
        return star_pos[:0], det_pos[:0], 0
    matched = det_pos[:n]
    refined = svd_rotation(weighted_profile(det_vectors[matched], directions[star_pos[:n]],
                                            1.0 / det_sigma_rad[matched] ** 2))
    inside = _project(directions, refined, camera, x, y)
    n = _match(x, y, inside, det_x, det_y, radius_px, star_pos, det_pos)
    n_inside = int(inside.sum())
    if n < min_stars:
        return star_pos[:0], det_pos[:0], n_inside
    return star_pos[:n], det_pos[:n], n_inside


VERIFY_TOO_FEW = -1
"""Status of :func:`verify_candidate` when fewer than ``min_stars`` stars match (else opnav.wahba_core's status)."""


@njit(cache=True)
def verify_candidate(candidates, motion_table, epoch_jyear, cos_radius, matrix, camera, det_x, det_y, det_vectors,
                     det_sigma_rad, radius_px, min_stars, method, k_sigma):
    """The catalog stars near a candidate attitude matched to the detections and the final fit.

    ``candidates``: catalog positions that may lie in the field (StarCatalog.cone_candidates);
    ``motion_table`` the catalog's (StarCatalog.motion_table), carried to ``epoch_jyear``; stars farther
    than acos(``cos_radius``) from the candidate boresight are dropped. Then :func:`match_refined` and
    opnav.wahba_core.fit_core (``method``, one rejection round at ``k_sigma``).

    Returns (status: WAHBA_OK, VERIFY_TOO_FEW or a failed fit's status; catalog positions, detection
    positions and ICRF directions of the matched stars; stars the refined attitude puts in the image;
    A; covariance, rad²; residuals, radians; inlier mask; variance factor).
    """
    n = candidates.shape[0]
    directions = np.empty((n, 3))
    kept = np.empty(n, np.int64)
    m = 0
    for c in range(n):
        row = motion_table[candidates[c]]
        dt = epoch_jyear - row[6]
        vx, vy, vz = row[0] + dt * row[3], row[1] + dt * row[4], row[2] + dt * row[5]
        norm = np.sqrt(vx * vx + vy * vy + vz * vz)
        vx, vy, vz = vx / norm, vy / norm, vz / norm
        if vx * matrix[0, 0] + vy * matrix[0, 1] + vz * matrix[0, 2] >= cos_radius:
            directions[m, 0], directions[m, 1], directions[m, 2] = vx, vy, vz
            kept[m] = candidates[c]
            m += 1
    directions = directions[:m]
    star_pos, det_pos, n_inside = match_refined(directions, matrix, camera, det_x, det_y, det_vectors,
                                                det_sigma_rad, radius_px, min_stars)
    matched = directions[star_pos]
    if star_pos.shape[0] < min_stars:
        return (VERIFY_TOO_FEW, kept[star_pos], det_pos, matched, n_inside, np.eye(3), np.zeros((3, 3)),
                np.zeros(star_pos.shape[0]), np.ones(star_pos.shape[0], np.bool_), 1.0)
    status, rotation, covariance, residuals, inliers, factor, _ = fit_core(
        det_vectors[det_pos], matched, det_sigma_rad[det_pos], method, k_sigma, min_stars, True)
    return status, kept[star_pos], det_pos, matched, n_inside, rotation, covariance, residuals, inliers, factor


@njit(cache=True)
def usable_centroids(x, y, sigma_px, brightness, excluded, width_px, height_px, default_sigma_px, sigma_floor_px,
                     pixel_scale_rad, catalog_sigma_rad):
    """The usable centroids, brightest first, with their errors (opnav.starid.prepare_centroids).

    Usable: finite, inside the image (0 ≤ x ≤ width, 0 ≤ y ≤ height, pixels) and not ``excluded``. Sorted by
    ``brightness`` (descending, stable; NaN last). ``sigma_px`` (per axis, pixels) replaced by
    ``default_sigma_px`` where not finite and positive, then combined with the floor in quadrature; the
    direction σ (radians) adds the catalog σ in quadrature to σ_px · ``pixel_scale_rad``. Returns (rows of the
    input, x, y, σ_px, σ_rad, number of non-finite centroids).
    """
    n = x.shape[0]
    rows = np.empty(n, np.int64)
    key = np.empty(n)
    m = 0
    n_bad = 0
    for i in range(n):
        if not (np.isfinite(x[i]) and np.isfinite(y[i])):
            n_bad += 1
            continue
        if x[i] < 0.0 or x[i] > width_px or y[i] < 0.0 or y[i] > height_px or excluded[i]:
            continue
        rows[m] = i
        key[m] = -brightness[i] if np.isfinite(brightness[i]) else np.inf
        m += 1
    order = np.argsort(key[:m], kind="mergesort")
    rows = rows[:m][order]
    out_x = np.empty(m)
    out_y = np.empty(m)
    out_sigma_px = np.empty(m)
    out_sigma_rad = np.empty(m)
    for k in range(m):
        i = rows[k]
        s = sigma_px[i] if (np.isfinite(sigma_px[i]) and sigma_px[i] > 0.0) else default_sigma_px
        total = np.sqrt(s * s + sigma_floor_px * sigma_floor_px)
        out_x[k], out_y[k], out_sigma_px[k] = x[i], y[i], total
        out_sigma_rad[k] = np.sqrt((total * pixel_scale_rad) ** 2 + catalog_sigma_rad ** 2)
    return rows, out_x, out_y, out_sigma_px, out_sigma_rad, n_bad
