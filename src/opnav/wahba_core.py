"""Compiled core of the attitude fit (numba): Wahba's problem by SVD or q-method, covariance, outlier round.

:mod:`opnav.attitude` validates inputs and calls :func:`solve_wahba` and
:func:`fit_core`; star identification (opnav.starid.kernels) calls them inside
its compiled verification. Compiled because numpy's linear algebra on 3×3
matrices costs tens of µs of call overhead per call, which a lost-in-space
solve pays several times (see opnav.starid.kernels). Cached on disk on first
use; ``NUMBA_DISABLE_JIT=1`` runs it as Python.

References: F. L. Markley, "Attitude determination using vector observations
and the singular value decomposition", J. Astronaut. Sci. 36(3), 1988 (SVD);
Markley & Crassidis, *Fundamentals of Spacecraft Attitude Determination and
Control*, Springer 2014, §5.3.1 (Davenport's q-method) and §5.5 (the
covariance is the inverse of the Fisher information Σ wᵢ (I − bᵢbᵢᵀ), about
the camera axes).
"""

from __future__ import annotations

import numpy as np
from numba import njit

WAHBA_OK, WAHBA_NOT_FINITE, WAHBA_BAD_SIGMA, WAHBA_COLLINEAR = 0, 1, 2, 3
"""Status codes of :func:`solve_wahba` and :func:`fit_core`."""
METHOD_SVD, METHOD_QMETHOD = 0, 1
"""Solver codes."""
COLLINEAR_CONDITION = 1e12
"""The directions are taken as collinear when the information matrix's condition exceeds this."""
RAYLEIGH_MEDIAN = 1.1774
"""Median of a Rayleigh variate in units of its per-axis σ: the robust scale of the outlier test."""


@njit(cache=True)
def svd_rotation(profile: np.ndarray) -> np.ndarray:
    """Proper rotation U·diag(1, 1, det U·det Vᵀ)·Vᵀ that maximizes tr(Aᵀ B), B = Σ wᵢ bᵢ rᵢᵀ;
    Markley 1988."""
    u, _, vt = np.linalg.svd(profile)
    if np.linalg.det(u) * np.linalg.det(vt) < 0.0:
        u[:, 2] = -u[:, 2]
    return u @ vt


@njit(cache=True)
def qmethod_rotation(profile: np.ndarray) -> np.ndarray:
    """Davenport's q-method: the eigenvector of K with the largest eigenvalue, as a matrix (Shuster's
    scalar-last formula A(q) = (q₄² − |q|²)I + 2qqᵀ − 2q₄[q×])."""
    trace = profile[0, 0] + profile[1, 1] + profile[2, 2]
    k = np.zeros((4, 4))
    for i in range(3):
        for j in range(3):
            k[i, j] = profile[i, j] + profile[j, i]
        k[i, i] -= trace
    z0 = profile[1, 2] - profile[2, 1]
    z1 = profile[2, 0] - profile[0, 2]
    z2 = profile[0, 1] - profile[1, 0]
    k[0, 3] = k[3, 0] = z0
    k[1, 3] = k[3, 1] = z1
    k[2, 3] = k[3, 2] = z2
    k[3, 3] = trace
    _, vectors = np.linalg.eigh(k)
    q0, q1, q2, q4 = vectors[0, 3], vectors[1, 3], vectors[2, 3], vectors[3, 3]
    q = np.array([q0, q1, q2])
    cross = np.array([[0.0, -q2, q1], [q2, 0.0, -q0], [-q1, q0, 0.0]])
    return (q4 * q4 - (q0 * q0 + q1 * q1 + q2 * q2)) * np.eye(3) + 2.0 * np.outer(q, q) - 2.0 * q4 * cross


@njit(cache=True)
def unit_rows(vectors: np.ndarray):
    """Each row of ``vectors`` (N, 3) divided by its length; (rows, False) if a row is zero, NaN or infinite."""
    out = np.empty((vectors.shape[0], 3))
    for k in range(vectors.shape[0]):
        norm = np.sqrt(vectors[k, 0] ** 2 + vectors[k, 1] ** 2 + vectors[k, 2] ** 2)
        if not (np.isfinite(norm) and norm > 0.0):
            return out, False
        for i in range(3):
            out[k, i] = vectors[k, i] / norm
    return out, True


@njit(cache=True)
def weighted_profile(body: np.ndarray, reference: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Wahba's attitude profile matrix B = Σ wₖ bₖ rₖᵀ of paired unit vectors (N, 3) (Markley 1988)."""
    profile = np.zeros((3, 3))
    for k in range(body.shape[0]):
        for i in range(3):
            for j in range(3):
                profile[i, j] += weights[k] * body[k, i] * reference[k, j]
    return profile


@njit(cache=True)
def residual_angles(body: np.ndarray, reference: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Angle between each ``body[k]`` and ``rotation @ reference[k]`` (unit vectors),
    radians: 2·asin(|b − A r|/2)."""
    out = np.empty(body.shape[0])
    for k in range(body.shape[0]):
        d2 = 0.0
        for i in range(3):
            rotated = rotation[i, 0] * reference[k, 0] + rotation[i, 1] * reference[k, 1] + \
                rotation[i, 2] * reference[k, 2]
            d2 += (body[k, i] - rotated) ** 2
        out[k] = 2.0 * np.arcsin(min(np.sqrt(d2) * 0.5, 1.0))
    return out


@njit(cache=True)
def solve_wahba(body: np.ndarray, reference: np.ndarray, sigmas: np.ndarray, method: int):
    """Weighted Wahba solve: attitude, covariance, residuals and χ².

    ``body`` (N, 3) camera-frame and ``reference`` (N, 3) ICRF directions (normalized here), ``sigmas``
    (N,) 1-σ per-axis angular errors, radians (weights 1/σ²); ``method`` METHOD_SVD or METHOD_QMETHOD.
    Returns (status: WAHBA_OK, or WAHBA_NOT_FINITE / WAHBA_BAD_SIGMA / WAHBA_COLLINEAR with the rest
    undefined; A (3×3, v_camera = A @ v_icrf); covariance of the rotation error about the camera axes,
    rad²; residual angle of each pair, radians; χ² = Σ (residualᵢ/σᵢ)²).
    """
    n = body.shape[0]
    b, body_ok = unit_rows(body)
    r, reference_ok = unit_rows(reference)
    if not (body_ok and reference_ok):
        return WAHBA_NOT_FINITE, np.eye(3), np.zeros((3, 3)), np.zeros(n), 0.0
    weights = np.empty(n)
    for k in range(n):
        if not sigmas[k] > 0.0:  # also catches NaN
            return WAHBA_BAD_SIGMA, np.eye(3), np.zeros((3, 3)), np.zeros(n), 0.0
        weights[k] = 1.0 / sigmas[k] ** 2
    profile = weighted_profile(b, r, weights)
    information = np.zeros((3, 3))
    for k in range(n):
        for i in range(3):
            information[i, i] += weights[k]
            for j in range(3):
                information[i, j] -= weights[k] * b[k, i] * b[k, j]
    eigenvalues, eigenvectors = np.linalg.eigh(information)
    if not eigenvalues[0] * COLLINEAR_CONDITION > eigenvalues[2]:
        return WAHBA_COLLINEAR, np.eye(3), np.zeros((3, 3)), np.zeros(n), 0.0
    rotation = svd_rotation(profile) if method == METHOD_SVD else qmethod_rotation(profile)
    covariance = np.zeros((3, 3))
    for m in range(3):
        for i in range(3):
            for j in range(3):
                covariance[i, j] += eigenvectors[i, m] * eigenvectors[j, m] / eigenvalues[m]
    residuals = residual_angles(b, r, rotation)
    chi2 = 0.0
    for k in range(n):
        chi2 += residuals[k] ** 2 * weights[k]
    return WAHBA_OK, rotation, covariance, residuals, chi2


@njit(cache=True)
def fit_core(body: np.ndarray, reference: np.ndarray, sigmas: np.ndarray, method: int, k_sigma: float,
             min_stars: int, scale_by_residuals: bool):
    """:func:`opnav.attitude.fit_attitude`'s algorithm (its docstring); ``k_sigma`` ≤ 0 disables the rejection.

    Returns (status; A; covariance × variance factor, rad²; residuals of all stars with A, radians;
    inlier mask; variance factor; True when rejection was skipped because it would leave fewer than
    ``min_stars``).
    """
    n = body.shape[0]
    inliers = np.ones(n, np.bool_)
    status, rotation, covariance, residuals, chi2 = solve_wahba(body, reference, sigmas, method)
    if status != WAHBA_OK:
        return status, rotation, covariance, residuals, inliers, 1.0, False
    kept_all = False
    if k_sigma > 0.0:
        # a gross outlier inflates every residual of the first fit, so the scale is the larger of each
        # star's σ and a robust σ from the residuals (median of a Rayleigh variate = 1.1774 σ)
        robust_sigma = np.median(residuals) / RAYLEIGH_MEDIAN
        n_out = 0
        for k in range(n):
            if residuals[k] > k_sigma * max(sigmas[k], robust_sigma):
                inliers[k] = False
                n_out += 1
        if n_out and n - n_out >= min_stars:
            status, rotation, covariance, _, chi2 = solve_wahba(body[inliers], reference[inliers], sigmas[inliers],
                                                                method)
            if status != WAHBA_OK:
                return status, rotation, covariance, residuals, inliers, 1.0, False
            residuals = residual_angles(unit_rows(body)[0], unit_rows(reference)[0], rotation)  # all stars
        elif n_out:
            kept_all = True
            inliers[:] = True
    factor = 1.0
    dof = 2 * int(inliers.sum()) - 3
    if scale_by_residuals and dof > 0:
        factor = max(1.0, chi2 / dof)  # χ² of the stars kept in the (re)fit
    return WAHBA_OK, rotation, covariance * factor, residuals, inliers, factor, kept_all
