"""Detector artefacts: hot pixels and cosmic-ray hits, at random or at chosen pixel positions.

Two kinds, each with a random part and a placed part (docs/scene.md,
``detector.hot_pixels`` and ``detector.cosmic_rays``):

* **hot pixels**: pixels with an extra dark current ``rate_e_s`` (e⁻/s), added
  to the expected charge before the photon noise (their charge is dark current,
  so it is shot-noisy). The random map is a property of the detector: it depends
  on ``hot_pixels.seed`` only, never on the frame's seed. ``placed`` adds hot
  pixels at chosen positions, each with its own rate.
* **cosmic rays**: straight tracks of deposited charge, added after the photon
  noise (the charge is not a Poisson count of the exposure). The random hits
  (``count``, exponential charge of mean ``charge_e``, length uniform in
  [0, ``max_length_px``], random angle) come from the frame's cosmic stream;
  ``placed`` hits are centred on a chosen position with a given charge, length
  and angle.

Placing an artefact on or next to a target is how an image set injects the
faults the navigation's editing must catch (a hot pixel on a moon biases its
centroid; a track beside a planet can be taken for it): the truth table lists
every artefact (``kind`` ``hot_pixel`` / ``cosmic_ray``) with its position and
charge, so a test can check that the fault is in the pixels.

Positions follow opnav's pixel convention (x right, y down, pixel centres at
+0.5): a placed hot pixel is the pixel that contains (x_px, y_px); a track of
length L at angle θ (degrees, from +x towards +y) runs from (x, y) − (L/2)(cos θ,
sin θ) to (x, y) + (L/2)(cos θ, sin θ), its charge shared equally between
2·⌈L⌉ samples along it (a single pixel for L = 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from opnav.errors import InputError


@dataclass(frozen=True)
class PlacedHotPixel:
    """A hot pixel at a chosen position."""

    x_px: float
    """Any point of the pixel, opnav convention (x right, centres at +0.5), px."""
    y_px: float
    """Any point of the pixel (y down), px."""
    rate_e_s: float | None = None
    """Extra dark current of this pixel, e⁻/s; None = the random hot pixels' ``rate_e_s``."""


@dataclass(frozen=True)
class PlacedCosmicRay:
    """A cosmic-ray track at a chosen position."""

    x_px: float
    """Centre of the track, px (opnav convention)."""
    y_px: float
    """Centre of the track, px."""
    charge_e: float
    """Charge deposited along the whole track, e⁻."""
    length_px: float = 0.0
    """Track length, px (0 = one pixel)."""
    angle_deg: float = 0.0
    """Direction of the track, degrees from +x (right) towards +y (down)."""


@dataclass(frozen=True)
class HotPixelOptions:
    """Hot pixels: fixed pixels with a high dark current."""

    count: int = 0
    """Number of hot pixels at random places (0 = none)."""
    rate_e_s: float = 2000.0
    """Extra dark current of each random hot pixel (and of placed ones without their own), e⁻/s."""
    seed: int = 12345
    """Seed of the random hot-pixel map (fixed for a detector; independent of the frame seed)."""
    placed: tuple[PlacedHotPixel, ...] = ()
    """Hot pixels at chosen positions, besides the random ones."""


@dataclass(frozen=True)
class CosmicRayOptions:
    """Cosmic-ray hits: straight tracks at random places and angles, and placed ones."""

    count: int = 0
    """Number of hits at random places (0 = none)."""
    charge_e: float = 3000.0
    """Mean charge deposited per random hit (exponentially distributed), e⁻."""
    max_length_px: float = 6.0
    """Longest random track, px (length uniform in [0, max]; 0 gives single-pixel hits)."""
    placed: tuple[PlacedCosmicRay, ...] = ()
    """Tracks at chosen positions, besides the random ones."""


def finite_number(value: Any, where: str, *, minimum: float | None = None) -> float:
    """``value`` as a finite float (a string such as ``"3.2e6"``, which PyYAML leaves unparsed, is read); an
    InputError naming ``where`` otherwise, or when it is below ``minimum``."""
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise InputError(f"{where}: must be a number, got {value!r}") from None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where}: must be a finite number, got {value!r}")
    if minimum is not None and value < minimum:
        raise InputError(f"{where}: must be >= {minimum:g}, got {value!r}")
    return float(value)


def _placed(items: Any, kind: type, required: tuple[str, ...], minima: Mapping[str, float], where: str) -> tuple:
    """A ``placed`` list of mappings as a tuple of ``kind``; InputError naming the entry and the field."""
    if not isinstance(items, (list, tuple)):
        raise InputError(f"{where}: must be a list of {{{', '.join(f.name for f in fields(kind))}}} mappings")
    allowed = {f.name for f in fields(kind)}
    out = []
    for i, item in enumerate(items):
        here = f"{where}[{i}]"
        if not isinstance(item, Mapping):
            raise InputError(f"{here}: must be a mapping, got {item!r}")
        unknown = sorted(set(item) - allowed)
        if unknown:
            raise InputError(f"{here}: unknown key(s) {unknown}; known: {sorted(allowed)}")
        missing = [key for key in required if key not in item]
        if missing:
            raise InputError(f"{here}: needs {missing}")
        values = {key: None if value is None else finite_number(value, f"{here}.{key}", minimum=minima.get(key))
                  for key, value in item.items()}
        out.append(kind(**values))
    return tuple(out)


def parse_placed(key: str, items: Any, where: str) -> tuple:
    """The ``placed`` entries of ``hot_pixels`` or ``cosmic_rays`` (``key``), checked (docs/scene.md)."""
    if key == "hot_pixels":
        return _placed(items, PlacedHotPixel, ("x_px", "y_px"), {"rate_e_s": 0.0}, where)
    return _placed(items, PlacedCosmicRay, ("x_px", "y_px", "charge_e"), {"charge_e": 0.0, "length_px": 0.0}, where)


@dataclass(frozen=True)
class HotPixels:
    """Where the hot pixels of a frame are and how much charge they add."""

    rows: NDArray[np.int64]
    cols: NDArray[np.int64]
    rate_e_s: NDArray[np.float64]
    """Extra dark current of each, e⁻/s."""


def _inside(x_px: float, y_px: float, shape: tuple[int, int], what: str) -> tuple[int, int]:
    row, col = int(math.floor(y_px)), int(math.floor(x_px))
    if not (0 <= row < shape[0] and 0 <= col < shape[1]):
        raise InputError(f"{what} at ({x_px}, {y_px}) px is outside the {shape[1]} x {shape[0]} px frame")
    return row, col


def hot_pixel_map(shape: tuple[int, int], options: HotPixelOptions) -> HotPixels:
    """The detector's hot pixels: the random map (fixed by ``options.seed``) and the placed ones.

    A placed hot pixel on a random one replaces it (one rate per pixel).
    """
    rates: dict[tuple[int, int], float] = {}
    if options.count > 0:
        rng = np.random.Generator(np.random.PCG64(options.seed))
        flat = rng.choice(shape[0] * shape[1], size=min(options.count, shape[0] * shape[1]), replace=False)
        rates = {(int(f // shape[1]), int(f % shape[1])): options.rate_e_s for f in flat}
    for pixel in options.placed:
        rate = options.rate_e_s if pixel.rate_e_s is None else pixel.rate_e_s
        rates[_inside(pixel.x_px, pixel.y_px, shape, "placed hot pixel")] = rate
    if not rates:
        return HotPixels(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
    keys = list(rates)
    return HotPixels(np.array([k[0] for k in keys], np.int64), np.array([k[1] for k in keys], np.int64),
                     np.array([rates[k] for k in keys], float))


def deposit_track(image_e: NDArray[np.float64], x_px: float, y_px: float, length_px: float, angle_rad: float,
                  charge_e: float) -> None:
    """Add a straight track of ``charge_e`` centred on (x_px, y_px), in place (module docstring)."""
    height, width = image_e.shape
    steps = max(1, int(math.ceil(length_px * 2)))
    t = (np.arange(steps) + 0.5) / steps - 0.5
    xs = np.clip(x_px + t * length_px * math.cos(angle_rad), 0, width - 1e-9).astype(np.int64)
    ys = np.clip(y_px + t * length_px * math.sin(angle_rad), 0, height - 1e-9).astype(np.int64)
    np.add.at(image_e, (ys, xs), charge_e / steps)


def add_cosmic_rays(image_e: NDArray[np.float64], options: CosmicRayOptions,
                    rng: np.random.Generator) -> list[tuple[float, float, float]]:
    """Deposit the random and the placed tracks, in place; returns (x_px, y_px, charge_e) of each track's middle.

    The random hits are drawn first, so placing tracks does not change them.
    """
    height, width = image_e.shape
    hits = []
    for _ in range(options.count):
        x0, y0 = rng.uniform(0, width), rng.uniform(0, height)
        length = rng.uniform(0.0, options.max_length_px)
        angle = rng.uniform(0.0, math.pi)
        charge = rng.exponential(options.charge_e)
        deposit_track(image_e, x0, y0, length, angle, charge)
        hits.append((float(np.clip(x0, 0, width)), float(np.clip(y0, 0, height)), float(charge)))
    for track in options.placed:
        _inside(track.x_px, track.y_px, image_e.shape, "placed cosmic ray")
        deposit_track(image_e, track.x_px, track.y_px, track.length_px, math.radians(track.angle_deg),
                      track.charge_e)
        hits.append((float(track.x_px), float(track.y_px), float(track.charge_e)))
    return hits
