"""Reading NAVCAM frames: FITS (astropy) and 8/16-bit PNG, TIFF, JPEG (OpenCV).

:func:`read_image` returns the pixels as a float64 array indexed [row, column]
= [y, x] (numpy order: the centre of pixel [i, j] lies at x = j + 0.5,
y = i + 0.5 in opnav's convention, DESIGN.md), a boolean mask of unusable
pixels (FITS BLANK, NaN, inf) and the header metadata. Coordinates are not
converted here: :func:`opnav.image.detect` returns them in opnav's convention.
"""

from __future__ import annotations

import functools
import logging
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from opnav.errors import InputError

log = logging.getLogger(__name__)

FITS_SUFFIXES = (".fits", ".fit", ".fts", ".fits.gz", ".fit.gz")
RASTER_SUFFIXES = (".png", ".tif", ".tiff", ".jpg", ".jpeg")
DATE_KEYS = ("DATE-OBS", "SPCUTCAL", "DATE_OBS", "MJD-OBS")
"""Epoch keywords tried in order (SPCUTCAL: New Horizons mid-exposure UTC)."""
EXPOSURE_KEYS = ("EXPTIME", "EXPOSURE", "EXP_TIME", "ITIME")
SATURATION_KEYS = ("SATURATE", "SATLEVEL", "SATURATION")
GAIN_KEYS = ("GAIN", "EGAIN", "CCDGAIN")


@dataclass(frozen=True)
class ImageMetadata:
    """What the file says about the frame (None where it says nothing)."""

    source: str
    """File the frame was read from."""
    date_obs: str | None = None
    """Epoch as written in the header (UTC ISO string, or ``MJD-OBS`` as a number string)."""
    date_obs_key: str | None = None
    """Header keyword the epoch came from (DATE-OBS, SPCUTCAL, ...)."""
    exptime_s: float | None = None
    """Exposure time, s."""
    saturation_dn: float | None = None
    """Saturation level, DN: SATURATE/SATLEVEL of a FITS header (after BSCALE/BZERO); the top code of an
    integer raster (255 for 8 bit, 65535 for 16 bit: an ADC cannot read above it)."""
    gain_e_per_dn: float | None = None
    """Gain from GAIN/EGAIN, electrons per DN."""
    header: dict[str, Any] = field(default_factory=dict)
    """All header cards (FITS) or {} (rasters)."""
    fits_header: Any = field(default=None, repr=False, compare=False)
    """The FITS header as read (astropy.io.fits.Header), from which :attr:`wcs` is built; None for rasters."""

    @functools.cached_property
    def wcs(self) -> Any:
        """astropy.wcs.WCS of the frame when the header has a celestial one, else None (its pixel origin is
        FITS's: centre of the first pixel at (1, 1), i.e. opnav x = wcs_x − 0.5). Built on first access
        (~7 ms for a FITS header: the chain never needs it); an unusable one is logged at WARNING then."""
        return None if self.fits_header is None else _celestial_wcs(self.fits_header, Path(self.source))


@dataclass(frozen=True)
class ImageData:
    """One frame: pixels [row, column] = [y, x] as float64, mask of bad pixels, metadata."""

    pixels: np.ndarray
    mask: np.ndarray
    """True where a pixel is unusable (BLANK, NaN, inf); such pixels hold NaN in ``pixels``."""
    metadata: ImageMetadata

    @property
    def shape(self) -> tuple[int, int]:
        """(height_px, width_px)."""
        return self.pixels.shape  # type: ignore[return-value]


def read_image(path: str | Path) -> ImageData:
    """Read a FITS, PNG, TIFF or JPEG frame.

    FITS: the primary HDU if it holds an image, else the first image extension;
    BSCALE/BZERO applied, BLANK and non-finite pixels masked; singleton axes of
    a cube are dropped, a true cube is refused. Rasters: 8- or 16-bit; a colour
    frame becomes the mean of its R, G, B channels in floating point (logged;
    a grey frame stored as RGB is read as grey), so no precision is lost to
    rounding; the top code is the saturation level. Raises :class:`InputError`
    naming the file for anything unreadable.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such image file")
    name = path.name.lower()
    if name.endswith(FITS_SUFFIXES):
        return _read_fits(path)
    if name.endswith(RASTER_SUFFIXES):
        return _read_raster(path)
    with path.open("rb") as handle:
        if handle.read(6) == b"SIMPLE":
            return _read_fits(path)
    return _read_raster(path)


def _read_fits(path: Path) -> ImageData:
    from astropy.io import fits

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with fits.open(path, memmap=False, do_not_scale_image_data=True) as hdus:
                hdu = next((h for h in hdus if getattr(h, "is_image", False) and h.data is not None
                            and h.data.size > 0), None)
                if hdu is None:
                    raise InputError(f"{path}: no image HDU with data")
                raw = np.asarray(hdu.data)
                header = hdu.header.copy()
    except InputError:
        raise
    except Exception as error:  # astropy raises OSError, ValueError, TypeError... on damaged files
        raise InputError(f"{path}: cannot read FITS file: {error}") from None
    raw = _as_2d(raw, path)
    blank = header.get("BLANK") if raw.dtype.kind in "iu" else None
    pixels = raw.astype(np.float64) * float(header.get("BSCALE", 1.0)) + float(header.get("BZERO", 0.0))
    mask = ~np.isfinite(pixels)
    if blank is not None:
        mask |= raw == blank
    pixels[mask] = np.nan
    cards = {key: header[key] for key in header if key not in ("COMMENT", "HISTORY", "")}
    metadata = ImageMetadata(
        source=str(path),
        date_obs=_first(cards, DATE_KEYS, str),
        date_obs_key=next((key for key in DATE_KEYS if key in cards), None),
        exptime_s=_first(cards, EXPOSURE_KEYS, float),
        saturation_dn=_first(cards, SATURATION_KEYS, float),
        gain_e_per_dn=_first(cards, GAIN_KEYS, float),
        header=cards,
        fits_header=header,
    )
    return _checked(pixels, mask, metadata)


def _read_raster(path: Path) -> ImageData:
    import cv2

    data = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if data is None:
        raise InputError(f"{path}: cannot read image (not a readable PNG/TIFF/JPEG/FITS file)")
    top_code = float(np.iinfo(data.dtype).max) if data.dtype.kind in "iu" else None
    if data.ndim == 3:
        channels = data.shape[2]
        if channels not in (3, 4):
            raise InputError(f"{path}: image with {channels} channels; expected grey, RGB or RGBA")
        colour = data[:, :, :3]
        if (colour == colour[:, :, :1]).all():
            data = colour[:, :, 0]
        else:
            log.warning("%s: colour image; the mean of its R, G, B channels is used (no rounding)", path)
            data = colour.mean(axis=2)
    pixels = _as_2d(np.asarray(data), path).astype(np.float64)
    mask = ~np.isfinite(pixels)
    pixels[mask] = np.nan
    return _checked(pixels, mask, ImageMetadata(source=str(path), saturation_dn=top_code))


def _as_2d(array: np.ndarray, path: Path) -> np.ndarray:
    if array.ndim > 2:
        squeezed = np.squeeze(array)
        if squeezed.ndim == 2:
            log.info("%s: dropped singleton axes of a %s array", path, array.shape)
            return squeezed
        raise InputError(f"{path}: image data has shape {array.shape}; expected one 2-D frame, not a cube")
    if array.ndim < 2:
        raise InputError(f"{path}: image data has shape {array.shape}; expected a 2-D frame")
    return array


def _checked(pixels: np.ndarray, mask: np.ndarray, metadata: ImageMetadata) -> ImageData:
    if min(pixels.shape) < 2:
        raise InputError(f"{metadata.source}: image of {pixels.shape} pixels is too small")
    if mask.all():
        raise InputError(f"{metadata.source}: every pixel is blank or not finite")
    return ImageData(pixels=pixels, mask=mask, metadata=metadata)


def _first(cards: dict[str, Any], keys: tuple[str, ...], kind: type) -> Any:
    for key in keys:
        value = cards.get(key)
        if value is None or (isinstance(value, str) and not value.strip()):
            continue
        try:
            return kind(value.strip() if isinstance(value, str) else value)
        except (TypeError, ValueError):
            log.warning("header keyword %s = %r is not a %s; ignored", key, value, kind.__name__)
    return None


def _celestial_wcs(header: Any, path: Path) -> Any:
    if "CTYPE1" not in header:
        return None
    from astropy.wcs import WCS

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            wcs = WCS(header, naxis=2)
    except Exception as error:  # astropy.wcs raises many kinds on malformed headers
        log.warning("%s: WCS keywords present but unusable (%s); WCS ignored", path, error)
        return None
    return wcs if wcs.has_celestial else None
