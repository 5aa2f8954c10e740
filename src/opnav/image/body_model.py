"""What the Gaussian fit of :func:`opnav.image.detect` measures on a small shaded sphere: the fit's own phase offset.

A lit sphere smaller than the PSF (radius R ≲ PSF σ) is fitted by ``detect`` as a point source. The fit's
centre equals the image's brightness centroid (the analytic phase offset of :mod:`opnav.phase`) only to first
order in R/σ: the blurred crescent is skewed along the Sun's direction, and a circular Gaussian fitted by
weighted least squares puts its centre where the skewed profile is weighted most, not at its first moment.
When the core is saturated and left out (with its bleed trail), the fit sees only the wings, where the skew
weighs most. Measured on the aster_cruise_synth frames (benchmarks/bench_target_sigma.py): for the saturated
Earth crescent (R = 0.42–0.54 px, phase 105–117°, PSF σ 0.7 px) the fit sits 0.010–0.014 px from the
brightness centroid, 4–8 × the fit's photon-noise σ; for a saturated point source of the same flux 0.001 px.

The model here is the forward model of that measurement (the "template" approach of optical navigation centre
finding: Owen 2011, AAS 11-215, §"centre finding"; Gaskell et al. 2008 for the rendering of the predicted
body): the expected, noise-free image of the sphere (orthographic, Lambert or Lommel–Seeliger shading, the
Gaussian PSF integrated over each pixel); the detector's full well with charge spilling along the bleed axis
(opnav.simulate.detector.bleed, half each way: a CCD's blooming, Janesick 2001, Scientific CCDs); the same
excluded pixels (saturated, bleed trail and ``bleed_margin_px`` beyond its ends) and the same fit
(:func:`opnav.image.centroid.fit_gaussians`, weighted with the gain as ``detect`` weights). The offset of the
fitted centre from the figure centre, evaluated at the body's sub-pixel position, is to be SUBTRACTED from the
measured centroid; it replaces the analytic first-moment correction for a saturated body centroided by the fit
(:func:`fit_phase_correction_px`, called by the navigation's phase correction), and its spread over the
unknown total flux is the correction's σ.

Pixels: opnav's convention (x right, y down, pixel centres at +0.5); the Sun's direction is given in the image
plane as a unit 2-vector in (x, y); units DN above the background.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import cv2
import numpy as np
import pandas as pd
from scipy.special import erf

from opnav.errors import InputError
from opnav.image.centroid import fit_gaussians
from opnav.image.detect import SATURATION_NOISE_MARGIN, saturated_flux_guess_factor
from opnav.simulate.detector import bleed

log = logging.getLogger(__name__)

REQUIRED_COLUMNS = frozenset({"det_id", "x_px", "y_px", "sigma_x_px", "sigma_y_px", "flux", "peak", "npix", "snr",
                              "saturated", "flag", "centroid_method", "psf_sigma_px"})
"""Detections columns :func:`fit_phase_correction_px` needs (a table of given centroids lacks them: None); it
also uses ``n_saturated`` when present (tables written before that column: every few trial fluxes)."""

SAMPLES_PER_RADIUS = 48
"""Disk samples per radius along each axis: the sampled limb and terminator move the first moment by
≤ 2·10⁻³ R at phases 20–135° (1.5·10⁻³ R for the Lambert crescent at 135°; tests/test_image_body_model.py)."""
FLUX_RATIO_GRID = tuple(np.round(np.linspace(0.70, 1.0, 21), 3))
"""Fractions of a saturated body's total flux that its Gaussian wing fit may recover, 1.5 % apart: the trial total
fluxes of :func:`fit_phase_correction_px` are the measured one over these (the model's own fitted/true flux on
the aster_cruise_synth Earth crescents: 0.75–0.95, jumping as pixels saturate; one more saturated pixel every
~1.5 % of flux)."""
N_SATURATED_TOLERANCE = 1
"""Trial fluxes whose model saturates within this many pixels of the detection's ``n_saturated`` are fitted
(a pixel within the read noise of the full well may count either way)."""
MAX_TRIALS = 6
"""Most trial fluxes fitted at each implied figure centre (evenly picked among those chosen)."""
SEARCH_OFFSETS_PX = tuple((dx, dy) for dx in (-0.015, 0.0, 0.015) for dy in (-0.015, 0.0, 0.015))
"""Offsets from the analytic figure centre where :func:`fit_phase_correction_px` looks for saturation patterns,
px (the fit's offset differs from the analytic one by up to ~0.02 px on the aster frames)."""
SEARCH_TRIALS = 2
"""Trial fluxes fitted at each of those offsets (the lowest and highest that match ``n_saturated``)."""
IMPLIED_ROUNDING_PX = 0.002
"""Implied figure centres closer than this (px) are one candidate."""
SAMPLES_PER_RADIUS_FIT = 24
"""Disk samples per radius of the model images of :func:`fit_phase_correction_px`: 1.5 ms each (48: 4 ms); the
sampling moves their first moment by ≤ 3·10⁻³ R (3·10⁻⁴ px measured at R 0.44 px, phase 109°)."""
STAMP_HALF_PX = 10
"""Half-size of the model stamp beyond the disk, px (the PSF wings and a bleed trail of a few tens of full
wells stay inside; longer trails are clipped at the stamp edge, as an edge of the detector would)."""


@dataclass(frozen=True)
class FittedOffset:
    """Where the fit puts a small shaded sphere, relative to its figure centre (px, x right, y down)."""

    dx_px: float
    """Fitted centre x − figure centre x, px: SUBTRACT it from a measured centroid to get the figure centre."""
    dy_px: float
    """Fitted centre y − figure centre y, px."""
    first_moment_dx_px: float
    """The model image's brightness centroid x − figure centre x, px (the analytic phase offset, opnav.phase)."""
    first_moment_dy_px: float
    """Same in y, px."""
    saturated_px: int
    """Model pixels counted saturated (after bleeding)."""
    fitted_flux_dn: float
    """Total flux the fit gives on the model image, DN (below the model's own on a saturated crescent: the
    Gaussian fitted to the wings of a broader, skewed profile)."""
    fitted_flux_sigma_dn: float
    """The fit's 1-σ flux uncertainty on that image (the noise the weights describe), DN."""


def shaded_disk_samples(radius_px: float, phase_angle_rad: float, sun_xy: tuple[float, float],
                        scattering: str = "lambert",
                        samples_per_radius: int = SAMPLES_PER_RADIUS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample offsets (dx, dy) px from the figure centre and radiances of the lit, visible disk of a sphere.

    Orthographic projection (distant observer). In the disk's own axes (a towards the Sun's projected
    direction ``sun_xy``, c across it, in units of R) the surface normal is n = (a, c, √(1 − a² − c²)) and the
    Sun lies at s = (sin α, 0, cos α): cos i = a sin α + cos e cos α, cos e = n_z; radiance cos i (Lambert)
    or cos i / (cos i + cos e) (Lommel–Seeliger), as opnav.simulate.photometry.disk_stamp.
    """
    if scattering not in ("lambert", "lommel_seeliger"):
        raise InputError(f"scattering law {scattering!r} unknown; use lambert or lommel_seeliger")
    ux, uy = (float(v) for v in sun_xy)
    norm = math.hypot(ux, uy)
    if not (radius_px > 0 and norm > 0):
        raise InputError("shaded disk: the radius and the Sun's image direction must be non-zero")
    ux, uy = ux / norm, uy / norm
    n = int(samples_per_radius)
    grid = (np.arange(-n, n) + 0.5) / n
    a, c = np.meshgrid(grid, grid)
    a, c = a.ravel(), c.ravel()
    inside = a * a + c * c < 1.0
    a, c = a[inside], c[inside]
    cos_e = np.sqrt(1.0 - a * a - c * c)
    cos_i = a * math.sin(phase_angle_rad) + cos_e * math.cos(phase_angle_rad)
    lit = cos_i > 0
    a, c, cos_e, cos_i = a[lit], c[lit], cos_e[lit], cos_i[lit]
    radiance = cos_i if scattering == "lambert" else cos_i / (cos_i + cos_e)
    # image axes: a along (ux, uy), c along (−uy, ux)
    return radius_px * (a * ux - c * uy), radius_px * (a * uy + c * ux), radiance


@dataclass(frozen=True)
class DetectorModel:
    """What the fit of a saturated body sees of the detector (DN above the background; DetectionOptions' names)."""

    saturation_dn: float | None
    """Full-well level above the background, DN (None: nothing saturates)."""
    bleed_axis: str = "column"
    bleed_margin_px: int = 2
    gain_e_per_dn: float | None = None
    noise_dn: float = 1.0
    """Background noise σ per pixel, DN (the weights of the faint wings and detect's 3 σ saturation margin)."""
    fit_radius_px: int | None = None
    """Pixels beyond the object fitted (None: ceil(3 σ_psf), 3 to 10, as ``detect``)."""
    threshold_sigma: float = 5.0
    """Pixels above this many noise σ make a centre of mass (detect thresholds the filtered image; the wings
    between the two thresholds hold ~10⁻⁴ of a saturated body's flux)."""


@dataclass(frozen=True)
class BodyImageModel:
    """The noise-free image of a shaded sphere at unit total flux (:func:`body_image_model`)."""

    unit: np.ndarray
    """[row, col] pixel values summing to 1."""
    row0: int
    col0: int
    x_fig: float
    y_fig: float
    psf_sigma_px: float
    first_dx_px: float
    """Brightness centroid − figure centre, px."""
    first_dy_px: float

    def saturated(self, flux_dn: float, detector: DetectorModel) -> tuple[np.ndarray, np.ndarray]:
        """(model image at ``flux_dn`` after blooming, pixels detect counts saturated) (cheap: no fit)."""
        model = self.unit * flux_dn
        if detector.saturation_dn is None or model.max() < detector.saturation_dn:
            return model, np.zeros(model.shape, dtype=bool)
        bleed(model, detector.saturation_dn, detector.bleed_axis, "both")  # half each way, in place
        return model, model >= detector.saturation_dn - SATURATION_NOISE_MARGIN * detector.noise_dn

    def fit(self, flux_dn: float, detector: DetectorModel, method: str = "gauss",
            bled: tuple[np.ndarray, np.ndarray] | None = None) -> FittedOffset | None:
        """What ``detect`` measures on the model image at ``flux_dn``: its Gaussian fit with detect's exclusions
        (``gauss``), or the centre of mass of the pixels above ``threshold_sigma`` × noise (``com``, and
        ``brightness``, detect's centroid of an extended object); None when the fit fails. ``bled``: what
        :meth:`saturated` returned for this flux (computed when None)."""
        model, saturated = bled if bled is not None else self.saturated(flux_dn, detector)
        if method in ("com", "brightness"):
            rows, cols = np.nonzero(model > detector.threshold_sigma * detector.noise_dn)
            values = model[rows, cols]
            total = float(values.sum())
            sigma_total = math.sqrt(rows.size * detector.noise_dn ** 2
                                    + (total / detector.gain_e_per_dn if detector.gain_e_per_dn else 0.0))
            return FittedOffset(self.col0 + 0.5 + float((cols * values).sum()) / total - self.x_fig,
                                self.row0 + 0.5 + float((rows * values).sum()) / total - self.y_fig, self.first_dx_px,
                                self.first_dy_px, int(saturated.sum()), total, sigma_total)
        usable = ~_dilate_along(saturated, detector.bleed_axis, detector.bleed_margin_px) if saturated.any() else \
            np.ones(model.shape, dtype=bool)
        radius_fit = detector.fit_radius_px or int(np.clip(math.ceil(3 * self.psf_sigma_px), 3, 10))
        seen = np.argwhere(model > 3.0 * detector.noise_dn)
        (r_lo, c_lo), (r_hi, c_hi) = seen.min(axis=0), seen.max(axis=0)
        r_lo, c_lo = max(r_lo - radius_fit, 0), max(c_lo - radius_fit, 0)
        r_hi, c_hi = min(r_hi + radius_fit + 1, model.shape[0]), min(c_hi + radius_fit + 1, model.shape[1])
        stamp, valid = model[r_lo:r_hi, c_lo:c_hi], usable[r_lo:r_hi, c_lo:c_hi]
        rows, cols = np.nonzero(valid & (stamp > 0))
        if rows.size == 0:
            return None
        weights = stamp[rows, cols]
        x0 = self.col0 + c_lo + 0.5 + float((cols * weights).sum() / weights.sum())
        y0 = self.row0 + r_lo + 0.5 + float((rows * weights).sum() / weights.sum())
        summed = float(model[model > detector.threshold_sigma * detector.noise_dn].sum())  # detect's first guess
        flux0 = summed * (saturated_flux_guess_factor(detector.bleed_axis) if saturated.any() else 1.0)
        fit = fit_gaussians(stamp[None], valid[None], np.full((1,) + stamp.shape, detector.noise_dn ** 2),
                            np.array([self.row0 + r_lo]), np.array([self.col0 + c_lo]), np.array([[x0]]),
                            np.array([[y0]]), np.array([[flux0]]), np.array([self.psf_sigma_px]),
                            gain_e_per_dn=detector.gain_e_per_dn)
        if not fit.ok[0]:
            return None
        return FittedOffset(float(fit.x_px[0, 0]) - self.x_fig, float(fit.y_px[0, 0]) - self.y_fig, self.first_dx_px,
                            self.first_dy_px, int(saturated.sum()), float(fit.flux[0, 0]),
                            float(fit.sigma_flux[0, 0]))


def body_image_model(radius_px: float, phase_angle_rad: float, sun_xy: tuple[float, float], psf_sigma_px: float,
                     at_px: tuple[float, float], scattering: str = "lambert",
                     samples_per_radius: int = SAMPLES_PER_RADIUS) -> BodyImageModel:
    """The shaded sphere with its figure centre at ``at_px`` blurred by the pixel-integrated Gaussian PSF.

    ``radius_px``: apparent radius, px; ``phase_angle_rad``: Sun–body–observer angle; ``sun_xy``: the Sun's
    projected direction in the image (x, y; any length); ``psf_sigma_px``: the frame's PSF σ, px; the
    position's sub-pixel phase decides which pixels saturate.
    """
    if not psf_sigma_px > 0:
        raise InputError("body image model: the PSF sigma must be positive")
    x_fig, y_fig = float(at_px[0]), float(at_px[1])
    dx, dy, radiance = shaded_disk_samples(radius_px, phase_angle_rad, sun_xy, scattering, samples_per_radius)
    half = int(math.ceil(radius_px + 5 * psf_sigma_px)) + STAMP_HALF_PX
    col0, row0 = int(math.floor(x_fig)) - half, int(math.floor(y_fig)) - half
    edges = np.arange(2 * half + 2, dtype=float)
    scale = 1.0 / (math.sqrt(2.0) * psf_sigma_px)
    share_x = 0.5 * np.diff(erf((col0 + edges[None, :] - (x_fig + dx)[:, None]) * scale), axis=1)
    share_y = 0.5 * np.diff(erf((row0 + edges[None, :] - (y_fig + dy)[:, None]) * scale), axis=1)
    # Σ over samples of radiance · share_y ⊗ share_x, without BLAS (whose threads cost 50-100 ms on a busy machine)
    unit = np.einsum("s,si,sj->ij", radiance, share_y, share_x, optimize=False)
    unit /= unit.sum()
    return BodyImageModel(unit, row0, col0, x_fig, y_fig, float(psf_sigma_px),
                          float((dx * radiance).sum() / radiance.sum()), float((dy * radiance).sum() / radiance.sum()))


def fitted_phase_offset(radius_px: float, phase_angle_rad: float, sun_xy: tuple[float, float], flux_dn: float,
                        psf_sigma_px: float, at_px: tuple[float, float], *, scattering: str = "lambert",
                        saturation_dn: float | None = None, bleed_axis: str = "column", bleed_margin_px: int = 2,
                        gain_e_per_dn: float | None = None, noise_dn: float = 1.0,
                        fit_radius_px: int | None = None, samples_per_radius: int = SAMPLES_PER_RADIUS) -> FittedOffset:
    """Offset of ``detect``'s Gaussian-fit centre from the figure centre of a small shaded sphere (module doc).

    ``flux_dn``: total flux above the background, DN; ``at_px``: the figure centre; the others as
    :func:`body_image_model` and :class:`DetectorModel`.
    """
    if not (flux_dn > 0 and noise_dn > 0):
        raise InputError("fitted phase offset: flux and noise must be positive")
    model = body_image_model(radius_px, phase_angle_rad, sun_xy, psf_sigma_px, at_px, scattering, samples_per_radius)
    offset = model.fit(flux_dn, DetectorModel(saturation_dn, bleed_axis, bleed_margin_px, gain_e_per_dn, noise_dn,
                                              fit_radius_px))
    if offset is None:
        raise InputError("fitted phase offset: the Gaussian fit of the model image failed")
    return offset


def _dilate_along(mask: np.ndarray, axis: str, margin: int) -> np.ndarray:
    """``mask`` grown by ``margin`` px along the bleed axis (row = x, column = y; 1 px all round for none),
    as detect's exclusion of the trail's partly filled ends."""
    shape = {"row": (1, 2 * margin + 1), "column": (2 * margin + 1, 1), "none": (3, 3)}[axis]
    return cv2.dilate(mask.view(np.uint8), np.ones(shape, np.uint8)).view(bool)


def _first_index(n: int, condition) -> int:
    """Smallest i in [0, n) with ``condition(i)`` (monotone: False then True), n when none."""
    low, high = 0, n
    while low < high:
        middle = (low + high) // 2
        if condition(middle):
            high = middle
        else:
            low = middle + 1
    return low


def background_noise_dn(detections, gain_e_per_dn: float | None) -> float | None:
    """Background noise σ per pixel, DN, from a detections table's faint unsaturated point sources.

    A detection's SNR is its summed signal F over √(npix·σ_bg² + F/g) (opnav.image.components), so
    σ_bg² = (F²/SNR² − F/g)/npix; the median over the sources where the background term dominates (at least
    half of the variance). None when the table holds none.
    """
    rows = detections[(detections["centroid_method"] == "gauss") & ~detections["saturated"].astype(bool)
                      & (detections["flag"] == "ok")] if len(detections) else detections
    if len(rows) == 0:
        return None
    flux, snr, npix = (rows[c].to_numpy(float) for c in ("flux", "snr", "npix"))
    total = flux ** 2 / snr ** 2
    photon = flux / gain_e_per_dn if gain_e_per_dn else np.zeros_like(flux)
    background = (total - photon) / npix
    faint = (total - photon > 0.5 * total) & np.isfinite(background)
    return float(np.sqrt(np.median(background[faint]))) if faint.any() else None


@dataclass(frozen=True)
class FitPhaseCorrection:
    """The phase correction of a saturated body's Gaussian-fit centroid (:func:`fit_phase_correction_px`)."""

    dx_px: float
    """Correction to ADD to the measured x, px: the mean over the flux range of the model's offsets."""
    dy_px: float
    """Correction to ADD to the measured y, px."""
    sigma_px: float
    """1-σ per axis of the correction, px: the RMS spread of the model's offsets over that flux range (which
    pixels saturate, hence which wing pixels the fit sees, changes with the unknown total flux)."""


def fit_phase_correction_px(detections, det_id: int, options, radius_px: float, phase_angle_rad: float,
                            analytic_dx_px: float, analytic_dy_px: float,
                            scattering: str = "lambert") -> FitPhaseCorrection | None:
    """The phase correction of a saturated body's centroid (``detect``'s Gaussian fit, or its centre of mass when
    the fit failed or widened: ``com``, ``brightness``), or None.

    ``detections``: the frame's detections table; ``det_id``: the body's detection; ``options``: the
    DetectionOptions that made the table (gain, bleed axis and margin, PSF σ); ``radius_px``,
    ``phase_angle_rad`` and the analytic first-moment correction (``analytic_d*_px``, opnav.phase) give the
    geometry: the Sun's image direction is opposite to that correction.

    The body's total flux is not measured (the wing fit recovers 75–95 % of it), and which pixels saturate,
    hence which wing pixels the fit sees and where it puts the centre, jumps with the flux and with the
    sub-pixel position: the same measured flux can come from two saturation patterns whose fits differ by
    0.02 px. The figure centre is therefore found by inverting the forward model over both: (1) the model
    image is rendered at the figure centre the analytic correction implies; of the trial fluxes
    FLUX_RATIO_GRID (the measured flux over each), those whose saturated pixels number the detection's
    ``n_saturated`` within N_SATURATED_TOLERANCE (the nearest count when none does) are fitted (at most
    MAX_TRIALS); each fitted offset o implies a figure centre m − o (m the measured centroid); (2) the model
    runs again at each distinct implied centre p, and every trial there is weighted by the likelihood of the
    measurement given it: the measured flux against the trial's fitted flux and its σ, and the measured
    centroid against p + o with the detection's σ (a trial whose own offset does not bring it back to the
    measurement is not a solution). The correction is the weighted mean of m − o, its σ the weighted spread
    (a marginalisation over the flux and the saturation pattern). Without an ``n_saturated`` column every
    few trial fluxes are used. When no trial explains the measurement within 6 σ (a wing fit that failed
    differently, e.g. to a PSF σ far from the frame's), the model does not describe it: the analytic correction
    is returned with the RMS distance of the first step's implied centres from it as σ, logged at WARNING.

    None (keep the analytic correction) for an unsaturated body: its fit meets the first moment to < 5·10⁻⁴ px
    for R ≤ 0.8 PSF σ (tests/test_image_body_model.py) and its centre of mass is the first moment; also None
    when the correction is zero (phase 0), the PSF σ is unknown or the table lacks REQUIRED_COLUMNS. (A
    saturated centre of mass clipped at the full well and spread along its bleed trail is not the first moment:
    on the aster frames where the Earth's wing fit failed it was 0.045 px off for a propagated σ of 0.0003 px.)
    """
    if not REQUIRED_COLUMNS <= set(detections.columns) or math.hypot(analytic_dx_px, analytic_dy_px) == 0.0:
        return None
    match = detections.index[detections["det_id"].to_numpy() == int(det_id)]
    if len(match) == 0:
        return None
    row = detections.loc[match[0]]
    method = str(row["centroid_method"])
    if method not in ("gauss", "com", "brightness") or not bool(row["saturated"]):
        return None
    stars = detections[(detections["centroid_method"] == "gauss") & ~detections["saturated"].astype(bool)]
    psf = options.psf_sigma_px or (float(np.median(stars["psf_sigma_px"])) if len(stars) else None)
    if psf is None:
        return None
    noise = background_noise_dn(detections, options.gain_e_per_dn)
    if noise is None:
        log.warning("saturated body (detection %d): no faint unsaturated source gives the background noise; "
                    "1 DN assumed for the model's weights", int(det_id))
        noise = 1.0
    detector = DetectorModel(float(row["peak"]), options.bleed_axis, options.bleed_margin_px, options.gain_e_per_dn,
                             noise, options.fit_radius_px, options.threshold_sigma)
    n_saturated = int(row["n_saturated"]) if "n_saturated" in row.index and pd.notna(row["n_saturated"]) else None
    measured = np.array([float(row["x_px"]), float(row["y_px"])])
    sigma = np.array([float(row["sigma_x_px"]), float(row["sigma_y_px"])])
    flux = float(row["flux"])
    sun = (-analytic_dx_px, -analytic_dy_px)

    def trials_at(figure: np.ndarray, most: int) -> list[FittedOffset]:
        model = body_image_model(radius_px, phase_angle_rad, sun, psf, tuple(figure), scattering,
                                 SAMPLES_PER_RADIUS_FIT)
        fluxes = np.sort(flux / np.asarray(FLUX_RATIO_GRID))
        bled: dict[int, tuple[np.ndarray, np.ndarray]] = {}

        def count(i: int) -> int:  # saturated pixels at trial flux i (memoized: each costs a blooming)
            if i not in bled:
                bled[i] = model.saturated(float(fluxes[i]), detector)
            return int(bled[i][1].sum())

        if n_saturated is None:
            chosen = np.arange(0, len(fluxes), max(1, len(fluxes) // most))
        else:
            # the count grows with the flux: bisect for the trials within the tolerance, else the nearest
            low = _first_index(len(fluxes), lambda i: count(i) >= n_saturated - N_SATURATED_TOLERANCE)
            high = _first_index(len(fluxes), lambda i: count(i) > n_saturated + N_SATURATED_TOLERANCE) - 1
            if low > high:
                near = [i for i in (high, low) if 0 <= i < len(fluxes)]
                low = high = min(near, key=lambda i: abs(count(i) - n_saturated))
            chosen = np.arange(low, high + 1)
        chosen = chosen[np.unique(np.linspace(0, len(chosen) - 1, min(len(chosen), most)).round().astype(int))]
        trials = (model.fit(float(fluxes[i]), detector, method, bled.get(int(i))) for i in chosen)
        return [t for t in trials if t is not None]

    def flux_z(trial: FittedOffset) -> float:
        return (trial.fitted_flux_dn - flux) / max(trial.fitted_flux_sigma_dn, 1e-9 * flux)

    start = measured + (analytic_dx_px, analytic_dy_px)
    first = [t for dx, dy in SEARCH_OFFSETS_PX for t in trials_at(start + (dx, dy), SEARCH_TRIALS)]
    implied = {tuple(np.round((measured - (t.dx_px, t.dy_px)) / IMPLIED_ROUNDING_PX) * IMPLIED_ROUNDING_PX)
               for t in first if abs(flux_z(t)) <= 6.0}
    centres, log_weights = [], []
    for figure in sorted(implied):
        for trial in trials_at(np.array(figure), MAX_TRIALS):
            predicted = np.array(figure) + (trial.dx_px, trial.dy_px)
            centres.append(measured - (trial.dx_px, trial.dy_px))
            log_weights.append(-0.5 * (flux_z(trial) ** 2 + float(np.sum(((measured - predicted) / sigma) ** 2))))
    if not centres or max(log_weights) < -18.0:  # nothing within 6 σ: the model does not describe this fit
        analytic = measured + (analytic_dx_px, analytic_dy_px)
        implied_all = np.array([measured - (t.dx_px, t.dy_px) for t in first]).reshape(-1, 2)
        spread = float(np.sqrt(np.mean(np.sum((implied_all - analytic) ** 2, axis=1)) / 2.0)) if len(first) else 0.0
        log.warning("saturated body (detection %d): no saturation pattern of the model explains the measurement "
                    "(flux %.4g DN, %s saturated px): analytic phase correction, with the model's offsets from it "
                    "(%.4f px) as its σ", int(det_id), flux, n_saturated, spread)
        return FitPhaseCorrection(analytic_dx_px, analytic_dy_px, spread)
    centres, log_weights = np.array(centres), np.array(log_weights)
    weights = np.exp(log_weights - log_weights.max())
    weights /= weights.sum()
    centre = weights @ centres
    spread = float(np.sqrt(weights @ np.sum((centres - centre) ** 2, axis=1) / 2.0))
    return FitPhaseCorrection(float(centre[0] - measured[0]), float(centre[1] - measured[1]), spread)
