"""Options of the image stage (detection and centroiding), one documented field each.

Units are in the field names and docstrings: ``_px`` pixels, ``_dn`` data
numbers (the image's own units, after BSCALE/BZERO), ``_sigma`` multiples of
the local background noise. Defaults suit a NAVCAM frame with a PSF of
σ ≈ 0.7–2 px (LORRI 4×4 binned, a 5° wide-angle camera) and 10⁴–10⁶ pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Literal, Mapping

from opnav.errors import InputError

CENTROID_METHODS = ("gauss", "com")
STAR_ID_MAX_OBJECTS = 100
"""Objects :meth:`DetectionOptions.star_id` keeps: lost-in-space patterns use the 20 brightest and the
verification compares with the catalog stars of the field (about 25 on average at the automatic magnitude
limit, opnav.starid), so a hundred covers a field several times over and a few spurious objects besides."""
STAR_ID_EXTENDED_SIGMA_PX = 8.0
"""Fitted σ above which :meth:`DetectionOptions.star_id` calls an object extended, px. The default (twice the
frame's PSF) suits NAVCAM frames with planets, but on star-tracker optics the brightest stars bloom, trail
or blur towards the corners to several PSF widths and would be lost to star ID; no star image is wider
than σ = 8 px (FWHM 19 px), a disk or a cloud is."""
BLEED_AXES = ("row", "column", "none")


@dataclass(frozen=True)
class DetectionOptions:
    """How :func:`opnav.image.detect` finds objects and measures their centroids."""

    threshold_sigma: float = 5.0
    """Detection threshold on the matched-filtered image, in multiples of the filtered background
    noise. 5 keeps false detections from noise below ~0.1 per 10⁶ px frame."""

    min_area_px: int = 3
    """Fewest connected pixels above threshold (in the filtered image) for an object. A hot pixel
    smoothed by the 1-px filter covers ~5 px, so hot pixels are caught by the sharpness test,
    not by this limit; 3 rejects single noise spikes."""

    filter_sigma_px: float = 1.0
    """σ of the Gaussian matched filter applied before thresholding, px (0 = no filter). Close to
    the PSF σ it maximises the detection SNR of faint stars."""

    mesh_px: int = 64
    """Size of the background mesh cell, px. Large against a star (≥ 10 PSF widths) and a planet's
    disk so they do not bias the sigma-clipped level, small against the sky's curvature: a planet's
    glow that falls off over less than ~2 cells needs a smaller mesh (e.g. 32)."""

    mesh_filter: int = 1
    """Size of the median filter applied to the mesh of background cells (cells), about the mesh's
    best-fit plane (SExtractor's BACK_FILTERSIZE). 3 removes a cell raised by a large bright object,
    but also flattens the peak of a planet's glow, hence off (1) by default."""

    clip_sigma: float = 3.0
    """Sigma-clipping limit of the per-cell background statistics."""

    centroid: Literal["gauss", "com"] = "gauss"
    """``gauss``: pixel-integrated 2-D Gaussian fit (weighted least squares, Gauss–Newton); ``com``:
    the paper's brightness-weighted centre of mass over the object's pixels."""

    saturation_dn: float | None = None
    """Full-well / ADC saturation level, DN. Pixels at or above it (less 3 σ of the background noise,
    since a full pixel reads low by its read noise) are flagged ``saturated``; with
    ``saturation_aware`` the Gaussian fit leaves them (and the bleed trail) out. None = no pixel
    is treated as saturated."""

    saturation_aware: bool = True
    """Exclude saturated pixels and the charge-bleed rows/columns from the Gaussian fit, so the PSF
    wings give the centre (only with ``centroid='gauss'`` and a ``saturation_dn``)."""

    bleed_axis: Literal["row", "column", "none"] = "row"
    """Direction charge bleeds from a saturated core: ``row`` = along image rows (x; the paper's
    LORRI frames bleed to the right of Pluto), ``column`` = along columns (y; most CCDs)."""

    bleed_margin_px: int = 2
    """Pixels beyond each end of a saturated run, along the bleed axis, also left out of the fit,
    px: the trail ends in a partly filled pixel, and spilled charge must not pull the centre."""

    gain_e_per_dn: float | None = None
    """Detector gain, electrons per DN, for the photon-noise part of the pixel variance. None =
    unknown: the variance is the background noise alone and the covariance is scaled by the
    reduced χ² of the fit, so the reported σ stays honest for bright stars."""

    psf_sigma_px: float | None = None
    """First guess of the PSF σ, px. None = the median second-moment width of the frame's
    unsaturated point sources."""

    fit_radius_px: int | None = None
    """Half-size of the square stamp fitted around each star, px. None = ceil(3·PSF σ), 3 to 10."""

    max_iterations: int = 12
    """Gauss–Newton iterations of the PSF fit; converged fits stop earlier (step < 1e-4 px)."""

    deblend: bool = True
    """Split a connected object into several when it holds several significant peaks."""

    deblend_contrast: float = 0.05
    """A secondary peak is separate only if the dip between it and a brighter peak is at least
    this fraction of the secondary's height (SExtractor's DEBLEND_MINCONT spirit)."""

    deblend_nsigma: float = 5.0
    """... and at least this many filtered-noise σ deep, so noise bumps on a disk or a saturated
    plateau do not split it."""

    max_sharpness: float = 0.85
    """Hot-pixel / cosmic-ray test: an object whose peak pixel exceeds both neighbours along a row
    or along a column by more than this fraction of the peak (after allowing 1 σ of noise) is
    sharper than any PSF with σ ≥ 0.5 px and is flagged, not passed on as a star."""

    keep_flagged: bool = False
    """Keep hot pixels and cosmic rays in the table (``flag`` column) instead of dropping them
    (their count is logged either way). Star ID must then filter on ``flag == 'ok'``."""

    extended_sigma_px: float | None = None
    """An object whose second-moment width exceeds this, px, is a resolved disk: flagged
    ``extended`` and centroided by its centre of brightness. None = 2 × the PSF σ."""

    min_snr: float = 3.0
    """Objects whose measured flux SNR is below this are dropped (count logged). A point source
    detected at ``threshold_sigma`` = 5 measures SNR ≳ 5; far lower values are background structure
    (a glow the mesh cannot follow) or failed fits."""

    max_objects: int = 5000
    """Most objects measured and returned: the brightest by summed background-subtracted signal, ranked
    before any fit (hot pixels, cosmic rays and objects below ``min_snr`` never count), so the fainter are
    never fitted; their number is logged. :meth:`star_id` keeps 100."""

    def __post_init__(self) -> None:
        problems = []
        if self.centroid not in CENTROID_METHODS:
            problems.append(f"centroid must be one of {CENTROID_METHODS}, not {self.centroid!r}")
        if self.bleed_axis not in BLEED_AXES:
            problems.append(f"bleed_axis must be one of {BLEED_AXES}, not {self.bleed_axis!r}")
        for name in ("threshold_sigma", "clip_sigma", "deblend_nsigma"):
            if not getattr(self, name) > 0:
                problems.append(f"{name} must be > 0")
        if self.mesh_px < 8:
            problems.append("mesh_px must be >= 8")
        if self.min_area_px < 1 or self.mesh_filter < 1 or self.max_iterations < 1 or self.max_objects < 1:
            problems.append("min_area_px, mesh_filter, max_iterations and max_objects must be >= 1")
        if self.min_snr < 0:
            problems.append("min_snr must be >= 0")
        if self.filter_sigma_px < 0 or self.bleed_margin_px < 0:
            problems.append("filter_sigma_px and bleed_margin_px must be >= 0")
        for name in ("saturation_dn", "gain_e_per_dn", "psf_sigma_px", "extended_sigma_px"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                problems.append(f"{name} must be > 0 or null")
        if self.fit_radius_px is not None and not 2 <= self.fit_radius_px <= 30:
            problems.append("fit_radius_px must be 2..30 or null")
        if not 0 < self.max_sharpness < 1 or not 0 <= self.deblend_contrast < 1:
            problems.append("max_sharpness must be in (0, 1) and deblend_contrast in [0, 1)")
        if problems:
            raise InputError("detection options: " + "; ".join(problems))

    @classmethod
    def star_id(cls, **changes: Any) -> DetectionOptions:
        """The detection star identification asks for (docs/image.md, "Detection for star ID").

        The ``STAR_ID_MAX_OBJECTS`` brightest objects that can be stars (hot pixels and cosmic
        rays never count; objects below ``min_snr`` neither), ranked by their summed signal before
        any fit, so the Gaussian fit runs on those only; ``extended`` only above
        ``STAR_ID_EXTENDED_SIGMA_PX``; saturated stars fitted over all their pixels
        (``saturation_aware`` off: a clipped core is symmetric about the star, so its centre is
        unbiased, while the wings alone of an 8-bit camera's star are few, gamma-encoded pixels);
        every other field at its default. Keyword ``changes`` replace fields (e.g. ``saturation_dn``).

        Measured on the 28 real frames of ../shared/realframes with the files' top code as
        ``saturation_dn`` (as ``opnav starid`` detects a frame): the catalog residual RMS after the
        camera refit is within 0.08 px of the fits without any saturation level on every frame (0.80
        vs 0.78 px on granasat pleyades_8sec, 73 of its 100 objects saturated), where wing-only fits gave
        1.01–1.15 px there (bleed trail along columns, or none) and, with the default trail along rows,
        left that frame unsolved (tests/test_starid_realframes.py).
        """
        return cls(**{"max_objects": STAR_ID_MAX_OBJECTS, "extended_sigma_px": STAR_ID_EXTENDED_SIGMA_PX,
                      "saturation_aware": False, **changes})

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any] | None, source: str = "detection options") -> DetectionOptions:
        """Options from a config block (e.g. an image set's ``detection:``); unknown keys are an error."""
        mapping = dict(mapping or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(mapping) - known)
        if unknown:
            raise InputError(f"{source}: unknown detection option(s) {unknown}; known: {sorted(known)}")
        try:
            return cls(**mapping)
        except TypeError as error:
            raise InputError(f"{source}: {error}") from None
