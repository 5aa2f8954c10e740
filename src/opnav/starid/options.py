"""Options of star identification (one docstring per field, units in the words)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

from opnav.starid.cache import DEFAULT_DB_DIR

MODES = ("auto", "lost_in_space", "tracking")
DISTORTION_FITS = ("none", "k1", "k1k2")


@dataclass(frozen=True)
class StarIdOptions:
    """How :func:`opnav.starid.identify_stars` works. Defaults suit a calibrated NAVCAM or star camera."""

    mode: str = "auto"
    """``lost_in_space``, ``tracking`` (needs a prior), or ``auto`` (tracking when a prior is given, else lost in space)."""
    catalog: str | Path = "hipparcos"
    """``hipparcos``, ``gaia`` or a table-catalog path (opnav.catalog.load_catalog)."""
    mag_limit: float | None = None
    """Faintest catalog magnitude of the verification (and, when given, of the pattern stars); None: the depth
    at which the catalog holds, per field on average, as many stars as the frame has usable detections (25 to
    60, at most mag 8.0; opnav.starid.resources.default_mag_limit), or every star of a table catalog."""
    epoch_utc: str | None = None
    """Image epoch, UTC ISO; proper motion is carried to it. None: J2000.0, logged at WARNING."""
    centroid_sigma_px: float = 0.3
    """1-σ centroid error per axis, pixels, for detections without ``sigma_x_px``/``sigma_y_px``."""
    centroid_sigma_floor_px: float = 0.01
    """Systematic centroid error per axis, pixels, added in quadrature to every detection's σ: pixel-phase bias
    of PSF fits on a sampled PSF and PSF-model error, which no photon-noise σ includes (0.01 px makes the reported σ match the scatter on opnav.simulate frames within 5 %, benchmarks/bench_starid.py).
    Without it the brightest stars, with photon-noise σ of a few millipixels, would dominate the fit and the
    reported σ would be too small."""
    catalog_sigma_arcsec: float = 0.05
    """1-σ catalog position error per axis at the image epoch, arcsec (added in quadrature to the centroid σ)."""
    match_n_sigma: float = 4.0
    """Match tolerance in σ: a detection pairs with a projected star within n·√(σ_det² + σ_model² + σ_sys²)
    (centroid σ, the predicted position's σ from the fitted camera, the systematic σ; opnav.starid.verify)."""
    model_sigma_px: float = 0.25
    """Systematic error per axis assumed before the refit (centroid bias, the camera model's own error), pixels;
    after it, the value the residuals need (χ² = degrees of freedom) is used."""
    pattern_n_sigma: float = 4.0
    """Tolerance of pattern edge ratios and scale in units of their propagated σ."""
    fov_tolerance_frac: float = 0.01
    """Relative error allowed on the camera's focal length (its field of view): the search looks for patterns
    whose size fits any focal length in [f/(1 + t), f·(1 + t)] and the refit takes f with a prior of that σ.
    0.002 suits a calibrated camera; 0.05 a lens whose field of view is known to 5 %."""
    fov_search_deg: tuple[float, float] | None = None
    """Horizontal field-of-view range to search, degrees, when the camera's is unknown (the camera then gives
    the image size, principal point and any known distortion; its focal length is ignored): the plate scale is
    estimated from the first verified pattern and refitted without prior."""
    fit_distortion: str = "k1k2"
    """Radial distortion refitted from the matched stars: ``none`` (the camera's held), ``k1``, or ``k1k2``
    (k₂ as well once ``min_stars_k2`` stars match)."""
    distortion_prior_k1: float = 0.5
    """1-σ prior of the radial distortion k₁ about the camera's (OpenCV's dimensionless coefficient of r², r in
    units of the focal length; opnav.camera.BrownConrady), and of k₂ in the same units of r⁴. At the corner of a
    field the displacement is k₁ρ_c² of the corner distance: 0.5 allows 5 % for a 28° field, 1.2 % for 14°,
    0.2 % for 5° (wide lenses distort more). It sets how far from the pattern stars are matched before the
    refit, and widens the window of plate scales searched by k₁ρ_c²."""
    min_stars_k2: int = 20
    """Fewest matched stars before k₂ joins the refit."""
    fit_principal_point: bool = False
    """Refit the principal point too (degenerate with the pointing for narrow fields: off by default)."""
    principal_point_prior_px: float | None = None
    """1-σ prior of the principal point about the camera's, pixels; None: 2 % of the image diagonal."""
    max_refit_iterations: int = 6
    """Match–refit rounds of the verification before the pairs must have settled."""
    blend_radius_px: float = 4.0
    """Catalog stars closer than this to another (in the catalog given, to its full depth; pixels at the nominal
    plate scale) are one blurred object for a detector with a PSF of σ ≈ 1–1.5 px: their centroid lies between
    them. Such a star still matches and counts for the verification but leaves the attitude and camera fit (and
    the stars table) when its neighbour can pull the centroid by more than ``blend_pull_px``
    (opnav.starid.resources.blended_stars). 0 = no blend test."""
    blend_pull_px: float = 0.05
    """Largest pull of a neighbour on a star's centroid, pixels, that the fit accepts: separation ×
    F_neighbour / (F_star + F_neighbour), the flux ratio from the catalog magnitudes (the centre of light of the
    pair; an upper bound for a fitted PSF)."""
    verify_detections_per_star: float = 2.0
    """The brightest max(min_verify_detections, this × catalog stars in the image) detections take part in the
    verification (the brightness order only: no magnitude calibration)."""
    min_verify_detections: int = 20
    """At least this many detections (and the pattern's) take part in the verification."""
    max_pattern_detections: int = 20
    """Patterns are formed from the brightest this many detections, level by level (opnav.starid.lost_in_space
    LEVELS): the 4 brightest first (one pattern), then up to 5, 6, 8, 10, 12, 16 and this many
    (C(20, 4) = 4845 patterns in all)."""
    max_candidates: int = 400
    """At most this many hash hits per trial plate scale (opnav.starid.lost_in_space: one for a calibrated
    camera, more for a field of view known to a few per cent or unknown) are verified before giving up."""
    max_chance_probability: float = 1e-5
    """Lost-in-space acceptance threshold on the chance-match probability (opnav.starid.verify)."""
    mirrored_search: bool = True
    """When no lost-in-space solution verifies, search the frame mirrored left–right as well (a camera behind a
    mirror or a diagonal, a readout or a file flipped): a solution found so is returned with ``Attitude.mirrored``
    (its attitude and fitted camera are those of the frame mirrored back, x → W − x) and is accepted only below
    half of ``max_chance_probability`` (the two searches together stay below 1.5 times it). Only for a camera
    whose principal point lies on the image's middle column and whose distortion is radial (the mirror image of
    such a camera is itself)."""
    max_chance_probability_tracking: float = 1e-4
    """Tracking acceptance threshold: the prior already rules out all but a small region of attitudes, and a
    narrow field (LORRI: three stars) cannot reach the lost-in-space threshold."""
    min_stars: int = 3
    """Fewest matched stars for any solution."""
    outlier_k_sigma: float | None = 4.0
    """Final fit rejects stars whose residual exceeds this many σ, then re-solves once (None: no rejection)."""
    wahba_method: str = "svd"
    """Wahba solver: ``svd`` or ``q-method``."""
    prior_radec_roll_deg: tuple[float, float, float] | None = None
    """A-priori boresight RA, Dec and roll, degrees (opnav.attitude convention)."""
    prior_sigma_deg: float = 0.1
    """1-σ a-priori pointing error per axis, degrees."""
    prior_roll_sigma_deg: float | None = None
    """1-σ a-priori roll error, degrees; None: max(3 × prior_sigma_deg, 1°)."""
    prior_n_sigma: float = 3.0
    """Tracking searches ± this many prior σ."""
    database_fov_range_deg: tuple[float, float] | None = None
    """Narrow-side field-of-view range of the pattern database, degrees; None: the standard ranges
    (opnav.starid.cache: 1–3, 3–9, 9–27, 27–81°) that the camera's window of fields touches."""
    database_mag_limit: float | None = None
    """Faintest magnitude of the pattern stars; None: ``mag_limit`` when given, else the range's default
    (opnav.starid.cache.default_database_mag_limit)."""
    database_dir: Path = DEFAULT_DB_DIR
    """Where pattern databases are cached."""
    catalog_dir: Path = Path("resources/catalogs")
    """Where parsed catalogs are cached."""
    exclude_extended: bool = True
    """Lost in space forms patterns from the detections not flagged ``extended`` (planet and moon disks) first,
    and from all of them only when those find no solution (on star-tracker frames saturated or defocused stars
    are flagged too). False: from all at once. Every detection takes part in the verification."""

    def __hash__(self) -> int:
        """The hash of the fields, computed once per object: every solve looks its options up in a few memos
        (opnav.starid.verify.camera_prior, resources), and hashing 36 fields with two paths costs tens of µs.
        Not pickled (string hashes differ between processes)."""
        cached = self.__dict__.get("_hash")
        if cached is None:
            cached = hash(tuple(getattr(self, f.name) for f in fields(self)))
            object.__setattr__(self, "_hash", cached)
        return cached

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "_hash"}
