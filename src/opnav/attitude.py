"""Attitude: Wahba's problem, its covariance, and the boresight/roll and quaternion forms.

The attitude matrix ``A`` rotates ICRF components into camera (uvw)
components: ``v_camera = A @ v_icrf`` (docs/conventions.md). Its quaternion
``(q_w, q_x, q_y, q_z)`` is scalar-first and represents the same rotation
(scipy's ``Rotation.from_matrix(A)``): rotating an ICRF vector by it gives the
vector's camera components.

Boresight and roll: the boresight (camera +u) points at (RA, Dec); at roll 0
the image's up axis (+w) points to celestial north (the projection of the
ICRF +z axis) and +v (image left) to the east; roll is the position angle of
+w measured from north through east, in degrees.

References: G. Wahba, "A least squares estimate of satellite attitude",
SIAM Review 7(3), 1965; F. L. Markley, "Attitude determination using vector
observations and the singular value decomposition", J. Astronaut. Sci. 36(3),
1988; Markley & Crassidis, *Fundamentals of Spacecraft Attitude Determination
and Control*, Springer 2014, §5.5 (covariance).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from opnav.errors import NoSolutionError
from opnav.frames import radec_to_unit
from opnav.wahba_core import (METHOD_QMETHOD, METHOD_SVD, WAHBA_BAD_SIGMA, WAHBA_COLLINEAR, WAHBA_NOT_FINITE,
                               fit_core, solve_wahba)

RAD_TO_ARCSEC = 180.0 * 3600.0 / np.pi


class AttitudeError(NoSolutionError):
    """The vectors given do not determine an attitude (too few, or collinear)."""


@dataclass(frozen=True)
class WahbaSolution:
    """An attitude solved from vector pairs."""

    matrix: NDArray[np.float64]
    """3×3 rotation ICRF -> camera."""
    covariance_rad2: NDArray[np.float64]
    """3×3 covariance of the small rotation error about the camera axes (u, v, w), rad²."""
    residuals_rad: NDArray[np.float64]
    """Angle between each measured and each rotated reference vector, radians."""
    chi2: float
    """Σ (residualᵢ/σᵢ)² with the σ given (Σ residualᵢ² in rad² when none were)."""


def _validated(body_vectors: ArrayLike, reference_vectors: ArrayLike,
               sigmas_rad: ArrayLike | None) -> tuple[NDArray, NDArray, NDArray]:
    """The (N, 3) arrays and the (N,) σ of a Wahba problem; AttitudeError for wrong shapes or too few.

    Arrays are made C-contiguous float64, the one layout the compiled core is built for (another would
    compile a second version on first use)."""
    b = np.ascontiguousarray(body_vectors, dtype=float)
    r = np.ascontiguousarray(reference_vectors, dtype=float)
    if b.ndim == 1:
        b, r = b.reshape(1, -1), r.reshape(1, -1)
    if b.shape != r.shape or b.ndim != 2 or b.shape[1] != 3:
        raise AttitudeError(f"body and reference vectors must both be (N, 3), got {b.shape} and {r.shape}")
    if len(b) < 2:
        raise AttitudeError(f"an attitude needs at least 2 star directions, got {len(b)}")
    if sigmas_rad is None:
        return b, r, np.ones(len(b))
    sigmas = np.asarray(sigmas_rad, dtype=float)
    sigmas = np.full(len(b), float(sigmas)) if sigmas.ndim == 0 else np.ascontiguousarray(sigmas)
    if sigmas.shape != (len(b),):
        raise AttitudeError(f"direction uncertainties must be one per direction, got shape {sigmas.shape}")
    return b, r, sigmas


def _raise_for(status: int) -> None:
    """The AttitudeError of a failed compiled solve (opnav.wahba_core status codes)."""
    if status == WAHBA_NOT_FINITE:
        raise AttitudeError("star directions contain NaN, infinite or zero vectors")
    if status == WAHBA_BAD_SIGMA:
        raise AttitudeError("direction uncertainties must be positive")
    if status == WAHBA_COLLINEAR:
        raise AttitudeError("star directions are collinear: the roll about them is undetermined")


def _solve(body_vectors: ArrayLike, reference_vectors: ArrayLike, sigmas_rad: ArrayLike | None,
           method: int) -> WahbaSolution:
    b, r, sigmas = _validated(body_vectors, reference_vectors, sigmas_rad)
    status, matrix, covariance, residuals, chi2 = solve_wahba(b, r, sigmas, method)
    _raise_for(status)
    return WahbaSolution(matrix, covariance, residuals, float(chi2))


def wahba_svd(body_vectors: ArrayLike, reference_vectors: ArrayLike,
              sigmas_rad: ArrayLike | None = None) -> WahbaSolution:
    """Solve Wahba's problem by the SVD method (Markley 1988).

    ``body_vectors`` (N, 3): measured unit vectors in the camera frame;
    ``reference_vectors`` (N, 3): the same directions in ICRF; ``sigmas_rad``:
    1-σ angular error of each measured vector (radians; equal weights when None,
    and then the covariance is scaled by 1 rad², i.e. it is a shape only).
    Needs N >= 2 non-collinear directions; raises :class:`AttitudeError` otherwise.
    The arithmetic is compiled (opnav.wahba_core).
    """
    return _solve(body_vectors, reference_vectors, sigmas_rad, METHOD_SVD)


def wahba_qmethod(body_vectors: ArrayLike, reference_vectors: ArrayLike,
                  sigmas_rad: ArrayLike | None = None) -> WahbaSolution:
    """Solve Wahba's problem by Davenport's q-method (Markley & Crassidis 2014, §5.3.1).

    Same inputs, outputs and errors as :func:`wahba_svd`. The optimal quaternion is
    the eigenvector of Davenport's 4×4 matrix K with the largest eigenvalue; it is
    converted with Shuster's scalar-last formula A(q) = (q₄² − |q|²)I + 2qqᵀ − 2q₄[q×].
    Both methods minimise the same loss and agree to rounding error; the q-method
    is kept as an independent cross-check of the SVD solution.
    """
    return _solve(body_vectors, reference_vectors, sigmas_rad, METHOD_QMETHOD)


def matrix_to_quaternion(matrix: ArrayLike) -> NDArray[np.float64]:
    """Scalar-first quaternion (q_w, q_x, q_y, q_z), q_w >= 0, of a rotation matrix.

    The same rotation as scipy's ``Rotation.from_matrix(matrix)`` (module docstring), by Shepperd's
    method (S. W. Shepperd, "Quaternion from rotation matrix", J. Guidance Control 1(3), 1978): the
    largest of the four squared components is taken from the diagonal and the others from the
    off-diagonal terms divided by it, which keeps full precision for every rotation.
    """
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = np.asarray(matrix, dtype=float).tolist()
    trace = m00 + m11 + m22
    largest = max(trace, m00, m11, m22)
    # rotating ICRF vectors into camera components: q = (w, x, y, z) with m = R(q)
    if largest == trace:
        w = 0.5 * math.sqrt(1.0 + trace)
        q = (w, (m21 - m12) / (4.0 * w), (m02 - m20) / (4.0 * w), (m10 - m01) / (4.0 * w))
    elif largest == m00:
        x = 0.5 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / (4.0 * x), x, (m01 + m10) / (4.0 * x), (m02 + m20) / (4.0 * x))
    elif largest == m11:
        y = 0.5 * math.sqrt(1.0 - m00 + m11 - m22)
        q = ((m02 - m20) / (4.0 * y), (m01 + m10) / (4.0 * y), y, (m12 + m21) / (4.0 * y))
    else:
        z = 0.5 * math.sqrt(1.0 - m00 - m11 + m22)
        q = ((m10 - m01) / (4.0 * z), (m02 + m20) / (4.0 * z), (m12 + m21) / (4.0 * z), z)
    quaternion = np.array(q) / math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    return quaternion if quaternion[0] >= 0 else -quaternion


def quaternion_to_matrix(q_wxyz: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix of a scalar-first quaternion (normalized here)."""
    return Rotation.from_quat(np.asarray(q_wxyz, dtype=float), scalar_first=True).as_matrix()


def attitude_from_radec_roll(ra_deg: float, dec_deg: float, roll_deg: float) -> NDArray[np.float64]:
    """ICRF -> camera matrix for a boresight at (RA, Dec) and a roll, all in degrees (module docstring)."""
    ra, dec, roll = np.radians([ra_deg, dec_deg, roll_deg])
    boresight = radec_to_unit(ra, dec)
    north = np.array([-np.sin(dec) * np.cos(ra), -np.sin(dec) * np.sin(ra), np.cos(dec)])
    east = np.array([-np.sin(ra), np.cos(ra), 0.0])
    w_axis = np.cos(roll) * north + np.sin(roll) * east
    v_axis = np.cross(w_axis, boresight)
    return np.vstack([boresight, v_axis, w_axis])


def radec_roll_from_attitude(matrix: ArrayLike) -> tuple[float, float, float]:
    """Boresight RA in [0, 360), Dec and roll in [0, 360) (degrees) of an ICRF -> camera matrix."""
    (bx, by, bz), _, (wx, wy, wz) = np.asarray(matrix, dtype=float).tolist()
    ra = math.atan2(by, bx) % (2.0 * math.pi)
    dec = math.atan2(bz, math.hypot(bx, by))
    north = (-math.sin(dec) * math.cos(ra), -math.sin(dec) * math.sin(ra), math.cos(dec))
    east = (-math.sin(ra), math.cos(ra), 0.0)
    roll = math.atan2(wx * east[0] + wy * east[1], wx * north[0] + wy * north[1] + wz * north[2])
    return math.degrees(ra), math.degrees(dec), math.degrees(roll) % 360.0


def rotation_angle_rad(matrix_a: ArrayLike, matrix_b: ArrayLike) -> float:
    """Angle of the rotation taking attitude ``matrix_b`` to ``matrix_a``, radians."""
    delta = np.asarray(matrix_a, float) @ np.asarray(matrix_b, float).T
    return float(Rotation.from_matrix(delta).magnitude())


WAHBA_METHODS = {"svd": METHOD_SVD, "q-method": METHOD_QMETHOD}
"""Wahba solvers by name (opnav.wahba_core codes)."""

OUTLIER_K_SIGMA = 4.0
"""Default rejection threshold: a star whose residual exceeds k·σ of its direction is dropped once.

For a 2-D Gaussian error of σ per axis the residual exceeds 4σ with probability
exp(−8) ≈ 3·10⁻⁴, so a good star is rarely lost."""


@dataclass(frozen=True)
class AttitudeFit:
    """A weighted attitude fit with per-star residuals and one round of outlier rejection."""

    matrix: NDArray[np.float64]
    """3×3 rotation ICRF -> camera."""
    covariance_rad2: NDArray[np.float64]
    """3×3 covariance of the rotation error about the camera axes (u, v, w), rad², from the inliers' σ."""
    residuals_arcsec: NDArray[np.float64]
    """Angle between each measured and rotated catalog direction (all stars, inliers or not), arcsec."""
    inliers: NDArray[np.bool_]
    """Stars kept in the final solve."""
    method: str
    """Wahba solver used (``svd`` or ``q-method``)."""
    k_sigma: float
    """Rejection threshold used, in units of each star's σ."""
    variance_factor: float = 1.0
    """Factor applied to the covariance: max(1, χ²/(2N − 3)) of the inliers' residuals when scaling by residuals
    (1 when the σ given explain the residuals)."""

    @property
    def n_stars(self) -> int:
        """Stars used in the final solve."""
        return int(self.inliers.sum())

    @property
    def sigma_arcsec(self) -> float:
        """1-σ pointing uncertainty: √ of the mean cross-boresight (v, w) variance, arcsec."""
        return float(np.sqrt(0.5 * (self.covariance_rad2[1, 1] + self.covariance_rad2[2, 2])) * RAD_TO_ARCSEC)

    @property
    def roll_sigma_arcsec(self) -> float:
        """1-σ rotation uncertainty about the boresight (u), arcsec."""
        return float(np.sqrt(self.covariance_rad2[0, 0]) * RAD_TO_ARCSEC)


def fit_attitude(body_vectors: ArrayLike, reference_vectors: ArrayLike, sigmas_rad: ArrayLike,
                 method: str = "svd", k_sigma: float | None = OUTLIER_K_SIGMA, min_stars: int = 3,
                 scale_by_residuals: bool = True) -> AttitudeFit:
    """Weighted Wahba solve, then one re-solve without the stars whose residual exceeds ``k_sigma``·σ.

    σ for the test is the larger of the star's own σ and the robust scale
    median(residuals)/1.1774 of the first fit (a gross outlier drags the first fit
    and so inflates every residual; without this guard it would flag them all).

    ``body_vectors`` (N, 3) camera-frame unit vectors, ``reference_vectors`` (N, 3)
    ICRF unit vectors, ``sigmas_rad`` (N,) or scalar 1-σ per-axis angular error of
    each measured direction (radians). ``k_sigma=None`` disables the rejection.
    Rejection is skipped (and logged) if it would leave fewer than ``min_stars``.
    ``scale_by_residuals``: multiply the covariance by the a-posteriori variance factor
    max(1, χ²/(2N − 3)), χ² = Σ (residualᵢ/σᵢ)² over the inliers (each residual has two
    components, the fit takes three), so that σ that are too optimistic do not give an
    overconfident attitude; σ that explain the residuals leave it unchanged.
    Raises :class:`AttitudeError` for too few or collinear stars, or an unknown method.
    """
    try:
        code = WAHBA_METHODS[method]
    except KeyError:
        raise AttitudeError(f"unknown Wahba method {method!r}; known: {sorted(WAHBA_METHODS)}") from None
    b = np.atleast_2d(np.asarray(body_vectors, dtype=float))
    if len(b) < min_stars:
        raise AttitudeError(f"an attitude fit needs at least {min_stars} stars, got {len(b)}")
    b, r, sigmas = _validated(b, reference_vectors, sigmas_rad)
    status, matrix, covariance, residuals, inliers, factor, kept_all = fit_core(
        b, r, sigmas, code, -1.0 if k_sigma is None else float(k_sigma), int(min_stars), bool(scale_by_residuals))
    _raise_for(status)
    if kept_all:
        logging.getLogger(__name__).info("outlier rejection would leave fewer than %d stars; keeping all %d",
                                         min_stars, len(b))
    return AttitudeFit(matrix, covariance, residuals * RAD_TO_ARCSEC, inliers, method,
                       float("nan") if k_sigma is None else float(k_sigma), float(factor))
