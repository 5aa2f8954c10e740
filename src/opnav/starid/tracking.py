"""Tracking solve: star identification from an a-priori attitude and its uncertainty.

The catalog is projected with the prior attitude A₀. A detection may be star j
if it lies within R_j = n·√(σ_p² + (ρ_j·σ_roll)²) + r_match of star j's predicted
direction (σ_p pointing and σ_roll roll 1-σ, ρ_j the star's angle from the
boresight). Every two such (detection, star) pairs whose separations agree
within the measurement tolerance form a hypothesis; its rotation (TRIAD, the
brighter-separated pair as anchor: Shuster & Oh, "Three-axis attitude
determination from vector observations", JGC 4(1), 1981) must lie within the
prior region, and the hypothesis that predicts the most further matches wins.
It is then refitted and verified (opnav.starid.verify) with two anchor stars.

This is nearest-neighbour matching made robust to a prior error larger than
the star spacing: with a small prior error it reduces to taking the nearest
detection of each predicted star.

Expected chance hypotheses, for the verification: for each ordered star pair
(j₁, j₂), N(N−1)/2 detection pairs, each forming a hypothesis by chance with
probability q₁·q₂, q₁ = min(1, πR_{j₁}²/Ω) (a detection in star j₁'s region, Ω
the image's solid angle) and q₂ = min(1, min(2R_{j₂}, 2π s)·2·tol_s/Ω) (a second
one at the right separation s ± tol_s inside star j₂'s region).
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from opnav.camera import PinholeCamera
from opnav.catalog import StarCatalog
from opnav.errors import NoSolutionError
from opnav.starid.options import StarIdOptions
from opnav.starid.resources import NO_BLENDS
from opnav.starid.verify import CameraPrior, Detections, Verification, field_stars, verify_candidate

log = logging.getLogger(__name__)

MAX_HYPOTHESES = 20000

"""Hypotheses beyond this many (closest separation agreement first) are not scored."""


def _angle(a: NDArray, b: NDArray) -> NDArray:
    return 2.0 * np.arcsin(np.clip(np.linalg.norm(a - b, axis=-1) / 2.0, 0.0, 1.0))


def _triad(b1: NDArray, b2: NDArray, r1: NDArray, r2: NDArray) -> NDArray:
    """Rotations (H, 3, 3) taking r₁ to b₁ exactly and r₂'s plane to b₂'s (vectorized TRIAD)."""
    def frame(v1: NDArray, v2: NDArray) -> NDArray:
        t2 = np.cross(v1, v2)
        t2 /= np.linalg.norm(t2, axis=-1, keepdims=True)
        return np.stack([v1, t2, np.cross(v1, t2)], axis=-1)
    return frame(b1, b2) @ np.swapaxes(frame(r1, r2), -1, -2)


def solve_tracking(detections: Detections, camera: PinholeCamera, catalog: StarCatalog, prior_matrix: NDArray,
                   epoch_jyear: float, options: StarIdOptions, camera_prior: CameraPrior,
                   method: str, blended: NDArray[np.bool_] = NO_BLENDS) -> Verification:
    """Identify stars near the prior attitude; raises :class:`NoSolutionError` when none verifies.

    ``camera_prior``: what the verification's refit of the camera may change (opnav.starid.verify).
    """
    if len(detections) < options.min_stars:
        raise NoSolutionError(f"tracking needs at least {options.min_stars} usable detections, got {len(detections)}")
    n = options.prior_n_sigma
    sigma_p = np.radians(options.prior_sigma_deg)
    sigma_roll = np.radians(options.prior_roll_sigma_deg if options.prior_roll_sigma_deg is not None
                            else max(3.0 * options.prior_sigma_deg, 1.0))
    pixel = camera.pixel_scale_rad
    radius_px = options.match_n_sigma * float(np.hypot(detections.sigma_px.max(), options.model_sigma_px))
    radius_rad = radius_px * pixel
    margin_px = n * sigma_p / pixel
    stars = field_stars(catalog, camera, prior_matrix, epoch_jyear, margin_px=margin_px)
    if len(stars.catalog_index) < 2:
        raise NoSolutionError(f"the prior attitude leaves {len(stars.catalog_index)} catalog star(s) in the field")
    predicted = stars.directions_icrf @ prior_matrix.T  # camera frame
    rho = np.arccos(np.clip(predicted[:, 0], -1.0, 1.0))
    region = n * np.sqrt(sigma_p**2 + (rho * sigma_roll) ** 2) + radius_rad
    dets = detections.vectors_uvw
    distance = _angle(dets[:, None, :], predicted[None, :, :])  # (N, S)
    det_idx, star_idx = np.nonzero(distance <= region[None, :])
    if len(det_idx) < 2:
        raise NoSolutionError("fewer than two detections lie within the prior region of a catalog star")
    # hypotheses: two candidate pairs with different detections and stars and agreeing separations
    a, b = np.triu_indices(len(det_idx), k=1)
    ok = (det_idx[a] != det_idx[b]) & (star_idx[a] != star_idx[b])
    a, b = a[ok], b[ok]
    sep_det = _angle(dets[det_idx[a]], dets[det_idx[b]])
    sep_star = _angle(predicted[star_idx[a]], predicted[star_idx[b]])
    sigma_dir = float(detections.sigma_rad.max())
    sep_tol = options.pattern_n_sigma * np.sqrt(2.0) * sigma_dir + options.fov_tolerance_frac * sep_star
    mismatch = np.abs(sep_det - sep_star)
    ok = (mismatch <= sep_tol) & (sep_star > 10.0 * sigma_dir)
    a, b = a[ok], b[ok]
    if not len(a):
        raise NoSolutionError("no two detections match the separation of two catalog stars near the prior")
    if len(a) > MAX_HYPOTHESES:
        keep = np.argsort(mismatch[ok])[:MAX_HYPOTHESES]
        a, b = a[keep], b[keep]
    # corrections C with  d ≈ C @ predicted  (camera frame), so the attitude is C @ A0
    correction = _triad(dets[det_idx[a]], dets[det_idx[b]], predicted[star_idx[a]], predicted[star_idx[b]])
    angle = np.arccos(np.clip((np.trace(correction, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))
    plausible = angle <= n * np.hypot(np.sqrt(2.0) * sigma_p, sigma_roll) + 10 * radius_rad
    a, b, correction = a[plausible], b[plausible], correction[plausible]
    if not len(a):
        raise NoSolutionError("every star-pair hypothesis lies outside the prior attitude region")
    score = np.zeros(len(a), dtype=np.int64)
    cos_radius = np.cos(radius_rad)
    for start in range(0, len(a), 1000):
        moved = np.einsum("hij,sj->hsi", correction[start:start + 1000], predicted)  # (h, S, 3)
        near = (moved @ dets.T) >= cos_radius  # (h, S, N)
        score[start:start + 1000] = near.any(axis=2).sum(axis=1)
    best = int(np.argmax(score))
    # expected chance hypotheses (module docstring)
    omega = camera.width_px * camera.height_px * pixel**2
    q1 = np.minimum(1.0, np.pi * region**2 / omega)
    sep_pred = _angle(predicted[:, None, :], predicted[None, :, :])
    tol_pairs = options.pattern_n_sigma * np.sqrt(2.0) * sigma_dir + options.fov_tolerance_frac * sep_pred
    q2 = np.minimum(1.0, np.minimum(2.0 * region[None, :], 2.0 * np.pi * sep_pred) * 2.0 * tol_pairs / omega)
    q2 = np.minimum(q2, q1[None, :])
    np.fill_diagonal(q2, 0.0)
    n_det = len(detections)
    expected_chance = float(n_det * (n_det - 1) / 2.0 * (q1[:, None] * q2).sum())
    order = np.argsort(-score, kind="stable")
    for h in order[: 20]:
        if score[h] < options.min_stars:
            break
        matrix = correction[h] @ prior_matrix
        anchors = np.array([det_idx[a[h]], det_idx[b[h]]])
        result = verify_candidate(matrix, 1.0, anchors, stars.directions_icrf[[star_idx[a[h]], star_idx[b[h]]]],
                                  detections, catalog, camera, epoch_jyear, camera_prior, options, expected_chance,
                                  method, options.max_chance_probability_tracking, blended)
        if result is not None:
            log.info("tracking: solved with %d stars (chance probability %.2g, %d hypotheses)",
                     result.fit.n_stars, result.chance_probability, len(a))
            return result
    raise NoSolutionError(f"tracking: best hypothesis matches {int(score[best])} stars, not enough to rule out a "
                          f"chance match (threshold {options.max_chance_probability_tracking:g})")
