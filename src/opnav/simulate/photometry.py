"""Photometry: magnitudes to electrons, body brightness from albedo and phase, shaded disks.

* Stars and bodies of known magnitude: N_e = Z · t · 10^(−0.4 m), with Z the
  zero point (e⁻/s from a magnitude-0 source) and t the exposure (s).
* Bodies from size and albedo (e.g. Russell 1916; Karttunen et al.,
  *Fundamental Astronomy*, §7.14): the flux relative to the Sun at 1 au is
  p · Φ(α) · (R/Δ)² / r², with p the geometric albedo, R the radius and Δ the
  observer distance (same unit), r the heliocentric distance in au and Φ the
  disk-integrated phase function (Φ(0) = 1), so
  m = m_sun − 2.5 log10(p Φ(α) (R/Δ)² / r_au²).
* Phase functions: Lambert sphere Φ_L(α) = [sin α + (π − α) cos α]/π; Lommel–
  Seeliger sphere Φ_LS(α) = 1 − sin(α/2) tan(α/2) ln cot(α/4) (e.g. Lumme &
  Bowell 1981, AJ 86, 1694). The tests check both against the numerical
  integral of the drawn disks.
* A resolved body is drawn as a sphere lit from the Sun's direction, with
  radiance ∝ cos i (Lambert) or cos i/(cos i + cos e) (Lommel–Seeliger),
  i and e the incidence and emission angles, sampled on a sub-pixel grid
  through the camera model (so lens distortion shapes the disk too); each lit
  sample is a point source whose Gaussian PSF is integrated over the pixels
  (large disks: the grid is blurred by the PSF and summed into pixels); its
  total is scaled to the photometric flux.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter
from scipy.special import erf

from opnav.camera import PinholeCamera

AU_KM = 149_597_870.7
"""Astronomical unit, km (IAU 2012)."""
SAMPLES_PER_RADIUS = 64
"""Sub-pixel samples per disk radius along each axis (at least 8 per pixel): the sampled limb then leaves the
first moment of a sub-pixel disk within 10⁻³ R of the shaded sphere's (3·10⁻⁴ px at R 0.08–0.54 px, phase
100°; 40 samples per pixel left 0.002–0.009 px, more than the centroid σ of such a disk; tests/test_phase.py)."""
DIRECT_DISK_LIMIT = 2.0e7
"""Largest (lit samples × stamp pixels) for which a disk is summed sample by sample (exact pixel-integrated PSF
of each sample, one matrix product); larger disks are blurred on the sub-pixel grid (same result to the grid's
sampling, cheaper for big disks)."""


def magnitude_to_electrons(mag: NDArray | float, zero_point_e_s: float, exposure_s: float) -> NDArray | float:
    """Electrons collected from a source of magnitude ``mag``: Z · t · 10^(−0.4 m)."""
    return zero_point_e_s * exposure_s * np.power(10.0, -0.4 * np.asarray(mag, dtype=float))


def phase_function(alpha_rad: float, law: str) -> float:
    """Disk-integrated phase function Φ(α) of a sphere, Φ(0) = 1 (module docstring)."""
    a = float(np.clip(alpha_rad, 0.0, math.pi))
    if law == "lambert":
        return (math.sin(a) + (math.pi - a) * math.cos(a)) / math.pi
    if law == "lommel_seeliger":
        if a < 1e-9:
            return 1.0
        if a > math.pi - 1e-9:
            return 0.0
        return 1.0 - math.sin(a / 2) * math.tan(a / 2) * math.log(1.0 / math.tan(a / 4))
    raise ValueError(f"unknown scattering law {law!r}")


def body_magnitude(radius_km: float, geometric_albedo: float, observer_distance_km: float,
                   sun_distance_km: float, phase_angle_rad: float, law: str, sun_mag: float = -26.74) -> float:
    """Apparent magnitude of a sphere of radius R and geometric albedo p (module docstring)."""
    ratio = (geometric_albedo * phase_function(phase_angle_rad, law) * (radius_km / observer_distance_km) ** 2
             / (sun_distance_km / AU_KM) ** 2)
    if ratio <= 0.0:
        return math.inf
    return sun_mag - 2.5 * math.log10(ratio)


def disk_stamp(camera: PinholeCamera, center_cam_km: NDArray, radius_km: float, sun_dir_cam: NDArray | None,
               law: str, psf_sigma_px: float, flux_e: float | None,
               x_px: float, y_px: float, radius_px: float) -> tuple[int, int, NDArray[np.float64]]:
    """A shaded, PSF-blurred disk: (first column, first row, stamp [row, col] in electrons summing to ``flux_e``).

    ``center_cam_km``: the body's centre relative to the observer in camera
    (uvw) components; ``sun_dir_cam``: unit vector from the body to the Sun in
    camera components (None = lit from the observer, a full disk);
    (``x_px``, ``y_px``) and ``radius_px``: the projected centre and apparent
    radius, to size the stamp. The stamp may extend beyond the image. With
    ``flux_e`` None the stamp is not normalized: it holds the radiance summed
    over sub-pixels (for checking the phase function).
    """
    half = int(math.ceil(radius_px * 1.05 + 5.0 * psf_sigma_px + 2))
    col0, row0 = int(math.floor(x_px)) - half, int(math.floor(y_px)) - half
    size = 2 * half + 1
    # Sub-pixel samples per pixel side: enough that the aliased limb moves the first moment by well under
    # 0.005 px for disks of a few pixels (4×4 left 0.01-0.04 px on a 2.3 px disk); 8 for large disks; and at
    # least SAMPLES_PER_RADIUS across the radius of a sub-pixel disk (40 per px left 0.002 px on a 0.35 px
    # crescent, 0.006 px on a 0.08 px one, against centroid σ of 0.001-0.002 px).
    sub = int(max(min(40, max(8, math.ceil(96.0 / max(radius_px, 0.5)))),
                  math.ceil(SAMPLES_PER_RADIUS / max(radius_px, 1e-3))))
    # only the samples around the disk are traced (its limb lies within radius_px of the projected centre)
    reach = radius_px * 1.05 + min(1.0, 0.5 * radius_px + 4.0 / sub)
    c_lo, c_hi = (int(np.clip(math.floor((x_px - reach - col0) * sub), 0, size * sub)),
                  int(np.clip(math.ceil((x_px + reach - col0) * sub), 0, size * sub)))
    r_lo, r_hi = (int(np.clip(math.floor((y_px - reach - row0) * sub), 0, size * sub)),
                  int(np.clip(math.ceil((y_px + reach - row0) * sub), 0, size * sub)))
    gx, gy = np.meshgrid(col0 + (np.arange(c_lo, c_hi) + 0.5) / sub, row0 + (np.arange(r_lo, r_hi) + 0.5) / sub)
    directions = camera.pixel_to_uvw(gx.ravel(), gy.ravel())
    p = np.asarray(center_cam_km, float)
    b = directions @ p
    disc = b * b - (p @ p - radius_km * radius_km)
    hit = disc >= 0.0
    radiance = np.zeros(len(directions))
    if hit.any():
        t = b[hit] - np.sqrt(disc[hit])
        surface = directions[hit] * t[:, None]
        normal = (surface - p) / radius_km
        cos_e = np.clip(-(normal * directions[hit]).sum(axis=1), 0.0, 1.0)
        light = (-directions[hit] if sun_dir_cam is None
                 else np.broadcast_to(np.asarray(sun_dir_cam, float), normal.shape))
        cos_i = np.clip((normal * light).sum(axis=1), 0.0, 1.0)
        if law == "lambert":
            radiance[hit] = cos_i
        else:
            with np.errstate(invalid="ignore", divide="ignore"):
                radiance[hit] = np.where(cos_i + cos_e > 0, cos_i / (cos_i + cos_e), 0.0)
    lit = radiance > 0.0
    if psf_sigma_px > 0 and lit.sum() * size * size <= DIRECT_DISK_LIMIT:
        # each lit sample as a point source: its Gaussian PSF integrated over every pixel of the stamp
        # (erf differences, as opnav.simulate.detector.add_point_sources), summed by one matrix product
        scale = 1.0 / (math.sqrt(2.0) * psf_sigma_px)
        edges_x = col0 + np.arange(size + 1, dtype=float)
        edges_y = row0 + np.arange(size + 1, dtype=float)
        share_x = 0.5 * np.diff(erf((edges_x[None, :] - gx.ravel()[lit][:, None]) * scale), axis=1)
        share_y = 0.5 * np.diff(erf((edges_y[None, :] - gy.ravel()[lit][:, None]) * scale), axis=1)
        stamp = (share_y * radiance[lit][:, None]).T @ share_x
    else:
        fine = np.zeros((size * sub, size * sub))
        fine[r_lo:r_hi, c_lo:c_hi] = radiance.reshape(r_hi - r_lo, c_hi - c_lo)
        if psf_sigma_px > 0:
            fine = gaussian_filter(fine, psf_sigma_px * sub, mode="constant", truncate=5.0)
        stamp = fine.reshape(size, sub, size, sub).sum(axis=(1, 3))
    total = stamp.sum()
    if flux_e is not None and total > 0:
        stamp *= flux_e / total
    return col0, row0, stamp
