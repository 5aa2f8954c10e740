"""Options of star identification (one docstring per field, units in the words)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from opnav.starid.database import DEFAULT_DB_DIR

MODES = ("auto", "lost_in_space", "tracking")


@dataclass(frozen=True)
class StarIdOptions:
    """How :func:`opnav.starid.identify_stars` works. Defaults suit a calibrated NAVCAM or star camera."""

    mode: str = "auto"
    """``lost_in_space``, ``tracking`` (needs a prior), or ``auto`` (tracking when a prior is given, else lost in space)."""
    catalog: str | Path = "hipparcos"
    """``hipparcos``, ``gaia`` or a table-catalog path (opnav.catalog.load_catalog)."""
    mag_limit: float | None = None
    """Faintest catalog magnitude used (patterns and verification); None: from the field of view (about 25
    catalog stars per field on average, at most 8.0), or every star of a table catalog."""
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
    """Match radius in units of the largest direction σ: a detection pairs with a projected star within it."""
    min_match_radius_px: float = 0.5
    """Smallest match radius, pixels (guards against optimistic centroid σ)."""
    pattern_n_sigma: float = 4.0
    """Tolerance of pattern edge ratios and scale in units of their propagated σ."""
    fov_tolerance_frac: float = 0.002
    """Relative error allowed on the camera's plate scale (focal length) when comparing pattern sizes."""
    max_pattern_detections: int = 20
    """Patterns are formed from the brightest this many detections, level by level (opnav.starid.lost_in_space
    LEVELS): the 4 brightest first (one pattern), then up to 5, 6, 8, 10, 12, 16 and this many
    (C(20, 4) = 4845 patterns in all)."""
    max_candidates: int = 400
    """At most this many hash hits are verified before giving up."""
    max_chance_probability: float = 1e-5
    """Lost-in-space acceptance threshold on the chance-match probability (opnav.starid.verify)."""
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
    """Narrow-side field-of-view range of the pattern database, degrees; None: 0.8–1.25 × the camera's."""
    database_dir: Path = DEFAULT_DB_DIR
    """Where pattern databases are cached."""
    catalog_dir: Path = Path("resources/catalogs")
    """Where parsed catalogs are cached."""
    exclude_extended: bool = True
    """Leave detections flagged ``extended`` (planet and moon disks) out of star identification."""
