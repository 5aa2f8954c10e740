"""Detector model: pixel-integrated Gaussian PSF, full well with charge bleeding, noise, artefacts, DN.

Order of operations (each in electrons until the last step), after Janesick,
*Photon Transfer* (SPIE 2007), ch. 2–3:

1. signal: point sources as a circular Gaussian PSF integrated over each
   pixel (the product of erf differences along x and y, so the rendered
   charge of a source is its flux and its centre of charge is its position to
   ~exp(−2π²σ²) px), resolved disks (opnav.simulate.photometry) blurred by
   the same PSF, plus sky and dark current, plus hot pixels;
2. photon (shot) noise: Poisson draw of the expected charge;
3. cosmic-ray hits (short straight tracks of deposited charge; hot pixels and
   cosmic rays, random or placed at chosen pixels: opnav.simulate.artefacts);
4. full well: charge above ``full_well_e`` spills along ``bleed_axis`` into
   the next pixels (both ways or one way), filling them to the full well in
   turn. Charge is conserved except what runs off the detector edge, which
   is reported;
5. read noise (Gaussian; a full pixel reads exactly the full well, the flat
   plateau detectors show), gain (e⁻/DN) and bias (DN), optional rounding to
   whole DN and the ADC ceiling.

Every random draw comes from one ``numpy.random.Generator`` seeded with the
scene's seed through a ``SeedSequence`` spawned into independent streams, so
the same seed gives the same pixels bit for bit, and the hot-pixel map (a
property of the detector, seeded by ``hot_pixels.seed``) does not change
with the frame seed.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, fields
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray
from scipy.special import erf

from opnav.errors import InputError
from opnav.simulate.artefacts import (CosmicRayOptions, HotPixelOptions, HotPixels, add_cosmic_rays, hot_pixel_map,
                                      finite_number, parse_placed)

log = logging.getLogger(__name__)

BLEED_AXES = ("row", "column", "none")
BLEED_DIRECTIONS = ("both", "positive", "negative")
PSF_TAIL_E = 1e-3
"""Point-source stamps extend until the charge left outside them is below this, electrons."""


def coerce_fields(cls: type, block: Mapping[str, Any], source: str) -> dict[str, Any]:
    """``block`` with values for the float/int/bool fields of dataclass ``cls`` checked and converted.

    Numbers written as ``3.2e6`` (a string to PyYAML, which wants ``3.2e+6``) are accepted;
    anything else that is not a number for a numeric field is an InputError naming the field.
    """
    out = dict(block)
    for f in fields(cls):
        if f.name not in out or not isinstance(f.default, (bool, int, float)):
            continue
        value = out[f.name]
        if isinstance(f.default, bool):
            if not isinstance(value, bool):
                raise InputError(f"{source}.{f.name}: must be true or false, got {value!r}")
            continue
        number = finite_number(value, f"{source}.{f.name}")
        if isinstance(f.default, int) and not isinstance(f.default, bool):
            if number != int(number):
                raise InputError(f"{source}.{f.name}: must be an integer, got {number!r}")
            out[f.name] = int(number)
        else:
            out[f.name] = number
    return out


@dataclass(frozen=True)
class DetectorOptions:
    """The detector of a scene (docs/scene.md, ``detector:``)."""

    psf_sigma_px: float = 1.0
    """σ of the circular Gaussian PSF, px (FWHM = 2.355 σ)."""
    full_well_e: float = 1.0e5
    """Charge a pixel holds before it spills, e⁻."""
    bleed_axis: str = "column"
    """Axis excess charge flows along: ``row`` (x), ``column`` (y) or ``none`` (clipped: charge is lost)."""
    bleed_direction: str = "both"
    """``both`` (half each way), ``positive`` (+x / +y, e.g. LORRI's tail to the right) or ``negative``."""
    gain_e_per_dn: float = 1.0
    """Electrons per data number."""
    bias_dn: float = 100.0
    """Bias level added to every pixel, DN."""
    read_noise_e: float = 5.0
    """RMS read noise, e⁻."""
    dark_e_s: float = 0.0
    """Dark current, e⁻ per second per pixel."""
    adc_max_dn: float = 65535.0
    """Largest value the converter outputs, DN."""
    quantize: bool = True
    """Round the output to whole DN (as a real ADC)."""
    noise: bool = True
    """False: no photon and no read noise (the noiseless expected image; artefacts still as requested)."""
    hot_pixels: HotPixelOptions = field(default_factory=HotPixelOptions)
    cosmic_rays: CosmicRayOptions = field(default_factory=CosmicRayOptions)

    def __post_init__(self) -> None:
        problems = []
        for name in ("psf_sigma_px", "full_well_e", "gain_e_per_dn", "adc_max_dn"):
            if not getattr(self, name) > 0:
                problems.append(f"{name} must be > 0")
        for name in ("read_noise_e", "dark_e_s", "bias_dn"):
            if getattr(self, name) < 0:
                problems.append(f"{name} must be >= 0")
        if self.psf_sigma_px < 0.3:
            problems.append("psf_sigma_px below 0.3 px is not sampled by the pixel grid")
        if self.bleed_axis not in BLEED_AXES:
            problems.append(f"bleed_axis must be one of {BLEED_AXES}, not {self.bleed_axis!r}")
        if self.bleed_direction not in BLEED_DIRECTIONS:
            problems.append(f"bleed_direction must be one of {BLEED_DIRECTIONS}, not {self.bleed_direction!r}")
        if self.hot_pixels.count < 0 or self.cosmic_rays.count < 0:
            problems.append("hot_pixels.count and cosmic_rays.count must be >= 0")
        if problems:
            raise InputError("; ".join(problems))

    @property
    def saturation_dn(self) -> float:
        """Output level of a full pixel, DN: min(full well / gain + bias, ADC ceiling), rounded when quantizing."""
        level = min(self.full_well_e / self.gain_e_per_dn + self.bias_dn, self.adc_max_dn)
        return float(np.rint(level)) if self.quantize else level

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], source: str = "detector") -> DetectorOptions:
        """Options from a ``detector:`` block; unknown keys are an error naming ``source``."""
        block = dict(mapping or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(block) - known)
        if unknown:
            raise InputError(f"{source}: unknown key(s) {unknown}; known: {sorted(known)}")
        try:
            for key, kind in (("hot_pixels", HotPixelOptions), ("cosmic_rays", CosmicRayOptions)):
                if key in block:
                    sub = dict(block[key] or {})
                    bad = sorted(set(sub) - {f.name for f in fields(kind)})
                    if bad:
                        raise InputError(f"{key}: unknown key(s) {bad}")
                    placed = parse_placed(key, sub.pop("placed", None) or [], f"{key}.placed")
                    block[key] = kind(**coerce_fields(kind, sub, f"{source}.{key}"), placed=placed)
            return cls(**coerce_fields(cls, block, source))
        except (InputError, TypeError) as error:
            raise InputError(f"{source}: {error}") from None


@dataclass(frozen=True)
class Streams:
    """Independent random streams of one frame, from one seed."""

    photon: np.random.Generator
    read: np.random.Generator
    cosmic: np.random.Generator

    @classmethod
    def from_seed(cls, seed: int) -> Streams:
        """Three generators spawned from ``SeedSequence(seed)``."""
        children = np.random.SeedSequence(seed).spawn(3)
        return cls(*(np.random.Generator(np.random.PCG64(child)) for child in children))


def stamp_half_width_px(sigma_px: float, flux_e: float) -> int:
    """Half-width of a square stamp that leaves less than PSF_TAIL_E of a source's charge outside, px."""
    ratio = max(float(flux_e), 1.0) / PSF_TAIL_E
    # 2-D tail outside a square of half-width h is below 4·erfc(h/(√2σ))/2 ≤ 2·exp(−h²/2σ²).
    return int(math.ceil(sigma_px * math.sqrt(2.0 * math.log(4.0 * ratio)))) + 1


def add_point_sources(image: NDArray[np.float64], x_px: NDArray, y_px: NDArray, flux_e: NDArray,
                      sigma_px: float) -> None:
    """Add Gaussian point sources integrated over pixels to ``image`` [row, col] (electrons), in place.

    Pixel j spans x ∈ [j, j+1) in opnav's convention (centres at +0.5), so its
    share of a source at x₀ is ½[erf((j+1−x₀)/(√2σ)) − erf((j−x₀)/(√2σ))];
    the 2-D share is the product of the x and y shares.
    """
    x = np.asarray(x_px, float)
    y = np.asarray(y_px, float)
    f = np.asarray(flux_e, float)
    if not len(x):
        return
    height, width = image.shape
    half = stamp_half_width_px(sigma_px, float(f.max()))
    offsets = np.arange(-half, half + 2)  # pixel edges relative to the source's pixel
    x0 = np.floor(x).astype(np.int64)
    y0 = np.floor(y).astype(np.int64)
    scale = 1.0 / (math.sqrt(2.0) * sigma_px)
    ex = 0.5 * np.diff(erf((x0[:, None] + offsets[None, :] - x[:, None]) * scale), axis=1)  # (N, K)
    ey = 0.5 * np.diff(erf((y0[:, None] + offsets[None, :] - y[:, None]) * scale), axis=1)
    cols = x0[:, None] + offsets[None, :-1]
    rows = y0[:, None] + offsets[None, :-1]
    values = f[:, None, None] * ey[:, :, None] * ex[:, None, :]  # (N, K, K) [row, col]
    inside = ((rows >= 0) & (rows < height))[:, :, None] & ((cols >= 0) & (cols < width))[:, None, :]
    flat = (rows[:, :, None] * width + cols[:, None, :])[inside]
    image += np.bincount(flat, weights=values[inside], minlength=height * width).reshape(height, width)


def bleed(image_e: NDArray[np.float64], full_well_e: float, axis: str, direction: str) -> float:
    """Spill charge above the full well along ``axis``, in place; returns the charge lost off the edge, e⁻.

    Along each affected line the excess of every over-full pixel travels
    outward (half each way for ``both``), filling the pixels it crosses to the
    full well, until it is absorbed. With ``axis='none'`` pixels are clipped
    and the excess is lost (and counted).
    """
    over = image_e > full_well_e
    if not over.any():
        return 0.0
    if axis == "none":
        lost = float((image_e[over] - full_well_e).sum())
        image_e[over] = full_well_e
        return lost
    lines = image_e if axis == "row" else image_e.T  # a view: rows of `lines` run along the bleed axis
    lost = 0.0
    for index in np.flatnonzero(over.any(axis=1) if axis == "row" else over.any(axis=0)):
        line = lines[index]
        excess = np.clip(line - full_well_e, 0.0, None)
        np.minimum(line, full_well_e, out=line)
        if direction == "both":
            forward, backward = 0.5 * excess, 0.5 * excess
        elif direction == "positive":
            forward, backward = excess, np.zeros_like(excess)
        else:
            forward, backward = np.zeros_like(excess), excess
        lost += _carry(line, forward, full_well_e)
        lost += _carry(line[::-1], backward[::-1].copy(), full_well_e)
    return lost


def _carry(line: NDArray[np.float64], excess: NDArray[np.float64], full_well_e: float) -> float:
    """Move ``excess`` charge forward along ``line`` (a view), filling pixels to the full well; returns the overflow."""
    nonzero = np.flatnonzero(excess)
    if not len(nonzero):
        return 0.0
    carry, last = 0.0, int(nonzero[-1])
    for i in range(int(nonzero[0]), len(line)):
        carry += excess[i]
        if carry <= 0.0:
            if i > last:
                break
            continue
        room = full_well_e - line[i]
        if room > 0.0:
            taken = min(room, carry)
            line[i] += taken
            carry -= taken
    return carry


@dataclass(frozen=True)
class Readout:
    """The frame after the detector, and what happened on the way."""

    pixels_dn: NDArray[np.float64]
    """Output frame, DN, [row, col] = [y, x]."""
    bleed_lost_e: float
    """Charge that bled off the detector edge (or was clipped with bleed_axis none), e⁻."""
    saturated: NDArray[np.bool_]
    """Pixels at the full well after bleeding (or at the ADC ceiling), [row, col]."""
    hot_pixels: HotPixels
    """Rows, columns and extra dark current (e⁻/s) of the hot pixels, random and placed."""
    cosmic_rays: list[tuple[float, float, float]]
    """(x_px, y_px, charge_e) of each cosmic-ray hit."""


def read_out(signal_e: NDArray[np.float64], options: DetectorOptions, exposure_s: float, sky_e_s_px: float,
             seed: int) -> Readout:
    """Steps 1 (background, hot pixels) to 5 of the module docstring, from the expected source charge (e⁻)."""
    streams = Streams.from_seed(seed)
    charge = signal_e + (sky_e_s_px + options.dark_e_s) * exposure_s
    hot = hot_pixel_map(charge.shape, options.hot_pixels)
    charge[hot.rows, hot.cols] += hot.rate_e_s * exposure_s
    if options.noise:
        charge = streams.photon.poisson(np.clip(charge, 0.0, None)).astype(np.float64)
    hits = add_cosmic_rays(charge, options.cosmic_rays, streams.cosmic)
    lost = bleed(charge, options.full_well_e, options.bleed_axis, options.bleed_direction)
    if lost > 0:
        log.info("%.4g e- of bled charge left the detector edge (or was clipped)", lost)
    full = charge >= options.full_well_e
    if options.noise and options.read_noise_e > 0:
        charge += streams.read.normal(0.0, options.read_noise_e, charge.shape)
        charge[full] = options.full_well_e  # a full pixel reads as the saturation plateau
    dn = charge / options.gain_e_per_dn + options.bias_dn
    if options.quantize:
        np.rint(dn, out=dn)
    np.clip(dn, 0.0, options.adc_max_dn, out=dn)
    return Readout(dn, lost, full | (dn >= options.adc_max_dn), hot, hits)
