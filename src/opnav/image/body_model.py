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
from scipy.special import erf

from opnav.errors import InputError
from opnav.image.centroid import fit_gaussians
from opnav.image.detect import SATURATION_NOISE_MARGIN
from opnav.simulate.detector import bleed

log = logging.getLogger(__name__)

REQUIRED_COLUMNS = frozenset({"det_id", "x_px", "y_px", "flux", "peak", "npix", "snr", "saturated", "flag",
                              "centroid_method", "psf_sigma_px"})
"""Detections columns :func:`fit_phase_correction_px` reads (a table of given centroids lacks them: None)."""

SAMPLES_PER_RADIUS = 48
"""Disk samples per radius along each axis: the sampled limb and terminator move the first moment by
≤ 2·10⁻³ R at phases 20–135° (1.5·10⁻³ R for the Lambert crescent at 135°; tests/test_image_body_model.py)."""
FLUX_RECOVERY_GRID = (0.70, 0.75, 0.80, 0.85, 0.90, 0.95, 1.00)
"""Fractions of a saturated body's total flux that its Gaussian wing fit may recover: the trial total fluxes of
:func:`fit_phase_correction_px` are the measured one over these (the model's own fitted/true flux on the
aster_cruise_synth Earth crescents: 0.75–0.95, jumping as pixels saturate)."""
SAMPLES_PER_RADIUS_FIT = 32
"""Disk samples per radius of the model images of :func:`fit_phase_correction_px`: 5 ms each (48: 9 ms); the
sampling moves their first moment by ≤ 2·10⁻³ R (5·10⁻⁴ px measured at R 0.44 px, phase 109°)."""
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


def fitted_phase_offset(radius_px: float, phase_angle_rad: float, sun_xy: tuple[float, float], flux_dn: float,
                        psf_sigma_px: float, at_px: tuple[float, float], *, scattering: str = "lambert",
                        saturation_dn: float | None = None, bleed_axis: str = "column", bleed_margin_px: int = 2,
                        gain_e_per_dn: float | None = None, noise_dn: float = 1.0,
                        fit_radius_px: int | None = None, samples_per_radius: int = SAMPLES_PER_RADIUS) -> FittedOffset:
    """Offset of ``detect``'s Gaussian-fit centre from the figure centre of a small shaded sphere (module doc).

    ``radius_px``: apparent radius, px; ``phase_angle_rad``: Sun–body–observer angle; ``sun_xy``: the Sun's
    projected direction in the image (x, y; any length); ``flux_dn``: total flux above the background, DN;
    ``psf_sigma_px``: the Gaussian PSF σ of the frame, px; ``at_px``: where the body is measured (its sub-pixel
    phase decides which pixels saturate); ``saturation_dn``: the full-well level above the background, DN
    (None: nothing saturates); ``bleed_axis``, ``bleed_margin_px``, ``gain_e_per_dn``: as DetectionOptions;
    ``noise_dn``: background noise σ per pixel, DN (weights of the faint wings); ``fit_radius_px``: pixels
    beyond the object fitted (None: ceil(3 σ), 3 to 10, as ``detect``); ``samples_per_radius``: disk sampling.
    """
    if not (flux_dn > 0 and psf_sigma_px > 0 and noise_dn > 0):
        raise InputError("fitted phase offset: flux, PSF sigma and noise must be positive")
    radius_fit = fit_radius_px or int(np.clip(math.ceil(3 * psf_sigma_px), 3, 10))
    x_fig, y_fig = float(at_px[0]), float(at_px[1])
    dx, dy, radiance = shaded_disk_samples(radius_px, phase_angle_rad, sun_xy, scattering, samples_per_radius)
    first_dx = float((dx * radiance).sum() / radiance.sum())
    first_dy = float((dy * radiance).sum() / radiance.sum())
    half = int(math.ceil(radius_px + 5 * psf_sigma_px)) + STAMP_HALF_PX
    col0, row0 = int(math.floor(x_fig)) - half, int(math.floor(y_fig)) - half
    size = 2 * half + 1
    edges = np.arange(size + 1, dtype=float)
    scale = 1.0 / (math.sqrt(2.0) * psf_sigma_px)
    share_x = 0.5 * np.diff(erf((col0 + edges[None, :] - (x_fig + dx)[:, None]) * scale), axis=1)
    share_y = 0.5 * np.diff(erf((row0 + edges[None, :] - (y_fig + dy)[:, None]) * scale), axis=1)
    # Σ over samples of radiance · share_y ⊗ share_x, without BLAS (whose threads cost 50-100 ms on a busy machine)
    model = np.einsum("s,si,sj->ij", radiance, share_y, share_x, optimize=False)
    model *= flux_dn / model.sum()
    usable = np.ones(model.shape, dtype=bool)
    saturated = np.zeros(model.shape, dtype=bool)
    if saturation_dn is not None and model.max() >= saturation_dn:
        bleed(model, saturation_dn, bleed_axis, "both")  # the detector's blooming, half each way (in place)
        saturated = model >= saturation_dn - SATURATION_NOISE_MARGIN * noise_dn  # as detect counts them
        usable = ~_dilate_along(saturated, bleed_axis, bleed_margin_px)
    seen = np.argwhere(model > 3.0 * noise_dn)
    (r_lo, c_lo), (r_hi, c_hi) = seen.min(axis=0), seen.max(axis=0)
    r_lo, c_lo = max(r_lo - radius_fit, 0), max(c_lo - radius_fit, 0)
    r_hi, c_hi = min(r_hi + radius_fit + 1, size), min(c_hi + radius_fit + 1, size)
    stamp = model[r_lo:r_hi, c_lo:c_hi]
    valid = usable[r_lo:r_hi, c_lo:c_hi]
    rows, cols = np.nonzero(valid & (stamp > 0))
    weights = stamp[rows, cols]
    x0 = col0 + c_lo + 0.5 + float((cols * weights).sum() / weights.sum())
    y0 = row0 + r_lo + 0.5 + float((rows * weights).sum() / weights.sum())
    fit = fit_gaussians(stamp[None], valid[None], np.full((1,) + stamp.shape, noise_dn ** 2),
                        np.array([row0 + r_lo]), np.array([col0 + c_lo]), np.array([[x0]]), np.array([[y0]]),
                        np.array([[flux_dn]]), np.array([psf_sigma_px]), gain_e_per_dn=gain_e_per_dn)
    if not fit.ok[0]:
        raise InputError("fitted phase offset: the Gaussian fit of the model image failed")
    return FittedOffset(float(fit.x_px[0, 0]) - x_fig, float(fit.y_px[0, 0]) - y_fig, first_dx, first_dy,
                        int(saturated.sum()), float(fit.flux[0, 0]), float(fit.sigma_flux[0, 0]))


def _dilate_along(mask: np.ndarray, axis: str, margin: int) -> np.ndarray:
    """``mask`` grown by ``margin`` px along the bleed axis (row = x, column = y; 1 px all round for none),
    as detect's exclusion of the trail's partly filled ends."""
    shape = {"row": (1, 2 * margin + 1), "column": (2 * margin + 1, 1), "none": (3, 3)}[axis]
    return cv2.dilate(mask.view(np.uint8), np.ones(shape, np.uint8)).view(bool)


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
    """The phase correction of a saturated body centroided by ``detect``'s Gaussian fit, or None.

    ``detections``: the frame's detections table; ``det_id``: the body's detection; ``options``: the
    DetectionOptions that made the table (gain, bleed axis and margin, PSF σ); ``radius_px``,
    ``phase_angle_rad`` and the analytic first-moment correction (``analytic_d*_px``, opnav.phase) give the
    geometry: the Sun's image direction is opposite to that correction. The model (:func:`fitted_phase_offset`)
    is evaluated at the figure centre the analytic correction implies (the offset moves by ~0.03 px per px of
    position: < 5·10⁻⁴ px over the ≤ 0.015 px between the two corrections). The body's total flux is not
    measured (the wing fit recovers 75–95 % of it, and which pixels saturate, hence what the fit sees, jumps
    with it): the model runs for the trial fluxes of FLUX_RECOVERY_GRID, each weighted by the likelihood of the
    measured flux given the model's fitted flux and its σ; the correction is the weighted mean offset and its
    σ the weighted spread (a marginalisation over the flux on that grid). Equal weights, logged at WARNING, when
    no trial flux explains the measured one within 6 σ.
    None (keep the analytic correction) for an unsaturated, ``com`` or ``brightness`` centroid: an unsaturated
    fit meets the first moment to < 5·10⁻⁴ px for R ≤ 0.8 PSF σ (tests/test_image_body_model.py), and an
    extended body is no point source; also None when the correction is zero (phase 0), the PSF σ is unknown or
    the table lacks REQUIRED_COLUMNS.
    """
    if not REQUIRED_COLUMNS <= set(detections.columns) or math.hypot(analytic_dx_px, analytic_dy_px) == 0.0:
        return None
    match = detections.index[detections["det_id"].to_numpy() == int(det_id)]
    if len(match) == 0:
        return None
    row = detections.loc[match[0]]
    if row["centroid_method"] != "gauss" or not bool(row["saturated"]):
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
    x, y, measured_flux = float(row["x_px"]), float(row["y_px"]), float(row["flux"])
    trials = [fitted_phase_offset(radius_px, phase_angle_rad, (-analytic_dx_px, -analytic_dy_px),
                                  measured_flux / recovered, psf, (x + analytic_dx_px, y + analytic_dy_px),
                                  scattering=scattering, saturation_dn=float(row["peak"]),
                                  bleed_axis=options.bleed_axis, bleed_margin_px=options.bleed_margin_px,
                                  gain_e_per_dn=options.gain_e_per_dn, noise_dn=noise,
                                  fit_radius_px=options.fit_radius_px,
                                  samples_per_radius=SAMPLES_PER_RADIUS_FIT) for recovered in FLUX_RECOVERY_GRID]
    offsets = np.array([[t.dx_px, t.dy_px] for t in trials])
    z = np.array([(t.fitted_flux_dn - measured_flux) / max(t.fitted_flux_sigma_dn, 1e-9 * measured_flux)
                  for t in trials])
    if np.min(np.abs(z)) > 6.0:
        log.warning("saturated body (detection %d): no trial flux explains the fitted flux %.4g DN (closest %.1f σ); "
                    "phase correction averaged over all", int(det_id), measured_flux, float(np.min(np.abs(z))))
        weights = np.ones(len(trials))
    else:
        weights = np.exp(-0.5 * (z ** 2 - np.min(z ** 2)))
    weights /= weights.sum()
    mean = weights @ offsets
    spread = float(np.sqrt(weights @ np.sum((offsets - mean) ** 2, axis=1) / 2.0))
    return FitPhaseCorrection(-float(mean[0]), -float(mean[1]), spread)
