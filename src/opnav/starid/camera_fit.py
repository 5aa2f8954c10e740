"""Compiled verification of a candidate: the catalog through a camera whose plate scale and distortion are fitted.

A candidate (attitude A₀ and plate scale from a 4-star pattern or a tracking
pair) is verified against the catalog with a camera model whose parameters are
refitted from the matched stars by least squares (Gauss–Newton with Gaussian
priors; covariance = inverse of the information matrix, priors included):

    θ = (δφ_u, δφ_v, δφ_w, ln g, a₁, a₂, δc_x, δc_y)

A = R(δφ) A₀ (a small rotation about the camera axes u, v, w); the focal lengths
are g·f_x0, g·f_y0 (the aspect of the nominal camera kept); k₁ = a₁/ρ_c²,
k₂ = a₂/ρ_c⁴ with ρ_c the nominal camera's corner radius in normalized
coordinates, so a₁ and a₂ are the radial displacements at the image corner as
fractions of its distance from the principal point (well scaled whatever the
field of view); the principal point is c₀ + δc (pixels); k₃, p₁, p₂ stay
nominal. Projection: pinhole + Brown–Conrady, the formulas of
opnav.camera.PinholeCamera.uvw_to_pixel (x right, y down; v left, w up).

The steps (:func:`verify_model`):

1. the catalog stars near the candidate boresight, carried to the epoch;
2. a fit to the anchor pairs alone (the pattern's four stars), which fixes
   rotation and plate scale while the distortion and principal point keep their
   priors: its covariance P₀ gives every predicted star position a σ that grows
   away from the pattern;
3. the match *before the refit*: a star pairs with an unused detection (among the
   brightest M) within n·√(σ_det² + σ_model² + σ_sys²) (one-to-one, smallest
   distance in units of that tolerance first);
4. refit on all pairs; the systematic error σ_sys (per axis, px: centroid bias,
   the model's residual error) is set so that χ² equals its degrees of freedom,
   and pairs beyond ``k_sigma`` σ are dropped; match again with the fitted model's
   tolerance; repeat until the pairs no longer change;
5. k₂ joins the fit when enough stars support it.

It returns the final pairs with a flag saying which were matched before the
refit, and Σ π r₀² over the stars in the image (r₀: the pre-refit tolerance),
from which opnav.starid.verify computes the chance-match probability.
"""

from __future__ import annotations

import numpy as np
from numba import njit

N_PARAMS = 8
P_SCALE, P_A1, P_A2, P_CX, P_CY = 3, 4, 5, 6, 7
"""Positions in θ (module docstring); 0–2 are the rotation."""
CAMERA_FIELDS = 12
"""Layout of the camera array: fx0, fy0, cx0, cy0, width, height, k1, k2, k3, p1, p2 (nominal), ρ_c²."""
RAYLEIGH_MEDIAN = 1.1774
"""Median of a Rayleigh variate in units of its per-axis σ: the robust scale of the outlier test."""
FIT_OK, FIT_TOO_FEW, FIT_SINGULAR = 0, -1, -2
"""Status codes of :func:`verify_model`."""


@njit(cache=True, error_model="numpy")
def _project(direction, matrix, theta, g, camera, jac, want_jacobian):
    """Pixel position of an ICRF unit vector; fills ``jac`` (2, N_PARAMS) when asked. ``g`` is exp(θ_ln g), which
    the caller takes once for all the stars it projects.

    Returns (x_px, y_px, ok): not ok behind the camera, beyond twice the corner radius, or where the radial
    model folds over (its radius no longer grows with the angle).
    """
    v0 = matrix[0, 0] * direction[0] + matrix[0, 1] * direction[1] + matrix[0, 2] * direction[2]
    if v0 <= 1e-6:
        return 0.0, 0.0, False
    v1 = matrix[1, 0] * direction[0] + matrix[1, 1] * direction[1] + matrix[1, 2] * direction[2]
    v2 = matrix[2, 0] * direction[0] + matrix[2, 1] * direction[1] + matrix[2, 2] * direction[2]
    xn, yn = -v1 / v0, -v2 / v0  # image x right, y down: v is left, w is up
    fx, fy = g * camera[0], g * camera[1]
    rc2 = camera[11]
    k1, k2, k3, p1, p2 = theta[P_A1] / rc2, theta[P_A2] / (rc2 * rc2), camera[8], camera[9], camera[10]
    r2 = xn * xn + yn * yn
    if r2 > 4.0 * rc2 * max(1.0, 1.0 / (g * g)):
        return 0.0, 0.0, False
    if 1.0 + r2 * (3.0 * k1 + r2 * (5.0 * k2 + 7.0 * k3 * r2)) <= 0.0:
        return 0.0, 0.0, False
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = xn * radial + 2.0 * p1 * xn * yn + p2 * (r2 + 2.0 * xn * xn)
    yd = yn * radial + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xn * yn
    x = camera[2] + theta[P_CX] + fx * xd
    y = camera[3] + theta[P_CY] + fy * yd
    if want_jacobian:
        dr = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
        a = radial + 2.0 * xn * xn * dr + 2.0 * p1 * yn + 6.0 * p2 * xn
        b = 2.0 * xn * yn * dr + 2.0 * p1 * xn + 2.0 * p2 * yn
        d = radial + 2.0 * yn * yn * dr + 6.0 * p1 * yn + 2.0 * p2 * xn
        inv_u, inv_u2 = 1.0 / v0, 1.0 / (v0 * v0)
        # d(camera vector)/dδφ_k is δφ × v: columns (0, −v2, v1), (v2, 0, −v0), (−v1, v0, 0)
        for k in range(3):
            if k == 0:
                c0, c1, c2 = 0.0, -v2, v1
            elif k == 1:
                c0, c1, c2 = v2, 0.0, -v0
            else:
                c0, c1, c2 = -v1, v0, 0.0
            dxn = v1 * inv_u2 * c0 - c1 * inv_u
            dyn = v2 * inv_u2 * c0 - c2 * inv_u
            jac[0, k] = fx * (a * dxn + b * dyn)
            jac[1, k] = fy * (b * dxn + d * dyn)
        jac[0, P_SCALE], jac[1, P_SCALE] = fx * xd, fy * yd
        jac[0, P_A1], jac[1, P_A1] = fx * xn * r2 / rc2, fy * yn * r2 / rc2
        jac[0, P_A2], jac[1, P_A2] = fx * xn * r2 * r2 / (rc2 * rc2), fy * yn * r2 * r2 / (rc2 * rc2)
        jac[0, P_CX], jac[1, P_CX] = 1.0, 0.0
        jac[0, P_CY], jac[1, P_CY] = 0.0, 1.0
    return x, y, True


@njit(cache=True, error_model="numpy")
def _rotate(matrix, phi, out):
    """R(φ) @ matrix into ``out``, R the rotation by the vector φ (Rodrigues): R v ≈ v + φ × v."""
    angle = np.sqrt(phi[0] ** 2 + phi[1] ** 2 + phi[2] ** 2)
    if angle < 1e-12:
        s, c = 1.0, 0.5
    else:
        s, c = np.sin(angle) / angle, (1.0 - np.cos(angle)) / angle ** 2
    k = np.zeros((3, 3))
    k[0, 1], k[0, 2], k[1, 0], k[1, 2], k[2, 0], k[2, 1] = -phi[2], phi[1], phi[2], -phi[0], -phi[1], phi[0]
    rotation = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            kk = 0.0
            for m in range(3):
                kk += k[i, m] * k[m, j]
            rotation[i, j] = (1.0 if i == j else 0.0) + s * k[i, j] + c * kk
    for i in range(3):
        for j in range(3):
            value = 0.0
            for m in range(3):
                value += rotation[i, m] * matrix[m, j]
            out[i, j] = value


@njit(cache=True, error_model="numpy")
def _cholesky_inverse(normal, m, inverse):
    """Inverse of the symmetric positive-definite ``normal[:m, :m]`` into ``inverse``, by Cholesky after scaling
    to unit diagonal; False when it is singular (a pivot below 1e-10 of the scaled matrix)."""
    scale = np.empty(m)
    for a in range(m):
        if not normal[a, a] > 0.0:
            return False
        scale[a] = 1.0 / np.sqrt(normal[a, a])
    lower = np.zeros((m, m))
    for a in range(m):
        for b in range(a + 1):
            value = normal[a, b] * scale[a] * scale[b]
            for k in range(b):
                value -= lower[a, k] * lower[b, k]
            if a == b:
                if not value > 1e-10:
                    return False
                lower[a, a] = np.sqrt(value)
            else:
                lower[a, b] = value / lower[b, b]
    # inverse of L, then (L Lᵀ)⁻¹ = L⁻ᵀ L⁻¹, unscaled
    inv_lower = np.zeros((m, m))
    for a in range(m):
        inv_lower[a, a] = 1.0 / lower[a, a]
        for b in range(a):
            value = 0.0
            for k in range(b, a):
                value -= lower[a, k] * inv_lower[k, b]
            inv_lower[a, b] = value / lower[a, a]
    for a in range(m):
        for b in range(m):
            value = 0.0
            for k in range(max(a, b), m):
                value += inv_lower[k, a] * inv_lower[k, b]
            inverse[a, b] = value * scale[a] * scale[b]
    return True


@njit(cache=True, error_model="numpy")
def _heap_order(values, n, order):
    """Positions 0..n−1 sorted by ``values`` (ties by position), heap sort into ``order``."""
    for i in range(n):
        order[i] = i
    for start in range((n - 2) // 2, -1, -1):
        _sift(values, order, start, n)
    for end in range(n - 1, 0, -1):
        order[0], order[end] = order[end], order[0]
        _sift(values, order, np.int64(0), end)


@njit(cache=True, error_model="numpy")
def _sift(values, order, root, end):
    while True:
        child = 2 * root + 1
        if child >= end:
            return
        a, b = order[child], order[child + 1] if child + 1 < end else -1
        if b >= 0 and (values[b] > values[a] or (values[b] == values[a] and b > a)):
            child += 1
        r, c = order[root], order[child]
        if values[c] > values[r] or (values[c] == values[r] and c > r):
            order[root], order[child] = c, r
            root = child
        else:
            return


@njit(cache=True, error_model="numpy")
def _fit(directions, star_pos, det_pos, n, matrix, theta, camera, det_x, det_y, variance, prior_mean,
         prior_inverse, free, max_iterations, out_matrix, out_theta, covariance, residuals):
    """Gauss–Newton fit of θ to the first ``n`` pairs (directions[star_pos], detections det_pos), per-pair
    variance ``variance`` (px² per axis), Gaussian priors (``prior_inverse`` = 1/σ², 0 for none) on the ``free``
    parameters; the others stay. Writes the fitted attitude, θ, the covariance (N, N; zero for fixed ones) and
    the residuals (n, 2) px at the solution; False when a star leaves the model's domain or the normal
    matrix is singular."""
    jac = np.zeros((2, N_PARAMS))
    index = np.empty(N_PARAMS, np.int64)
    m = np.int64(0)
    for k in range(N_PARAMS):
        if free[k]:
            index[m] = k
            m += 1
    for k in range(N_PARAMS):
        out_theta[k] = theta[k]
    for i in range(3):
        for j in range(3):
            out_matrix[i, j] = matrix[i, j]
    current = np.empty((3, 3))
    normal = np.zeros((N_PARAMS, N_PARAMS))
    inverse = np.zeros((N_PARAMS, N_PARAMS))
    gradient = np.zeros(N_PARAMS)
    phi = np.zeros(3)
    last = False
    for iteration in range(max_iterations + 1):
        for a in range(m):
            gradient[a] = 0.0
            for b in range(m):
                normal[a, b] = 0.0
        g = np.exp(out_theta[P_SCALE])
        for p in range(n):
            x, y, inside = _project(directions[star_pos[p]], out_matrix, out_theta, g, camera, jac, True)
            if not inside:
                return False
            rx, ry = det_x[det_pos[p]] - x, det_y[det_pos[p]] - y
            residuals[p, 0], residuals[p, 1] = rx, ry
            w = 1.0 / variance[p]
            for a in range(m):
                ja0, ja1 = jac[0, index[a]], jac[1, index[a]]
                gradient[a] += w * (ja0 * rx + ja1 * ry)
                for b in range(a, m):
                    normal[a, b] += w * (ja0 * jac[0, index[b]] + ja1 * jac[1, index[b]])
        for a in range(m):
            normal[a, a] += prior_inverse[index[a]]
            gradient[a] += prior_inverse[index[a]] * (prior_mean[index[a]] - out_theta[index[a]])
            for b in range(a):
                normal[a, b] = normal[b, a]
        if not _cholesky_inverse(normal, m, inverse):
            return False
        if last or iteration == max_iterations:
            for a in range(N_PARAMS):
                for b in range(N_PARAMS):
                    covariance[a, b] = 0.0
            for a in range(m):
                for b in range(m):
                    covariance[index[a], index[b]] = inverse[a, b]
            return True
        big = 0.0
        phi[0], phi[1], phi[2] = 0.0, 0.0, 0.0
        for a in range(m):
            step = 0.0
            for b in range(m):
                step += inverse[a, b] * gradient[b]
            k = index[a]
            if k < 3:
                phi[k] = step
            else:
                out_theta[k] += step
            big = max(big, abs(step) / np.sqrt(inverse[a, a]))
        _rotate(out_matrix, phi, current)
        for i in range(3):
            for j in range(3):
                out_matrix[i, j] = current[i, j]
        last = big < 1e-3  # converged: one more pass gives the residuals and covariance at the solution
    return False


@njit(cache=True, error_model="numpy")
def _project_all(directions, matrix, theta, camera, covariance, x, y, model_variance, inside, n_stars):
    """Positions of the first ``n_stars`` stars, whether each falls in the image, and the per-axis variance of
    each predicted position (J P Jᵀ / 2); returns how many fall in the image."""
    jac = np.zeros((2, N_PARAMS))
    width, height = camera[4], camera[5]
    n_inside = np.int64(0)
    g = np.exp(theta[P_SCALE])
    for s in range(n_stars):
        px, py, ok = _project(directions[s], matrix, theta, g, camera, jac, True)
        inside[s] = ok and px >= 0.0 and px <= width and py >= 0.0 and py <= height
        if not inside[s]:
            continue
        n_inside += 1
        x[s], y[s] = px, py
        total = 0.0
        for r in range(2):
            for a in range(N_PARAMS):
                if jac[r, a] == 0.0:
                    continue
                for b in range(N_PARAMS):
                    total += jac[r, a] * covariance[a, b] * jac[r, b]
        model_variance[s] = 0.5 * total
    return n_inside


@njit(cache=True, error_model="numpy")
def _match(x, y, model_variance, inside, det_x, det_y, det_variance, n_det, system_variance, n_sigma, star_out,
           det_out):
    """One-to-one pairs within n_sigma·√(σ_det² + σ_model² + σ_sys²), smallest normalized distance first;
    returns their number."""
    k2 = n_sigma * n_sigma
    # one pass into room for every (star in the image, detection) pair: growing the arrays inside the loop
    # instead made numba's loop about six times slower
    capacity = np.int64(0)
    for s in range(x.shape[0]):
        if inside[s]:
            capacity += n_det
    pair_star = np.empty(capacity, np.int64)
    pair_det = np.empty(capacity, np.int64)
    pair_score = np.empty(capacity)
    count = np.int64(0)
    for s in range(x.shape[0]):
        if inside[s]:
            base = model_variance[s] + system_variance
            for d in range(n_det):
                dx, dy = x[s] - det_x[d], y[s] - det_y[d]
                limit = k2 * (base + det_variance[d])
                if dx * dx + dy * dy <= limit:
                    pair_star[count], pair_det[count], pair_score[count] = s, d, (dx * dx + dy * dy) / limit
                    count += 1
    order = np.empty(count, np.int64)
    _heap_order(pair_score, count, order)
    star_used = np.zeros(x.shape[0], np.bool_)
    det_used = np.zeros(n_det, np.bool_)
    n = np.int64(0)
    for i in range(count):
        k = order[i]
        s, d = pair_star[k], pair_det[k]
        if star_used[s] or det_used[d]:
            continue
        star_used[s] = True
        det_used[d] = True
        star_out[n], det_out[n] = s, d
        n += 1
    return n


@njit(cache=True, error_model="numpy")
def _system_variance(residuals, variance_det, n, dof_params, fallback):
    """σ_sys² ≥ 0 making Σ |r|²/(σ_det² + σ_sys²) equal 2n − dof_params (bisection); ``fallback`` when the
    degrees of freedom are too few (< 3)."""
    dof = 2.0 * n - dof_params
    if dof < 3.0:
        return fallback
    r2 = np.empty(n)
    top = 0.0
    for p in range(n):
        r2[p] = residuals[p, 0] ** 2 + residuals[p, 1] ** 2
        top = max(top, r2[p])
    chi2 = 0.0
    for p in range(n):
        chi2 += r2[p] / variance_det[p]
    if chi2 <= dof:
        return 0.0
    lo, hi = 0.0, top
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        chi2 = 0.0
        for p in range(n):
            chi2 += r2[p] / (variance_det[p] + mid)
        if chi2 > dof:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@njit(cache=True, error_model="numpy")
def _epoch_directions(candidates, motion_table, epoch_jyear, cos_radius, boresight, kept, directions):
    """ICRF unit vectors at the epoch of the catalog positions ``candidates`` (StarCatalog.motion_table rows)
    within acos(cos_radius) of ``boresight``, into ``kept`` (catalog positions) and ``directions``; returns
    their number."""
    m = np.int64(0)
    for c in range(candidates.shape[0]):
        row = motion_table[candidates[c]]
        dt = epoch_jyear - row[6]
        vx, vy, vz = row[0] + dt * row[3], row[1] + dt * row[4], row[2] + dt * row[5]
        norm = np.sqrt(vx * vx + vy * vy + vz * vz)
        vx, vy, vz = vx / norm, vy / norm, vz / norm
        if vx * boresight[0] + vy * boresight[1] + vz * boresight[2] >= cos_radius:
            directions[m, 0], directions[m, 1], directions[m, 2] = vx, vy, vz
            kept[m] = candidates[c]
            m += 1
    return m


@njit(cache=True, error_model="numpy")
def _median(values, n):
    """Median of the first ``n`` values."""
    order = np.empty(n, np.int64)
    _heap_order(values, n, order)
    if n % 2:
        return values[order[n // 2]]
    return 0.5 * (values[order[n // 2 - 1]] + values[order[n // 2]])


@njit(cache=True, error_model="numpy")
def _residual_angles(directions, star_pos, residuals, n, matrix, theta, camera, out):
    """Angle (rad) between each pair's detection and star directions: the pixel residual through the inverse of
    the projection's Jacobian for two rotations about axes perpendicular to the star (first order: residuals
    are a pixel or less)."""
    jac = np.zeros((2, N_PARAMS))
    g = np.exp(theta[P_SCALE])
    for p in range(n):
        s = directions[star_pos[p]]
        _project(s, matrix, theta, g, camera, jac, True)
        c0 = matrix[0, 0] * s[0] + matrix[0, 1] * s[1] + matrix[0, 2] * s[2]
        c1 = matrix[1, 0] * s[0] + matrix[1, 1] * s[1] + matrix[1, 2] * s[2]
        c2 = matrix[2, 0] * s[0] + matrix[2, 1] * s[1] + matrix[2, 2] * s[2]
        # a1 = c × (0, 0, 1) normalized, a2 = c × a1: both perpendicular to the star's direction c
        a10, a11, a12 = c1, -c0, 0.0
        norm = np.sqrt(a10 * a10 + a11 * a11)
        a10, a11 = a10 / norm, a11 / norm
        a20, a21, a22 = c1 * a12 - c2 * a11, c2 * a10 - c0 * a12, c0 * a11 - c1 * a10
        m00 = jac[0, 0] * a10 + jac[0, 1] * a11 + jac[0, 2] * a12
        m10 = jac[1, 0] * a10 + jac[1, 1] * a11 + jac[1, 2] * a12
        m01 = jac[0, 0] * a20 + jac[0, 1] * a21 + jac[0, 2] * a22
        m11 = jac[1, 0] * a20 + jac[1, 1] * a21 + jac[1, 2] * a22
        det = m00 * m11 - m01 * m10
        d1 = (m11 * residuals[p, 0] - m01 * residuals[p, 1]) / det
        d2 = (m00 * residuals[p, 1] - m10 * residuals[p, 0]) / det
        out[p] = np.sqrt(d1 * d1 + d2 * d2)


@njit(cache=True, error_model="numpy")
def _refit(directions, star_pos, det_pos, n, matrix, theta, camera, det_x, det_y, det_variance, prior_mean,
           prior_inverse, free, n_free, system_variance, k_sigma, min_stars, out_matrix, out_theta, covariance,
           residuals, variance, size):
    """Step 4's fit: fit, set σ_sys, drop the pairs beyond ``k_sigma`` (robust scale) and fit once more.
    Returns (ok, pairs kept (star_pos/det_pos compacted), σ_sys²)."""
    for rejection in range(2):
        for p in range(n):
            variance[p] = det_variance[det_pos[p]] + system_variance
        if not _fit(directions, star_pos, det_pos, n, matrix, theta, camera, det_x, det_y, variance, prior_mean,
                    prior_inverse, free, np.int64(8), out_matrix, out_theta, covariance, residuals):
            return False, n, system_variance
        for p in range(n):
            variance[p] = det_variance[det_pos[p]]
        system_variance = _system_variance(residuals, variance, n, n_free, system_variance)
        if k_sigma <= 0.0 or rejection == 1:
            break
        # robust scale: a gross outlier inflates every residual of the fit
        for p in range(n):
            size[p] = np.sqrt(residuals[p, 0] ** 2 + residuals[p, 1] ** 2)
        robust = _median(size, n) / RAYLEIGH_MEDIAN
        keep = np.int64(0)
        for p in range(n):
            if size[p] <= k_sigma * max(np.sqrt(det_variance[det_pos[p]] + system_variance), robust):
                star_pos[keep], det_pos[keep] = star_pos[p], det_pos[p]
                keep += 1
        if keep == n or keep < min_stars:
            break
        n = keep
    return True, n, system_variance


@njit(cache=True, error_model="numpy")
def verify_model(candidates, motion_table, epoch_jyear, cos_radius, matrix, theta, camera, det_x, det_y,
                 det_variance, anchor_det, anchor_directions, prior_mean, prior_sigma, n_sigma, model_variance0,
                 k_sigma, min_stars, max_iterations, det_per_star, min_dets, k2_sigma, min_stars_k2, blended,
                 out_matrix, out_theta, covariance, pair_kept, pair_det, pair_directions, before, residuals,
                 residual_rad):
    """Match a candidate to the catalog with a refitted camera (module docstring).

    ``candidates``/``motion_table``/``epoch_jyear``/``cos_radius``: catalog stars that may lie in the field
    (:func:`_epoch_directions`); ``matrix`` (A₀) and ``theta`` (θ₀, rotation entries 0) the candidate;
    ``camera`` the nominal camera (CAMERA_FIELDS); detections brightest first with their per-axis variance,
    px²; the anchor pairs (detection positions, ICRF directions); ``prior_mean``/``prior_sigma`` (N_PARAMS,) of
    θ: σ = inf no prior, 0 fixed (the rotation is always free); ``model_variance0`` the systematic variance
    (px²) assumed before any fit; ``k_sigma`` the outlier threshold (≤ 0: none); at least ``min_stars`` pairs;
    the brightest max(min_dets, det_per_star × stars in the image) detections take part; at most
    ``max_iterations`` refit–rematch rounds; k₂ is freed with prior σ ``k2_sigma`` once ``min_stars_k2`` pairs
    hold; ``blended`` (catalog size, or empty: none) flags stars with a catalog neighbour close enough to pull
    their centroid (opnav.starid.resources.blended_stars): they match and count like the others, but once the pairs
    settle they leave the fit (a last refit without them, when at least ``min_stars`` others remain) and the
    pairs returned.

    Outputs (arrays the caller allocates; per-pair ones with len(candidates) rows, the first n used): the
    fitted A and θ, the covariance (N, N) of θ, each final pair's catalog position, detection position, ICRF
    direction, whether it was matched before the refit, residual (x, y) px and residual angle, rad. Returns (status, n,
    σ_sys² px², stars in the image, Σ π r₀² over them px², detections used, blended stars left out of the pairs
    that were matched before the refit); status FIT_OK, FIT_TOO_FEW or FIT_SINGULAR.
    """
    n_candidates = candidates.shape[0]
    kept = np.empty(n_candidates, np.int64)
    directions = np.empty((n_candidates, 3))
    n_stars = _epoch_directions(candidates, motion_table, epoch_jyear, cos_radius, matrix[0], kept, directions)
    free = np.zeros(N_PARAMS, np.bool_)
    prior_inverse = np.zeros(N_PARAMS)
    for k in range(N_PARAMS):
        sigma = prior_sigma[k]
        free[k] = k < 3 or sigma > 0.0
        if k >= 3 and sigma > 0.0 and np.isfinite(sigma):
            prior_inverse[k] = 1.0 / (sigma * sigma)
    free_k2 = free[P_A2]
    free[P_A2] = False
    n_free = np.int64(0)  # parameters without a prior: the degrees of freedom they take
    for k in range(N_PARAMS):
        if free[k] and (k < 3 or prior_inverse[k] == 0.0):
            n_free += 1
    # 2. the anchors alone
    n_anchor = anchor_det.shape[0]
    anchor_star = np.empty(n_anchor, np.int64)
    anchor_variance = np.empty(n_anchor)
    for p in range(n_anchor):
        anchor_star[p] = p
        anchor_variance[p] = det_variance[anchor_det[p]] + model_variance0
    anchor_free = free.copy()
    if n_anchor < 3:  # a tracking pair fixes the rotation only
        anchor_free[P_SCALE] = anchor_free[P_SCALE] and prior_inverse[P_SCALE] > 0.0
    if not _fit(anchor_directions, anchor_star, anchor_det, n_anchor, matrix, theta, camera, det_x, det_y,
                anchor_variance, prior_mean, prior_inverse, anchor_free, np.int64(4), out_matrix, out_theta, covariance,
                residuals):
        return FIT_SINGULAR, 0, 0.0, 0, 0.0, 0, 0
    # 3. the match before the refit
    x, y = np.zeros(n_stars), np.zeros(n_stars)
    model_variance = np.zeros(n_stars)
    inside = np.zeros(n_stars, np.bool_)
    n_inside = _project_all(directions, out_matrix, out_theta, camera, covariance, x, y, model_variance, inside,
                            n_stars)
    n_det = max(min_dets, int(np.ceil(det_per_star * n_inside)))
    for p in range(n_anchor):
        n_det = max(n_det, anchor_det[p] + 1)
    n_det = min(n_det, det_x.shape[0])
    typical = _median(det_variance, n_det)
    area_before = 0.0
    for s in range(n_stars):
        if inside[s]:
            area_before += np.pi * n_sigma * n_sigma * (typical + model_variance0 + model_variance[s])
    star_pos = np.empty(max(n_stars, 1), np.int64)
    det_pos = np.empty(max(n_stars, 1), np.int64)
    n = _match(x, y, model_variance, inside, det_x, det_y, det_variance, n_det, model_variance0, n_sigma, star_pos,
               det_pos)
    if n < min_stars:
        return FIT_TOO_FEW, 0, 0.0, n_inside, area_before, n_det, 0
    before_key = np.full(n_stars, -1, np.int64)  # detection each star took before the refit
    previous = np.full(n_stars, -1, np.int64)
    current = np.full(n_stars, -1, np.int64)
    for p in range(n):
        before_key[star_pos[p]] = det_pos[p]
        previous[star_pos[p]] = det_pos[p]
    # 4. refit and rematch until the pairs settle
    system_variance = model_variance0
    variance = np.empty(max(n_stars, 1))
    size = np.empty(max(n_stars, 1))
    work_matrix = np.empty((3, 3))
    work_theta = np.empty(N_PARAMS)
    for iteration in range(max_iterations):
        if free_k2 and n >= min_stars_k2 and not free[P_A2]:
            free[P_A2] = True
            prior_inverse[P_A2] = 1.0 / (k2_sigma * k2_sigma)
        ok, n, system_variance = _refit(directions, star_pos, det_pos, n, out_matrix, out_theta, camera, det_x,
                                        det_y, det_variance, prior_mean, prior_inverse, free, n_free, system_variance,
                                        k_sigma, min_stars, work_matrix, work_theta, covariance, residuals, variance,
                                        size)
        if not ok:
            return FIT_SINGULAR, 0, 0.0, n_inside, area_before, n_det, 0
        for i in range(3):
            for j in range(3):
                out_matrix[i, j] = work_matrix[i, j]
        for k in range(N_PARAMS):
            out_theta[k] = work_theta[k]
        n_inside = _project_all(directions, out_matrix, out_theta, camera, covariance, x, y, model_variance, inside,
                                n_stars)
        n = _match(x, y, model_variance, inside, det_x, det_y, det_variance, n_det, system_variance, n_sigma,
                   star_pos, det_pos)
        if n < min_stars:
            return FIT_TOO_FEW, 0, 0.0, n_inside, area_before, n_det, 0
        for s in range(n_stars):
            current[s] = -1
        for p in range(n):
            current[star_pos[p]] = det_pos[p]
        settled = True
        for s in range(n_stars):
            if current[s] != previous[s]:
                settled = False
            previous[s] = current[s]
        if settled:
            break
    # blended stars leave the fit: one more refit (σ_sys and the outlier round) on the others; those matched
    # before the refit still count for the chance probability (n_blended_before)
    n_blended_before = np.int64(0)
    if blended.shape[0] > 0:
        keep = np.int64(0)
        for p in range(n):
            if not blended[kept[star_pos[p]]]:
                keep += 1
        if min_stars <= keep < n:
            all_star, all_det = star_pos[:n].copy(), det_pos[:n].copy()
            keep = 0
            for p in range(n):
                if not blended[kept[star_pos[p]]]:
                    star_pos[keep], det_pos[keep] = star_pos[p], det_pos[p]
                    keep += 1
                elif before_key[star_pos[p]] == det_pos[p]:
                    n_blended_before += 1
            ok, m, sys_without = _refit(directions, star_pos, det_pos, keep, out_matrix, out_theta, camera, det_x,
                                        det_y, det_variance, prior_mean, prior_inverse, free, n_free, system_variance,
                                        k_sigma, min_stars, work_matrix, work_theta, covariance, residuals, variance,
                                        size)
            if ok:
                n, system_variance = m, sys_without
                for i in range(3):
                    for j in range(3):
                        out_matrix[i, j] = work_matrix[i, j]
                for k in range(N_PARAMS):
                    out_theta[k] = work_theta[k]
            else:  # the others alone do not hold the fit: keep every pair
                n_blended_before = 0
                for p in range(n):
                    star_pos[p], det_pos[p] = all_star[p], all_det[p]
    # the final fit on the final pairs (no rejection: they all lie within the tolerance)
    for p in range(n):
        variance[p] = det_variance[det_pos[p]] + system_variance
    if not _fit(directions, star_pos, det_pos, n, out_matrix, out_theta, camera, det_x, det_y, variance, prior_mean,
                prior_inverse, free, np.int64(8), work_matrix, work_theta, covariance, residuals):
        return FIT_SINGULAR, 0, 0.0, n_inside, area_before, n_det, 0
    for i in range(3):
        for j in range(3):
            out_matrix[i, j] = work_matrix[i, j]
    for k in range(N_PARAMS):
        out_theta[k] = work_theta[k]
    _residual_angles(directions, star_pos, residuals, n, out_matrix, out_theta, camera, residual_rad)
    for p in range(n):
        s = star_pos[p]
        pair_kept[p], pair_det[p] = kept[s], det_pos[p]
        pair_directions[p, 0], pair_directions[p, 1], pair_directions[p, 2] = (directions[s, 0], directions[s, 1],
                                                                              directions[s, 2])
        before[p] = before_key[s] == det_pos[p]
    return FIT_OK, n, system_variance, n_inside, area_before, n_det, n_blended_before
