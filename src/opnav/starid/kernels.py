"""Compiled inner loop of star identification: the pattern search.

Why compiled: a lost-in-space solve is a few hundred operations on arrays of
4–50 elements. In numpy each costs a few µs of call overhead whatever its
size, which kept a solve at 1–2 ms (benchmarks/bench_starid.py); the same
loops compiled by numba run in tens of µs. They are plain loops over small
arrays in numba's nopython mode, compiled on first use and cached on disk
(``cache=True``: once per installation, in ``__pycache__``; opnav.starid.warmup).
``NUMBA_DISABLE_JIT=1`` runs them as ordinary Python, for debugging.

:func:`search_levels` — the Tetra search (Brown & Stubis 2017; see
``opnav.starid.database`` for the hash): for each detection quadruple, the six
edge angles, the sorted ratios, their quantization within the propagated
tolerance (every corner of the bin box), the patterns of those keys whose size
lies in the window of plate scales searched and whose ratios agree, and for
each such hit the plate scale it implies and the 4-star attitude (SVD, Markley
1988) with a test that all four stars fit it at that scale. It takes the
quadruples level by level (opnav.starid.lost_in_space.LEVELS) and returns at the
first level that gives candidates, so that a frame crosses from Python into
the compiled search once or twice rather than once per level (each crossing,
with the trial directions and the n² edge angles it recomputes, cost about
10 µs of a 0.4-ms solve).

The verification (projection through the fitted camera, matching and the
camera refit) is in ``opnav.starid.camera_fit``.

Conventions are opnav's: camera frame uvw (u boresight, v left, w up), pixel x
right / y down with the origin at the image's upper-left corner, attitude
matrix A with v_camera = A @ v_icrf, angles in radians.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from opnav.starid.frame_kernels import pinhole_directions, trial_vectors, usable_centroids


SQRT2 = np.sqrt(2.0)
RATIO_UNIT = 1.0 / 65535.0
"""Value of one step of the database's fixed-point ratios (opnav.starid.database.RATIO_SCALE)."""


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy")
def _sorted_edges(angles, a, b, c, d, edges):
    """The six edge angles of quadruple (a, b, c, d), sorted, into ``edges``."""
    edges[0], edges[1], edges[2] = angles[a, b], angles[a, c], angles[a, d]
    edges[3], edges[4], edges[5] = angles[b, c], angles[b, d], angles[c, d]
    for i in range(1, 6):  # insertion sort of six numbers
        value = edges[i]
        j = i - 1
        while j >= 0 and edges[j] > value:
            edges[j + 1] = edges[j]
            j -= 1
        edges[j + 1] = value


@njit(cache=True, error_model="numpy")
def pattern_rotation(body, reference, out):
    """The rotation A minimizing Σ |bᵢ − A rᵢ|² (Wahba, equal weights) as the orthogonal polar factor of
    B = Σ bᵢ rᵢᵀ (Higham's scaled Newton iteration, N. J. Higham, "Computing the polar decomposition", SIAM J.
    Sci. Stat. Comput. 7, 1986), into ``out``; False when det B ≤ 0 (a mirrored correspondence: no rotation fits).

    Plain loops on 3×3 arrays: the same optimum as the SVD method (Markley 1988) whenever det B > 0, without
    numba's LAPACK bindings, which cost most of the compile time.
    """
    x = np.zeros((3, 3))
    for m in range(body.shape[0]):
        for i in range(3):
            for j in range(3):
                x[i, j] += body[m, i] * reference[m, j]
    inverse = np.empty((3, 3))
    for _ in range(40):
        det = (x[0, 0] * (x[1, 1] * x[2, 2] - x[1, 2] * x[2, 1]) - x[0, 1] * (x[1, 0] * x[2, 2] - x[1, 2] * x[2, 0])
               + x[0, 2] * (x[1, 0] * x[2, 1] - x[1, 1] * x[2, 0]))
        if not det > 0.0:
            return False
        # inverse transpose = cofactor matrix / det
        inverse[0, 0] = (x[1, 1] * x[2, 2] - x[1, 2] * x[2, 1]) / det
        inverse[0, 1] = (x[1, 2] * x[2, 0] - x[1, 0] * x[2, 2]) / det
        inverse[0, 2] = (x[1, 0] * x[2, 1] - x[1, 1] * x[2, 0]) / det
        inverse[1, 0] = (x[0, 2] * x[2, 1] - x[0, 1] * x[2, 2]) / det
        inverse[1, 1] = (x[0, 0] * x[2, 2] - x[0, 2] * x[2, 0]) / det
        inverse[1, 2] = (x[0, 1] * x[2, 0] - x[0, 0] * x[2, 1]) / det
        inverse[2, 0] = (x[0, 1] * x[1, 2] - x[0, 2] * x[1, 1]) / det
        inverse[2, 1] = (x[0, 2] * x[1, 0] - x[0, 0] * x[1, 2]) / det
        inverse[2, 2] = (x[0, 0] * x[1, 1] - x[0, 1] * x[1, 0]) / det
        norm_x = 0.0
        norm_inv = 0.0
        for i in range(3):
            for j in range(3):
                norm_x += x[i, j] ** 2
                norm_inv += inverse[i, j] ** 2
        gamma = np.sqrt(np.sqrt(norm_inv / norm_x))
        change = 0.0
        for i in range(3):
            for j in range(3):
                value = 0.5 * (gamma * x[i, j] + inverse[i, j] / gamma)
                change += (value - x[i, j]) ** 2
                x[i, j] = value
        if change < 1e-26:
            break
    for i in range(3):
        for j in range(3):
            out[i, j] = x[i, j]
    return True


@njit(cache=True, error_model="numpy")
def _edge_angles(vectors, angles, start, stop):
    """Angles (rad) between every pair of the first ``stop`` unit vectors of ``vectors`` (n, 3) not yet in
    ``angles`` (n, n), which holds those among the first ``start``."""
    for i in range(start, stop):
        angles[i, i] = 0.0
        for j in range(i):
            d2 = 0.0
            for k in range(3):
                d = vectors[j, k] - vectors[i, k]
                d2 += d * d
            angles[i, j] = angles[j, i] = 2.0 * np.arcsin(min(np.sqrt(d2) * 0.5, 1.0))


@njit(cache=True, error_model="numpy")
def _lookup(angles, sigma_rad, quads, q_start, q_end, span_rad, n_sigma, log_scale_lo, log_scale_hi, ratio_slack,
            key_start, key_occupied, rank_terms, db_log_edges, db_ratios, cdf_start, cdf_step, cdf, max_hits,
            hit_quad, hit_pattern, hit_sigma):
    """The hash lookup of quadruples ``quads[q_start:q_end]`` (:func:`search_levels`): the first ``max_hits`` hits
    into ``hit_quad`` (rows of ``quads``), ``hit_pattern`` and ``hit_sigma`` (the quadruple's edge σ). Returns
    (quadruples looked up, hits found, expected chance hits summed over the lookups)."""
    bins = rank_terms.shape[1]
    half_bin = 0.5 / bins
    n_total = max(db_log_edges.shape[0], 1)
    edges = np.empty(6)
    ratios = np.empty(5)
    tol = np.empty(5)
    lo = np.empty(5, np.int64)
    hi = np.empty(5, np.int64)
    chosen = np.empty(5, np.int64)
    keys = np.empty(32, np.int64)
    starts = np.empty(32, np.int64)
    ends = np.empty(32, np.int64)
    n_looked_up = np.int64(0)
    n_hits = np.int64(0)
    expected = 0.0
    for q in range(q_start, q_end):
        a, b, c, d = quads[q, 0], quads[q, 1], quads[q, 2], quads[q, 3]
        _sorted_edges(angles, a, b, c, d, edges)
        largest = edges[5]
        sigma_edge = SQRT2 * max(max(sigma_rad[a], sigma_rad[b]), max(sigma_rad[c], sigma_rad[d]))
        if not (largest <= span_rad and largest > 20.0 * sigma_edge):
            continue
        n_looked_up += 1
        box = 1.0
        for i in range(5):
            r = edges[i] / largest
            t = min(n_sigma * sigma_edge * np.sqrt(1.0 + r * r) / largest + ratio_slack * r + 1e-4, half_bin)
            ratios[i] = r
            tol[i] = t
            lo[i] = int(min(max((r - t) * bins, 0.0), bins - 1.0))
            hi[i] = int(min(max((r + t) * bins, 0.0), bins - 1.0))
            box *= 2.0 * t * bins / (hi[i] - lo[i] + 1)
        log_edge = np.log(largest)
        log_tol = n_sigma * sigma_edge / largest
        first_log, last_log = log_edge + log_scale_lo - log_tol, log_edge + log_scale_hi + log_tol
        # the keys of the bin box's corners first, then the table entries of those that have patterns: the loads do
        # not wait on each other (the key table is megabytes, read at random: each load is a cache miss)
        n_keys = 0
        for corner in range(32):
            key = np.int64(0)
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
            if valid:
                keys[n_keys] = key
                n_keys += 1
        for k in range(n_keys):
            key = keys[k]
            if key_occupied[key >> 3] & (1 << (key & 7)):
                starts[k] = key_start[key]
                ends[k] = key_start[key + 1]
            else:  # no pattern has this key (most): the key table is not read
                starts[k] = 0
                ends[k] = 0
        coarse = np.int64(0)
        for k in range(n_keys):
            first, last = np.int64(starts[k]), np.int64(ends[k])
            coarse += last - first
            for p in range(first, last):
                if db_log_edges[p] < first_log or db_log_edges[p] > last_log:
                    continue
                close = True
                for i in range(5):
                    if abs(db_ratios[p, i] * RATIO_UNIT - ratios[i]) > tol[i]:
                        close = False
                        break
                if not close:
                    continue
                if n_hits < max_hits:
                    hit_quad[n_hits] = q
                    hit_pattern[n_hits] = p
                    hit_sigma[n_hits] = sigma_edge
                n_hits += 1
        in_scale = _cdf_at(last_log, cdf_start, cdf_step, cdf) - _cdf_at(first_log, cdf_start, cdf_step, cdf)
        expected += (coarse + 1.0) * box * min(1.0, in_scale + 1.0 / n_total)
    return n_looked_up, n_hits, expected


@njit(cache=True, error_model="numpy")
def _confirm(angles, vectors, quads, n_taken, hit_quad, hit_pattern, hit_sigma, n_sigma, ratio_slack, db_log_edges,
             db_ratios, db_patterns, star_vectors, matrices, scales, hit_dets, hit_stars):
    """For each of the ``n_taken`` hits: the plate scale the pattern implies, the canonical star order and the
    4-star rotation, kept when all four stars fit it (:func:`search_levels`); into the output arrays, in hit
    order. Returns how many are kept."""
    rotation = np.empty((3, 3))
    n_ok = np.int64(0)
    body = np.empty((4, 3))
    reference = np.empty((4, 3))
    distance = np.empty(4)
    centre = np.empty(3)
    order = np.empty(4, np.int64)
    edges = np.empty(6)
    db_edges = np.empty(6)
    for h in range(n_taken):
        quad = quads[hit_quad[h]]
        p = hit_pattern[h]
        # the plate scale the pattern implies: least squares over the six sorted edges
        _sorted_edges(angles, quad[0], quad[1], quad[2], quad[3], edges)
        db_largest = np.exp(np.float64(db_log_edges[p]))
        for i in range(5):
            db_edges[i] = db_ratios[p, i] * RATIO_UNIT * db_largest
        db_edges[5] = db_largest
        num = 0.0
        den = 0.0
        for i in range(6):
            num += db_edges[i] * edges[i]
            den += edges[i] * edges[i]
        scale = num / den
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
        stars = db_patterns[p]
        for m in range(4):
            # the detection's direction at the implied plate scale (tangent-plane coordinates times ``scale``)
            e = quad[order[m]]
            bv, bw = scale * vectors[e, 1] / vectors[e, 0], scale * vectors[e, 2] / vectors[e, 0]
            norm = np.sqrt(1.0 + bv * bv + bw * bw)
            body[m, 0], body[m, 1], body[m, 2] = 1.0 / norm, bv / norm, bw / norm
            for k in range(3):
                reference[m, k] = star_vectors[stars[m], k]
        if not pattern_rotation(body, reference, rotation):
            continue  # a mirrored correspondence
        # the four stars must fit the rotation within their errors (a wrong correspondence does not)
        misfit = 0.0
        for m in range(4):
            d2 = 0.0
            for i in range(3):
                rotated = rotation[i, 0] * reference[m, 0] + rotation[i, 1] * reference[m, 1] + \
                    rotation[i, 2] * reference[m, 2]
                d2 += (body[m, i] - rotated) ** 2
            misfit = max(misfit, np.sqrt(d2))
        if misfit <= 2.0 * n_sigma * hit_sigma[h] * scale + ratio_slack * db_largest:
            for i in range(3):
                for j in range(3):
                    matrices[n_ok, i, j] = rotation[i, j]
            scales[n_ok] = scale
            for m in range(4):
                hit_dets[n_ok, m] = quad[order[m]]
                hit_stars[n_ok, m] = stars[m]
            n_ok += 1
    return n_ok


@njit(cache=True, error_model="numpy")
def search_levels(vectors_uvw, sigma_rad_uvw, rows, scale, model_sigma_rad, span_base_rad, n_sigma, log_scale_lo,
                  log_scale_hi, ratio_slack, quads, level_bounds, level, max_levels, expected_before, key_start,
                  key_occupied, rank_terms, db_log_edges, db_ratios, db_patterns, star_vectors, cdf_start, cdf_step,
                  cdf, max_hits):
    """Candidate attitudes and plate scales from the detection quadruples of the levels ``level`` … (at most
    ``max_levels`` of them), level after level until one gives candidates (module docstring).

    The detections ``rows`` of ``vectors_uvw`` (N, 3; camera frame, nominal camera) and ``sigma_rad_uvw`` (N,)
    are taken at the trial plate ``scale`` with the systematic ``model_sigma_rad`` in quadrature
    (opnav.starid.frame_kernels.trial_vectors: (n, 3) vectors and their 1-σ per-axis errors); quadruples are
    positions in ``rows``, each ascending; level i holds ``quads[level_bounds[i]:level_bounds[i + 1]]``; the
    largest pattern edge looked up is ``span_base_rad`` plus four times the largest σ; ``n_sigma`` the tolerance
    in propagated σ;
    a database pattern hits when ln(its largest edge / the quadruple's) lies in [``log_scale_lo``,
    ``log_scale_hi``] (the window of true plate scales relative to the trial one) within the edge tolerance and
    its ratios agree within the propagated tolerance plus ``ratio_slack`` (relative: the projection error of a
    trial scale off the true one); the database arrays (patterns sorted by key, ``key_start`` the first pattern
    of every key, ``key_occupied`` the bits of the keys that have patterns (opnav.starid.database.SearchTables),
    ``rank_terms`` (5, bins) the key terms, ratios in fixed point); the tabulated distribution of ln(largest edge)
    (``cdf`` on the grid cdf_start + i·cdf_step). At most ``max_hits`` hits are taken over the levels searched; a
    level starts only while fewer have been.

    Returns (matrices (H, 3, 3) of the hits of the last level searched whose four stars fit one rotation at the
    plate scale the pattern implies, in search order; their plate scales g = f / f_nominal (H,: ``scale`` over
    the factor, database edge / image edge, that takes the trial tangent-plane coordinates to the true ones);
    detections (H, 4: rows of ``vectors_uvw``), pattern stars (H, 4: rows of ``star_vectors``) and the stars'
    directions (H, 4, 3) of each, paired; quadruples looked up; hits found; hits taken; ``expected_before`` plus
    the expected chance hits of each level searched, level by level; the next level; True when the search stopped
    because ``max_hits`` hits were taken).
    """
    vectors, sigma_rad = trial_vectors(vectors_uvw, sigma_rad_uvw, rows, scale, model_sigma_rad)
    n = vectors.shape[0]
    top = 0.0
    for i in range(n):
        top = max(top, sigma_rad[i])
    span_rad = span_base_rad + 4.0 * top
    angles = np.empty((n, n))
    n_angles = 0  # the angles among the detections the levels searched so far use (most frames stop early)
    size = max(max_hits, 0)
    hit_quad = np.empty(size, np.int64)
    hit_pattern = np.empty(size, np.int64)
    hit_sigma = np.empty(size)
    matrices = np.empty((size, 3, 3))
    scales = np.empty(size)
    hit_dets = np.empty((size, 4), np.int64)
    hit_stars = np.empty((size, 4), np.int64)
    looked_up = np.int64(0)
    hits = np.int64(0)
    taken = np.int64(0)
    expected = expected_before
    n_ok = np.int64(0)
    capped = False
    stop = min(level + max_levels, level_bounds.shape[0] - 1)
    while level < stop:
        if taken >= max_hits:
            capped = True
            break
        used = n_angles
        for q in range(level_bounds[level], level_bounds[level + 1]):
            used = max(used, quads[q, 3] + 1)  # a quad's members ascend (itertools.combinations)
        if used > n_angles:
            _edge_angles(vectors, angles, n_angles, used)
            n_angles = used
        level_looked_up, level_hits, level_expected = _lookup(
            angles, sigma_rad, quads, level_bounds[level], level_bounds[level + 1], span_rad, n_sigma, log_scale_lo,
            log_scale_hi, ratio_slack, key_start, key_occupied, rank_terms, db_log_edges, db_ratios, cdf_start,
            cdf_step, cdf, max_hits - taken, hit_quad, hit_pattern, hit_sigma)
        level += 1
        level_taken = min(level_hits, max_hits - taken)
        looked_up += level_looked_up
        hits += level_hits
        taken += level_taken
        expected += level_expected
        n_ok = _confirm(angles, vectors, quads, level_taken, hit_quad, hit_pattern, hit_sigma, n_sigma, ratio_slack,
                        db_log_edges, db_ratios, db_patterns, star_vectors, matrices, scales, hit_dets, hit_stars)
        if n_ok:
            break
    plate_scales = np.empty(n_ok)
    detections = np.empty((n_ok, 4), np.int64)
    directions = np.empty((n_ok, 4, 3))
    for h in range(n_ok):
        plate_scales[h] = scale / scales[h]
        for m in range(4):
            detections[h, m] = rows[hit_dets[h, m]]
            for k in range(3):
                directions[h, m, k] = star_vectors[hit_stars[h, m], k]
    return (matrices[:n_ok].copy(), plate_scales, detections, hit_stars[:n_ok].copy(), directions, looked_up, hits,
            taken, expected, level, capped)


@njit(cache=True, error_model="numpy")
def centroid_inputs(x, y, sigma_px, brightness, excluded, extended, width_px, height_px, default_sigma_px,
                    sigma_floor_px, pixel_scale_rad, catalog_sigma_rad, catalog_variance_px2, pinhole, focal_x_px,
                    focal_y_px, center_x_px, center_y_px):
    """What the solver needs of a centroid list, in one crossing (opnav.starid.inputs.prepare_centroids).

    The usable centroids, brightest first, with their σ (opnav.starid.frame_kernels.usable_centroids: the
    arguments up to ``catalog_sigma_rad``); each one's per-axis variance against its star, σ_px² plus
    ``catalog_variance_px2`` (px²); its ``extended`` flag; with ``pinhole`` its camera-frame unit vector through the
    distortion-free camera of ``focal_*``/``center_*`` (px; opnav.starid.frame_kernels.pinhole_directions), else
    none ((0, 3): the caller removes the distortion). Returns (rows of the input, x, y, σ_px, σ_rad, number of
    non-finite centroids, variance, extended, vectors).
    """
    rows, out_x, out_y, total, sigma_rad, n_bad = usable_centroids(
        x, y, sigma_px, brightness, excluded, width_px, height_px, default_sigma_px, sigma_floor_px, pixel_scale_rad,
        catalog_sigma_rad)
    n = rows.shape[0]
    variance = np.empty(n)
    flagged = np.empty(n, np.bool_)
    for k in range(n):
        variance[k] = total[k] ** 2 + catalog_variance_px2
        flagged[k] = extended[rows[k]]
    if pinhole:
        vectors = pinhole_directions(out_x, out_y, focal_x_px, focal_y_px, center_x_px, center_y_px)
    else:
        vectors = np.empty((0, 3))
    return rows, out_x, out_y, total, sigma_rad, n_bad, variance, flagged, vectors
