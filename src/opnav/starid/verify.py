"""Verification of a candidate attitude: the catalog through a refitted camera, and the chance-match probability.

A candidate (attitude and plate scale from a 4-star pattern, or an attitude
from a tracking pair) is matched to the catalog and the camera refitted from
the matched stars (opnav.starid.camera_fit: plate scale, radial distortion k₁
and, where the stars support it, k₂, optionally the principal point, with
their covariance). What is accepted is decided by the chance that the matches
happen by accident.

**Chance-match probability** (the null hypothesis: the detections are
unrelated to the catalog stars at this attitude). A hypothesis is formed from
``n_anchor`` detections (4 for a lost-in-space pattern, 2 for a tracking
pair); the expected number of hypotheses the search forms by chance is
``expected_chance_hypotheses`` (from the hash density or the prior region, see
the callers). Only the brightest M = max(``min_verify_detections``,
``verify_detections_per_star`` × catalog stars in the image) detections take
part, which depends on the brightness *order* only, not on any magnitude
calibration. Each of the other n = M − n_anchor detections lands within the
pre-refit tolerance of one of the projected stars with probability
p = Σᵢ π r₀ᵢ² / (W·H), where r₀ᵢ = n·√(σ_det² + σ_sys,0² + σ_model,i²) is the
tolerance of star i *before the refit* (it follows the model fitted to the
anchors alone: small near the pattern, growing with the uncertainty of the
plate scale and the distortion prior away from it), so that it does not depend
on the other detections. k counts the stars matched both before and after the
refit (the refit cannot create a count). The probability is
``max(expected_chance_hypotheses, 0.001) × P(X ≥ k − n_anchor)``,
X ~ Binomial(n, p) (a union bound over the hypotheses tried, floored for the
density model's error), accepted only below the caller's threshold. This
follows the reasoning of Lang et al., "Astrometry.net: blind astrometric
calibration of arbitrary astronomical images", AJ 139, 2010 (verification by
the odds of a chance alignment) in a simpler binomial form, as tetra3 does.

**Field of view.** A camera's stated field of view (and its tolerance) may be the
pinhole's, at the principal point, or the angle spanned edge to edge, which
differs by the distortion (a barrel lens sees more than its central plate scale
says; a distortion-free solve over the field gives a value in between): a
solution is kept when the span between its central and its edge-to-edge field of
view meets the stated window (±0.5 %). The attitude table reports as ``fov_x_deg``
the field of view of the distortion-free camera that best reproduces the fitted
one at the matched stars (:func:`pinhole_equivalent_fov`: what a plate solver
without a distortion model — tetra3, cedar-solve, astrometry.net's TAN scale —
calls the field of view), the edge-to-edge value as ``fov_x_edge_deg``, and the
fitted focal length and distortion (``focal_px``, ``k1``, ``k2``).
"""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import bdtrc

from opnav.attitude import RAD_TO_ARCSEC, AttitudeFit
from opnav.camera import BrownConrady, DistortionInversionError, PinholeCamera
from opnav.catalog import StarCatalog
from opnav.errors import InputError
from opnav.starid.camera_fit import (CAMERA_FIELDS, FIT_OK, N_PARAMS, P_A1, P_A2, P_CX, P_CY, P_SCALE,
                                     verify_model)
from opnav.starid.frame_kernels import EDGE_OK, band_cone, radial_moments
from opnav.starid.frame_kernels import edge_fov as edge_fov_kernel
from opnav.starid.options import StarIdOptions
from opnav.starid.resources import NO_BLENDS, sky_index

log = logging.getLogger(__name__)

MIN_EXPECTED_CHANCE_HYPOTHESES = 1e-3
"""Floor on the expected number of chance hypotheses, a margin for the density model's error.

With it, the anchor stars alone never verify a solution: at least one more
detection must match (more when the stars are dense or the search wide)."""


@dataclass(frozen=True)
class Detections:
    """Usable detections of one image, brightest first, with their camera-frame directions (nominal camera)."""

    row: NDArray[np.int64]
    """Row of each detection in the caller's table."""
    det_id: NDArray[np.int64]
    x_px: NDArray[np.float64]
    y_px: NDArray[np.float64]
    sigma_px: NDArray[np.float64]
    """1-σ centroid uncertainty per axis (mean of x and y, with the floor), pixels."""
    vectors_uvw: NDArray[np.float64]
    """(N, 3) unit vectors in the camera frame through the nominal camera."""
    sigma_rad: NDArray[np.float64]
    """1-σ angular uncertainty per axis of each direction at the nominal plate scale, radians (centroid σ and
    catalog σ)."""
    extended: NDArray[np.bool_]
    """Flagged ``extended`` (a resolved disk, or a saturated or defocused star): patterns take them only when
    those of the others find no solution (opnav.starid.lost_in_space)."""
    variance_px2: NDArray[np.float64]
    """Per-axis variance of each detection's position against its star, px²: centroid σ² plus the catalog σ
    (StarIdOptions.catalog_sigma_arcsec) in pixels, squared."""

    def __len__(self) -> int:
        return len(self.row)


@dataclass(frozen=True, eq=False)
class CameraSolution:
    """The camera refitted from the matched stars (opnav.starid.camera_fit), with 1-σ uncertainties."""

    camera: PinholeCamera
    """The fitted camera (nominal camera with the fitted focal lengths, k₁, k₂ and principal point)."""
    fov_x_deg: float
    """Horizontal field of view of the distortion-free camera closest to the fitted one at the matched stars,
    degrees (:func:`pinhole_equivalent_fov`; equal to the pinhole's 2·atan(W/2f) without distortion)."""
    fov_x_sigma_deg: float
    fov_y_deg: float
    """Vertical field of view of that distortion-free camera, degrees."""
    fov_x_edge_deg: float
    """Full horizontal field of view edge to edge through the principal point's row, distortion included,
    degrees (:func:`edge_fov`)."""
    focal_x_px: float
    """Fitted focal length, pixel widths."""
    focal_sigma_px: float
    k1: float
    """Fitted radial distortion coefficient k₁ (OpenCV form, opnav.camera.BrownConrady)."""
    k1_sigma: float
    """1-σ of k₁; 0 when k₁ was held at the camera's value."""
    k2: float
    k2_sigma: float
    """1-σ of k₂; 0 when k₂ was held (too few stars, or not asked for)."""
    center_x_px: float
    center_x_sigma_px: float
    """1-σ of the principal point x; 0 when held at the camera's."""
    center_y_px: float
    center_y_sigma_px: float
    system_sigma_px: float
    """Systematic error per axis that the residuals need beyond the centroid σ (χ² = degrees of freedom), px."""
    residual_rms_px: float
    """RMS of the final residuals per axis, px."""
    centroid_rms_sigma_px: float
    """RMS of the matched detections' centroid σ per axis, px (compare with ``residual_rms_px``)."""
    covariance: NDArray[np.float64]
    """(8, 8) covariance of θ (opnav.starid.camera_fit: rotation rad, ln g, a₁, a₂, principal point px)."""


@dataclass(frozen=True)
class Verification:
    """Outcome of verifying one candidate attitude."""

    fit: AttitudeFit
    det_index: NDArray[np.int64]
    """Positions (in :class:`Detections`) of the matched detections."""
    catalog_index: NDArray[np.int64]
    """Catalog positions of the matched stars."""
    star_directions_icrf: NDArray[np.float64]
    n_field_stars: int
    chance_probability: float
    camera: CameraSolution
    n_matched_before: int
    """Stars matched before and after the refit (the count the probability uses, anchors included)."""
    n_detections_used: int
    """The brightest detections that took part (M)."""


@functools.lru_cache(maxsize=64)
def camera_parameters(camera: PinholeCamera) -> NDArray[np.float64]:
    """The nominal camera as the compiled verification reads it (opnav.starid.camera_fit.CAMERA_FIELDS);
    read-only, memoized (cameras are immutable)."""
    d = camera.distortion
    corners_x = np.array([0.0, camera.width_px]) - camera.center_x_px
    corners_y = np.array([0.0, camera.height_px]) - camera.center_y_px
    rc2 = float(np.max(corners_x ** 2)) / camera.focal_x_px ** 2 + float(np.max(corners_y ** 2)) / camera.focal_y_px ** 2
    parameters = np.array([camera.focal_x_px, camera.focal_y_px, camera.center_x_px, camera.center_y_px,
                           camera.width_px, camera.height_px, d.k1, d.k2, d.k3, d.p1, d.p2, rc2], dtype=float)
    assert len(parameters) == CAMERA_FIELDS
    parameters.setflags(write=False)
    return parameters


def corner_radius2(camera: PinholeCamera) -> float:
    """ρ_c² of the nominal camera: the image corner farthest from the principal point, normalized coordinates."""
    return float(camera_parameters(camera)[11])


@dataclass(frozen=True)
class CameraPrior:
    """What the refit may change, and the Gaussian priors (opnav.starid.camera_fit θ)."""

    mean: NDArray[np.float64]
    """Prior mean of θ (the nominal camera: ln g 0, a₁ = k₁ρ_c², a₂ = k₂ρ_c⁴, principal point offset 0)."""
    sigma: NDArray[np.float64]
    """Prior σ of θ: inf = free without prior, 0 = held."""
    scale_window: tuple[float, float]
    """Plate scales g = f / f_nominal searched: the field-of-view window widened by the distortion margin (a
    pattern's local plate scale differs from the central one by up to the distortion)."""
    fov_window_deg: tuple[float, float]
    """Horizontal fields of view (edge to edge, distortion included; degrees) a solution may have."""
    k2_sigma: float
    """Prior σ of a₂ once k₂ joins the fit (0: never)."""


DISTORTION_MARGIN = 1.0
"""The plate-scale window is widened by this many σ of the corner distortion (``distortion_prior_k1``·ρ_c²)."""
FOV_SLACK = 0.005
"""A solution's field of view may leave the stated window by this fraction (its own uncertainty)."""


def _fov_window(camera: PinholeCamera, options: StarIdOptions) -> tuple[tuple[float, float], float]:
    """The horizontal fields of view allowed (degrees) and the prior σ of ln g (inf: none)."""
    if options.fov_search_deg is not None:
        lo, hi = (float(v) for v in options.fov_search_deg)
        if not 0.0 < lo <= hi < 180.0:
            raise InputError(f"fov_search_deg must be two increasing fields of view in (0, 180) degrees, got "
                             f"{options.fov_search_deg}")
        return (lo, hi), float("inf")
    t = float(options.fov_tolerance_frac)
    if not 0.0 <= t < 1.0:
        raise InputError(f"fov_tolerance_frac must be in [0, 1), got {t}")
    fov = edge_fov_x_deg(camera)
    return (fov / (1.0 + t), fov * (1.0 + t)), max(t, 1e-6)


def _scale_of_fov(camera: PinholeCamera, fov_deg: float) -> float:
    """Plate scale g whose central (pinhole) horizontal field of view is ``fov_deg``."""
    return camera.width_px / (2.0 * camera.focal_x_px * math.tan(math.radians(fov_deg) / 2.0))


def camera_prior(camera: PinholeCamera, options: StarIdOptions) -> CameraPrior:
    """The refit's priors and windows for ``camera`` under ``options`` (StarIdOptions ``fov_tolerance_frac``,
    ``fov_search_deg``, ``fit_distortion``, ``distortion_prior_k1``, ``fit_principal_point``,
    ``principal_point_prior_px``). Memoized (options and cameras are immutable)."""
    try:
        return _camera_prior(camera, options)
    except TypeError:  # an unhashable option value
        return _camera_prior.__wrapped__(camera, options)


@functools.lru_cache(maxsize=64)
def _camera_prior(camera: PinholeCamera, options: StarIdOptions) -> CameraPrior:
    rc2 = corner_radius2(camera)
    d = camera.distortion
    fov_window, scale_sigma = _fov_window(camera, options)
    fit = options.fit_distortion
    corner_sigma = options.distortion_prior_k1 * rc2  # σ of a₁: the corner displacement fraction
    margin = 1.0 + DISTORTION_MARGIN * (corner_sigma if fit != "none" else 0.0)
    scale_window = (_scale_of_fov(camera, fov_window[1]) / margin, _scale_of_fov(camera, fov_window[0]) * margin)
    mean = np.zeros(N_PARAMS)
    mean[P_A1], mean[P_A2] = d.k1 * rc2, d.k2 * rc2 * rc2
    sigma = np.zeros(N_PARAMS)
    sigma[:3] = np.inf
    sigma[P_SCALE] = math.hypot(scale_sigma, margin - 1.0)
    if fit in ("k1", "k1k2"):
        sigma[P_A1] = corner_sigma
    k2_sigma = options.distortion_prior_k1 * rc2 * rc2 if fit == "k1k2" else 0.0
    if fit == "k1k2":
        sigma[P_A2] = np.inf  # marks k₂ as fittable; opnav.starid.camera_fit frees it once enough stars hold
    if options.fit_principal_point:
        pp = options.principal_point_prior_px
        sigma[P_CX] = sigma[P_CY] = pp if pp is not None else 0.02 * math.hypot(camera.width_px, camera.height_px)
    for array in (mean, sigma):
        array.setflags(write=False)
    return CameraPrior(mean, sigma, scale_window, fov_window, k2_sigma)


def binomial_tail(k: int, n: int, p: float) -> float:
    """P(X ≥ k) for X ~ Binomial(n, p)."""
    if k <= 0:
        return 1.0
    if k > n:
        return 0.0
    return float(bdtrc(k - 1, n, min(max(p, 0.0), 1.0)))


def cone_radius_rad(camera: PinholeCamera, scale: float = 1.0, margin_rad: float = 0.0) -> float:
    """Radius of the cone holding every star the camera (at plate scale ``scale``) can see: its half-diagonal
    (+5 %, + margin), radians."""
    return min(math.atan(math.sqrt(corner_radius2(camera)) / scale) * 1.05 + margin_rad, math.pi / 2)


@dataclass(frozen=True)
class FieldStars:
    """Catalog stars predicted inside the image for an attitude (nominal camera)."""

    catalog_index: NDArray[np.int64]
    directions_icrf: NDArray[np.float64]
    x_px: NDArray[np.float64]
    y_px: NDArray[np.float64]


def field_stars(catalog: StarCatalog, camera: PinholeCamera, matrix: NDArray, epoch_jyear: float,
                margin_px: float = 0.0) -> FieldStars:
    """Catalog stars whose projection with attitude ``matrix`` falls in the image (± ``margin_px``)."""
    index, directions = catalog.cone_directions(np.asarray(matrix)[0], cone_radius_rad(
        camera, 1.0, margin_px * camera.pixel_scale_rad), epoch_jyear)
    camera_vectors = directions @ np.asarray(matrix).T
    front = camera_vectors[:, 0] > 1e-6
    if not front.any():
        empty = np.zeros(0)
        return FieldStars(index[:0], np.zeros((0, 3)), empty, empty)
    index, directions, camera_vectors = index[front], directions[front], camera_vectors[front]
    x, y = camera.uvw_to_pixel(camera_vectors)
    inside = camera.in_frame(x, y, margin_px=-margin_px)
    return FieldStars(index[inside], directions[inside], x[inside], y[inside])


def solved_camera(camera: PinholeCamera, theta: NDArray[np.float64]) -> PinholeCamera:
    """The nominal ``camera`` with θ's plate scale, distortion and principal point."""
    rc2 = corner_radius2(camera)
    g = math.exp(theta[P_SCALE])
    d = camera.distortion
    return PinholeCamera(camera.width_px, camera.height_px, g * camera.focal_x_px, g * camera.focal_y_px,
                         camera.center_x_px + theta[P_CX], camera.center_y_px + theta[P_CY],
                         BrownConrady(theta[P_A1] / rc2, theta[P_A2] / rc2**2, d.k3, d.p1, d.p2))


def edge_fov(camera: PinholeCamera, rc2: float, axis: int) -> tuple[float, NDArray[np.float64]]:
    """Full field of view edge to edge through the principal point along x (0) or y (1), radial distortion
    included (tangential terms neglected), degrees, and its gradient in θ (ln g, a₁, a₂, δc;
    opnav.starid.camera_fit), by the compiled opnav.starid.frame_kernels.edge_fov; raises :class:`DistortionInversionError` where the radial
    model folds over inside the image."""
    d = camera.distortion
    if axis == 0:
        focal, centre, size = camera.focal_x_px, camera.center_x_px, camera.width_px
    else:
        focal, centre, size = camera.focal_y_px, camera.center_y_px, camera.height_px
    partial = np.empty(4)
    fov, status = edge_fov_kernel(float(focal), float(centre), float(size), float(d.k1), float(d.k2), float(d.k3),
                                  float(rc2), partial)
    if status != EDGE_OK:
        raise DistortionInversionError("the radial distortion folds over inside the image")
    gradient = np.zeros(N_PARAMS)
    gradient[P_SCALE], gradient[P_A1], gradient[P_A2] = partial[0], partial[1], partial[2]
    gradient[P_CX if axis == 0 else P_CY] = partial[3]
    return fov, gradient


@functools.lru_cache(maxsize=64)
def edge_fov_x_deg(camera: PinholeCamera) -> float:
    """Horizontal :func:`edge_fov` of ``camera``, degrees (memoized per camera)."""
    return edge_fov(camera, corner_radius2(camera), 0)[0]


def _rms(values: NDArray[np.float64]) -> float:
    """Root mean square of a 1-D array (NaN when empty)."""
    return math.sqrt(float(np.dot(values, values)) / len(values)) if len(values) else math.nan


def pinhole_equivalent_fov(camera: PinholeCamera, rc2: float, directions_icrf: NDArray[np.float64],
                           matrix: NDArray[np.float64], sigma_px: NDArray[np.float64],
                           system_variance: float) -> tuple[float, float, NDArray[np.float64]]:
    """Fields of view (horizontal, vertical; degrees) of the distortion-free camera that best reproduces the radially
    distorted ``camera`` at the stars ``directions_icrf`` ((n, 3) unit vectors) seen through ``matrix`` (ICRF →
    camera, its u axis the boresight through the principal point), in the weights w = 1/(σ² + ``system_variance``)
    of the refit (``sigma_px`` the centroid σ, px), and the gradient of the horizontal one in θ
    (opnav.starid.camera_fit: ln g, a₁, a₂, δc).

    A star at normalized radius r (the tangent-plane distance from the principal point) is imaged at
    r·(1 + k₁r² + k₂r⁴ + k₃r⁶) focal lengths; the pinhole of the same principal point and rotation that minimizes
    the ``weights``-weighted squared pixel differences has the focal length f·ρ, ρ = Σ w r² (1 + k₁r² + k₂r⁴ +
    k₃r⁶) / Σ w r², and its field of view is atan((W − c)/fρ) + atan(c/fρ). This is the field of view a plate
    solver without a distortion model fits to the same stars (tetra3's, cedar-solve's, astrometry.net's TAN
    scale); it depends on where the stars lie when the lens distorts, and equals the pinhole's without
    distortion. Tangential terms are neglected (the refit holds them). The gradient neglects the radii's own
    (second-order) dependence on θ.
    """
    d = camera.distortion
    total, poly, fourth, sixth = radial_moments(np.ascontiguousarray(directions_icrf, dtype=float),
                                                np.ascontiguousarray(matrix, dtype=float),
                                                np.ascontiguousarray(sigma_px, dtype=float), float(system_variance),
                                                float(d.k1), float(d.k2), float(d.k3))
    if not total > 0:
        raise DistortionInversionError("no matched star off the principal point to scale the field of view")
    rho = 1.0 + poly / total
    if not rho > 0:
        raise DistortionInversionError("the radial distortion folds over at the matched stars")

    def span(size: float, centre: float, focal: float) -> tuple[float, float, float]:
        a, b = (size - centre) / focal, centre / focal
        return (math.degrees(math.atan(a) + math.atan(b)), -math.degrees(a / (1 + a * a) + b / (1 + b * b)),
                math.degrees(-1.0 / (1 + a * a) + 1.0 / (1 + b * b)) / focal)

    fov_x, per_log_focal, per_centre = span(camera.width_px, camera.center_x_px, camera.focal_x_px * rho)
    fov_y = span(camera.height_px, camera.center_y_px, camera.focal_y_px * rho)[0]
    gradient = np.zeros(N_PARAMS)
    gradient[P_SCALE] = per_log_focal
    gradient[P_A1] = per_log_focal * fourth / (rc2 * total * rho)
    gradient[P_A2] = per_log_focal * sixth / (rc2 * rc2 * total * rho)
    gradient[P_CX] = per_centre
    return fov_x, fov_y, gradient


def _camera_solution(camera: PinholeCamera, theta, covariance, system_variance, residuals,
                     centroid_sigma: NDArray, directions_icrf: NDArray, matrix: NDArray) -> CameraSolution:
    fitted = solved_camera(camera, theta)
    rc2 = corner_radius2(camera)
    sd = np.sqrt(np.maximum(covariance.diagonal(), 0.0)).tolist()
    fov_edge, _ = edge_fov(fitted, rc2, 0)
    fov_x, fov_y, gradient = pinhole_equivalent_fov(fitted, rc2, directions_icrf, matrix, centroid_sigma,
                                                    system_variance)
    fov_sigma = math.sqrt(max(float(gradient @ covariance @ gradient), 0.0))
    return CameraSolution(
        fitted, fov_x, fov_sigma, fov_y, fov_edge, fitted.focal_x_px, fitted.focal_x_px * sd[P_SCALE],
        fitted.distortion.k1, sd[P_A1] / rc2, fitted.distortion.k2, sd[P_A2] / rc2**2,
        float(fitted.center_x_px), sd[P_CX], float(fitted.center_y_px), sd[P_CY], math.sqrt(system_variance),
        _rms(residuals.ravel()), _rms(centroid_sigma), covariance)


def verify_candidate(matrix: NDArray, scale: float, anchor_det: NDArray[np.int64], anchor_directions: NDArray,
                     detections: Detections, catalog: StarCatalog, camera: PinholeCamera, epoch_jyear: float,
                     prior: CameraPrior, options: StarIdOptions, expected_chance_hypotheses: float,
                     method: str, max_probability: float,
                     blended: NDArray[np.bool_] = NO_BLENDS) -> Verification | None:
    """Match, refit and score a candidate (module docstring); the :class:`Verification` when its chance-match
    probability is at most ``max_probability``, else None (also when fewer than ``options.min_stars`` match, the
    fitted camera leaves the window of fields of view, or its distortion folds over inside the image).

    ``matrix`` (3×3, ICRF → camera) and ``scale`` (g = f / f_nominal) the candidate; ``anchor_det`` positions
    in ``detections`` of the hypothesis' stars, ``anchor_directions`` their ICRF directions; ``blended`` flags per
    ``catalog`` star (opnav.starid.resources.blended_stars) the stars that leave the fit.
    """
    matrix = np.array(matrix, dtype=float, order="C")  # a writable C copy: one compiled signature for every caller
    radius = cone_radius_rad(camera, scale, 0.01)
    index = sky_index(catalog)  # every star that may lie in the cone at the epoch (the kernel keeps the exact ones)
    candidates = band_cone(index.band_start, index.ra_rad, index.star, index.band_width_rad, matrix[0],
                           min(math.pi, radius + catalog.max_motion_rad(epoch_jyear) + 1e-9))
    theta = prior.mean.copy()
    theta[P_SCALE] = math.log(scale)
    n_anchor = len(anchor_det)
    size = max(len(candidates), n_anchor)
    fitted, theta_out, covariance = np.empty((3, 3)), np.empty(N_PARAMS), np.empty((N_PARAMS, N_PARAMS))
    catalog_index, det_pos = np.empty(size, np.int64), np.empty(size, np.int64)
    directions, before, residuals = np.empty((size, 3)), np.empty(size, np.bool_), np.empty((size, 2))
    residual_rad = np.empty(size)
    status, n, system_variance, n_field, area_before, n_used, n_blended_before = verify_model(
        candidates, catalog.motion_table, float(epoch_jyear), math.cos(radius), matrix, theta,
        camera_parameters(camera), detections.x_px, detections.y_px, detections.variance_px2,
        np.array(anchor_det, dtype=np.int64), np.array(anchor_directions, dtype=float, order="C"),
        prior.mean, prior.sigma, float(options.match_n_sigma), float(options.model_sigma_px) ** 2,
        -1.0 if options.outlier_k_sigma is None else float(options.outlier_k_sigma), int(options.min_stars),
        int(options.max_refit_iterations), float(options.verify_detections_per_star),
        int(max(options.min_verify_detections, options.max_pattern_detections)), float(prior.k2_sigma),
        int(options.min_stars_k2), blended, fitted, theta_out, covariance, catalog_index, det_pos, directions, before,
        residuals, residual_rad)
    if status != FIT_OK:
        return None
    theta = theta_out
    catalog_index, det_pos, directions, before, residuals = (catalog_index[:n], det_pos[:n], directions[:n],
                                                             before[:n], residuals[:n])
    g = math.exp(theta[P_SCALE])
    lo, hi = prior.scale_window
    if not lo / (1 + FOV_SLACK) <= g <= hi * (1 + FOV_SLACK):
        return None
    k = int(before.sum()) + int(n_blended_before)  # blended stars left the fit, not the count
    p = min(1.0, area_before / float(camera.width_px * camera.height_px))
    probability = min(1.0, max(expected_chance_hypotheses, MIN_EXPECTED_CHANCE_HYPOTHESES) *
                      binomial_tail(k - n_anchor, max(n_used - n_anchor, 0), p))
    if probability > max_probability:
        log.debug("candidate rejected: %d stars (%d before the refit, %d detections), chance probability %.2g", n,
                  k, n_used, probability)
        return None
    try:
        solution = _camera_solution(camera, theta, covariance, system_variance, residuals,
                                    detections.sigma_px[det_pos], directions, fitted)
    except DistortionInversionError:  # a fitted distortion that folds over inside the image: not a camera
        return None
    lo, hi = prior.fov_window_deg
    central = solution.camera.fov_x_deg  # the pinhole's; a stated field of view may mean either (module docstring)
    if (min(central, solution.fov_x_edge_deg) > hi * (1 + FOV_SLACK)
            or max(central, solution.fov_x_edge_deg) < lo / (1 + FOV_SLACK)):
        log.debug("candidate rejected: field of view %.4g° edge to edge (%.4g° at the centre) outside %.4g–%.4g°",
                  solution.fov_x_edge_deg, central, lo, hi)
        return None
    fit = AttitudeFit(fitted, np.array(covariance[:3, :3]), residual_rad[:n] * RAD_TO_ARCSEC, np.ones(n, bool), method,
                      math.nan if options.outlier_k_sigma is None else float(options.outlier_k_sigma), 1.0)
    return Verification(fit, det_pos, catalog_index, directions, int(n_field), probability, solution, k, int(n_used))
