"""Verification of a candidate attitude: project the catalog, match detections, chance-match probability.

Given a candidate attitude A (ICRF → camera), the catalog stars inside the
image are projected through the camera model and each is paired with the
nearest unused detection within ``radius_px`` (one-to-one, closest pairs
first). The attitude is refitted to those pairs (weighted SVD) and the
matching repeated with it; the final pairs give the fit with one round of
outlier rejection (the algorithm of :func:`opnav.attitude.fit_attitude`). All of
it is compiled (opnav.starid.kernels.verify_candidate); only the catalog's
KD-tree query (scipy) runs before it.

Chance-match probability (the null hypothesis: the detections are unrelated
to the catalog stars at this attitude). A hypothesis is formed from
``n_anchor`` detections (4 for a lost-in-space pattern, 2 for a tracking
pair); the expected number of hypotheses that the search would form by chance
is ``expected_chance_hypotheses`` (from the hash density or the prior region,
see the callers). Each of the other n = N_det − n_anchor detections then
lands within ``radius_px`` of one of the n_cat projected stars with
probability p = min(1, n_cat·π·r²/(W·H)), so the chance of k or more extra
matches is the binomial tail P(X ≥ k; n, p). The reported probability is
``max(expected_chance_hypotheses, 0.001) × P(X ≥ k)`` (a union bound over the
hypotheses tried, floored for the density model's error), and a solution is accepted only when it is below the caller's
threshold. This follows the reasoning of Lang et al., "Astrometry.net: blind
astrometric calibration of arbitrary astronomical images", AJ 139, 2010
(verification by the odds of a chance alignment) in a simpler binomial form,
as tetra3 does.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import bdtrc

from opnav.attitude import RAD_TO_ARCSEC, WAHBA_METHODS, AttitudeFit
from opnav.camera import PinholeCamera
from opnav.catalog import StarCatalog
from opnav.errors import InputError
from opnav.starid.kernels import verify_candidate
from opnav.wahba_core import WAHBA_OK


MIN_EXPECTED_CHANCE_HYPOTHESES = 1e-3
"""Floor on the expected number of chance hypotheses, a margin for the density model's error.

With it, the anchor stars alone never verify a solution: at least one more
detection must match (more when the stars are dense or the search wide)."""


@dataclass(frozen=True)
class Detections:
    """Usable detections of one image, brightest first, with their camera-frame directions."""

    row: NDArray[np.int64]
    """Row of each detection in the caller's table."""
    det_id: NDArray[np.int64]
    x_px: NDArray[np.float64]
    y_px: NDArray[np.float64]
    sigma_px: NDArray[np.float64]
    """1-σ centroid uncertainty per axis (mean of x and y), pixels."""
    vectors_uvw: NDArray[np.float64]
    """(N, 3) unit vectors in the camera frame."""
    sigma_rad: NDArray[np.float64]
    """1-σ angular uncertainty per axis of each direction, radians (centroid σ and catalog σ)."""

    def __len__(self) -> int:
        return len(self.row)


@dataclass(frozen=True)
class FieldStars:
    """Catalog stars predicted inside the image for an attitude."""

    catalog_index: NDArray[np.int64]
    directions_icrf: NDArray[np.float64]
    x_px: NDArray[np.float64]
    y_px: NDArray[np.float64]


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


def cone_radius_rad(camera: PinholeCamera, margin_rad: float = 0.0) -> float:
    """Radius of the cone holding every star the camera can see: its half-diagonal (+5 %, + margin), radians."""
    return min(math.radians(camera.diagonal_fov_deg / 2.0) * 1.05 + margin_rad, math.pi / 2)


def cone_stars(catalog: StarCatalog, camera: PinholeCamera, boresight_icrf: NDArray, epoch_jyear: float,
               margin_rad: float = 0.0) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Catalog positions and ICRF directions at the epoch of the stars within :func:`cone_radius_rad`."""
    return catalog.cone_directions(boresight_icrf, cone_radius_rad(camera, margin_rad), epoch_jyear)


def project_stars(index: NDArray[np.int64], directions: NDArray[np.float64], camera: PinholeCamera, matrix: NDArray,
                  margin_px: float = 0.0) -> FieldStars:
    """The stars among (``index``, ``directions``) that attitude ``matrix`` puts in the image (± ``margin_px``)."""
    camera_vectors = directions @ np.asarray(matrix).T
    front = camera_vectors[:, 0] > 1e-6
    if not front.any():
        empty = np.zeros(0)
        return FieldStars(index[:0], np.zeros((0, 3)), empty, empty)
    index, directions, camera_vectors = index[front], directions[front], camera_vectors[front]
    x, y = camera.uvw_to_pixel(camera_vectors)
    inside = camera.in_frame(x, y, margin_px=-margin_px)
    return FieldStars(index[inside], directions[inside], x[inside], y[inside])


def field_stars(catalog: StarCatalog, camera: PinholeCamera, matrix: NDArray, epoch_jyear: float,
                margin_px: float = 0.0) -> FieldStars:
    """Catalog stars whose projection with attitude ``matrix`` falls in the image (± ``margin_px``)."""
    index, directions = cone_stars(catalog, camera, np.asarray(matrix)[0], epoch_jyear,
                                   margin_px * camera.pixel_scale_rad)
    return project_stars(index, directions, camera, matrix, margin_px)


@functools.lru_cache(maxsize=64)
def camera_parameters(camera: PinholeCamera) -> NDArray[np.float64]:
    """The pinhole + Brown–Conrady camera as the compiled matching reads it (opnav.starid.kernels._project);
    read-only, memoized (cameras are immutable)."""
    d = camera.distortion
    parameters = np.array([camera.focal_x_px, camera.focal_y_px, camera.center_x_px, camera.center_y_px,
                           camera.width_px, camera.height_px, d.k1, d.k2, d.k3, d.p1, d.p2], dtype=float)
    parameters.setflags(write=False)
    return parameters


def binomial_tail(k: int, n: int, p: float) -> float:
    """P(X ≥ k) for X ~ Binomial(n, p)."""
    if k <= 0:
        return 1.0
    if k > n:
        return 0.0
    return float(bdtrc(k - 1, n, min(max(p, 0.0), 1.0)))


def verify_attitude(matrix: NDArray, detections: Detections, catalog: StarCatalog, camera: PinholeCamera,
                    epoch_jyear: float, radius_px: float, n_anchor: int, expected_chance_hypotheses: float,
                    wahba_method: str = "svd",
                    k_sigma: float | None = 4.0, min_stars: int = 3) -> Verification | None:
    """Match, refit twice and score a candidate attitude (module docstring); None if fewer than ``min_stars`` match."""
    matrix = np.ascontiguousarray(matrix, dtype=float)  # one compiled signature for every caller
    boresight = matrix[0]
    radius = cone_radius_rad(camera, 0.01)
    candidates = catalog.cone_candidates(boresight, radius, epoch_jyear)
    try:
        method = WAHBA_METHODS[wahba_method]
    except KeyError:
        raise InputError(f"unknown Wahba method {wahba_method!r}; known: {sorted(WAHBA_METHODS)}") from None
    # directions at the epoch, match with the candidate attitude, refit, match again, final fit (compiled)
    status, catalog_index, det_pos, directions, n_field, fitted, covariance, residuals, keep, factor = \
        verify_candidate(candidates, catalog.motion_table, float(epoch_jyear), math.cos(radius), matrix,
                         camera_parameters(camera), detections.x_px, detections.y_px, detections.vectors_uvw,
                         detections.sigma_rad, float(radius_px), int(min_stars), method,
                         -1.0 if k_sigma is None else float(k_sigma))
    if status != WAHBA_OK:
        return None
    n_matched = int(keep.sum())
    area = float(camera.width_px * camera.height_px)
    p = min(1.0, n_field * np.pi * radius_px**2 / area)
    n_other = max(len(detections) - n_anchor, 0)
    probability = min(1.0, max(expected_chance_hypotheses, MIN_EXPECTED_CHANCE_HYPOTHESES) *
                      binomial_tail(n_matched - n_anchor, n_other, p))
    final = AttitudeFit(fitted, covariance, residuals[keep] * RAD_TO_ARCSEC, np.ones(n_matched, bool), wahba_method,
                        float("nan") if k_sigma is None else float(k_sigma), float(factor))
    return Verification(final, det_pos[keep], catalog_index[keep], directions[keep], int(n_field), probability)
