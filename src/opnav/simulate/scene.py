"""The scene description of :func:`opnav.simulate.simulate`: parsing, validation, typed access.

A scene is a mapping (a YAML file for ``opnav simulate scene.yaml``, or the
``scene:`` blocks of a synthetic image set merged with the image's own) with
the keys documented, with units and frames, in docs/scene.md::

    epoch_utc, camera, observer, attitude, stars, bodies, ephemeris, sun,
    corrections, photometry, detector, seed

Parsing checks every key and value and raises :class:`opnav.errors.InputError`
naming the source and the field (``scene.yaml: field detector.full_well_e:
...``). Nothing is computed here; :mod:`opnav.simulate.geometry` turns the
scene into pixel positions and :mod:`opnav.simulate.detector` into pixels.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from opnav.camera import PinholeCamera, camera_from_dict
from opnav.catalog import epoch_to_jyear
from opnav.errors import InputError
from opnav.frames import Frame, FramedVector
from opnav.simulate.detector import DetectorOptions, coerce_fields
from opnav.yaml_files import read_yaml

SCENE_KEYS = {"epoch_utc", "time_tag_error_s", "camera", "observer", "attitude", "stars", "bodies", "ephemeris",
              "sun", "corrections", "photometry", "detector", "seed", "description"}
SCATTERING_LAWS = ("lambert", "lommel_seeliger")
DRAW_MODES = ("auto", "disk", "point")


def _fail(source: str, where: str, problem: str) -> InputError:
    return InputError(f"{source}: field {where}: {problem}")


def _number(value: Any, source: str, where: str, *, positive: bool = False, non_negative: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _fail(source, where, f"must be a finite number, got {value!r}")
    if positive and not value > 0:
        raise _fail(source, where, f"must be > 0, got {value!r}")
    if non_negative and value < 0:
        raise _fail(source, where, f"must be >= 0, got {value!r}")
    return float(value)


def _mapping(value: Any, source: str, where: str, allowed: set[str]) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise _fail(source, where, f"must be a mapping, got {type(value).__name__}")
    unknown = sorted(set(value) - allowed)
    if unknown:
        raise _fail(source, where, f"unknown key(s) {unknown}; allowed: {sorted(allowed)}")
    return dict(value)


def _vector(value: Any, source: str, where: str) -> np.ndarray:
    array = np.asarray(value, dtype=float) if isinstance(value, (list, tuple)) else None
    if array is None or array.shape != (3,) or not np.all(np.isfinite(array)):
        raise _fail(source, where, f"must be a list of 3 finite numbers, got {value!r}")
    return array


def _framed(value: Any, source: str, where: str, *, with_sigma: bool = False) -> tuple[FramedVector, np.ndarray | None]:
    allowed = {"frame", "origin", "position_km", "velocity_km_s"} | ({"sigma_km"} if with_sigma else set())
    block = _mapping(value, source, where, allowed)
    for key in ("frame", "origin", "position_km"):
        if key not in block:
            raise _fail(source, f"{where}.{key}", "is required (every vector states its frame and origin)")
    try:
        frame = Frame.parse(block["frame"])
    except InputError as error:
        raise _fail(source, f"{where}.frame", str(error)) from None
    position = FramedVector(_vector(block["position_km"], source, f"{where}.position_km"), frame, block["origin"])
    velocity = None
    if block.get("velocity_km_s") is not None:
        velocity = _vector(block["velocity_km_s"], source, f"{where}.velocity_km_s")
    return position, velocity


@dataclass(frozen=True)
class AttitudeSpec:
    """How the camera is pointed: exactly one of the three forms is set."""

    radec_roll_deg: tuple[float, float, float] | None = None
    """Boresight RA, Dec and roll, degrees, ICRF (roll as in :mod:`opnav.attitude`)."""
    quaternion: tuple[float, float, float, float] | None = None
    """Scalar-first quaternion (q_w, q_x, q_y, q_z) of the rotation ICRF -> camera."""
    fit_centroids: Path | None = None
    """Centroid table (name, kind, star_id, x_px, y_px): the attitude is the Wahba fit of its stars ..."""
    fit_catalog: Path | None = None
    """... to this table catalog (star_id, ra_deg, dec_deg, frame)."""


@dataclass(frozen=True)
class StarsSpec:
    """Which catalog stars are rendered."""

    catalog: str | None = None
    """``hipparcos``, ``gaia`` or a table-catalog path (opnav.catalog); None renders no stars."""
    mag_limit: float | None = None
    """Faintest catalog magnitude rendered (None = all)."""
    ids: tuple[str, ...] | None = None
    """Render only these star ids (an unknown id is an error)."""
    default_mag: float | None = None
    """Magnitude given to stars the catalog has none for; None = such stars are skipped (logged)."""
    margin_px: float = 8.0
    """Stars up to this far outside the frame are drawn too (their PSF wings fall inside), px."""


@dataclass(frozen=True)
class BodySpec:
    """One solar-system body of the scene."""

    name: str
    position: FramedVector | None = None
    """Geometric position (km) with frame and origin; None = from the scene's ephemeris."""
    mag: float | None = None
    """Apparent magnitude in the detector band; None = from radius, albedo and geometry."""
    radius_km: float | None = None
    """Mean radius, km (needed for the albedo model and for drawing a resolved disk)."""
    geometric_albedo: float | None = None
    """Geometric albedo p in the detector band (dimensionless)."""
    scattering: str = "lambert"
    """``lambert`` or ``lommel_seeliger``: disk shading and phase function."""
    draw: str = "auto"
    """``auto``: a shaded disk when the apparent radius exceeds the PSF σ, else a point at the figure centre;
    ``disk``: always a shaded disk (needs ``radius_km``; its brightness centroid then carries the phase offset
    even when the disk is smaller than the PSF); ``point``: always a point at the figure centre."""


@dataclass(frozen=True)
class PhotometryOptions:
    """From magnitudes to electrons: N_e = zero_point_e_s · exposure_s · 10^(−0.4 m)."""

    exposure_s: float = 1.0
    """Exposure time, seconds (must be > 0)."""
    zero_point_e_s: float = 1.0e6
    """Electrons per second collected from a magnitude-0 source (whole PSF), e⁻/s."""
    sky_e_s_px: float = 0.0
    """Uniform sky / stray-light background, e⁻ per second per pixel."""
    sun_mag: float = -26.74
    """Apparent magnitude of the Sun at 1 au in the detector band (V: −26.74), for the albedo model."""


@dataclass(frozen=True)
class Scene:
    """A validated scene (docs/scene.md). Vectors keep their frames; conversion is done in geometry."""

    epoch_utc: str
    """Epoch of the geometry, UTC ISO 8601."""
    camera: PinholeCamera
    observer: FramedVector
    attitude: AttitudeSpec
    observer_velocity_km_s: np.ndarray | None = None
    """Observer velocity (km/s) in the observer block's frame, for stellar aberration."""
    stars: StarsSpec = field(default_factory=StarsSpec)
    bodies: tuple[BodySpec, ...] = ()
    ephemeris: dict[str, Any] | None = None
    """An ``ephemeris:`` block for opnav.ephemeris.make_provider (bodies without a position)."""
    sun: FramedVector | None = None
    """Sun position; None = zero when the observer's origin is the Sun, else from the ephemeris."""
    light_time: bool = False
    aberration: bool = False
    photometry: PhotometryOptions = field(default_factory=PhotometryOptions)
    detector: DetectorOptions = field(default_factory=DetectorOptions)
    seed: int = 0
    """Seed of the numpy Generator of every random draw (noise, cosmic rays)."""
    time_tag_error_s: float = 0.0
    """A clock error, s: the frame's DATE-OBS says ``epoch_utc`` + this while the geometry is at ``epoch_utc``
    (0 = a correct time tag)."""
    root: Path = Path(".")
    """Directory that relative paths (catalogs, ephemeris tables) are resolved against."""
    source: str = "scene"
    """Where the scene came from, for messages."""

    @property
    def time_tag_utc(self) -> str:
        """What the frame's DATE-OBS says: ``epoch_utc`` + ``time_tag_error_s`` (UTC ISO)."""
        if self.time_tag_error_s == 0.0:
            return self.epoch_utc
        from opnav.ephemeris.base import shift_epoch_utc

        return str(shift_epoch_utc(self.epoch_utc, self.time_tag_error_s))


def _dataclass_from(cls: type, block: dict[str, Any], source: str, where: str) -> Any:
    allowed = {f.name for f in fields(cls)}
    block = coerce_fields(cls, _mapping(block, source, where, allowed), f"{source}: field {where}")
    try:
        return cls(**block)
    except TypeError as error:
        raise _fail(source, where, str(error)) from None


def _parse_attitude(value: Any, source: str, root: Path) -> AttitudeSpec:
    block = _mapping(value, source, "attitude", {"ra_deg", "dec_deg", "roll_deg", "quaternion", "fit"})
    forms = [name for name, present in (("ra_deg/dec_deg/roll_deg", "ra_deg" in block or "dec_deg" in block),
                                        ("quaternion", "quaternion" in block), ("fit", "fit" in block)) if present]
    if len(forms) != 1:
        raise _fail(source, "attitude", f"give exactly one of ra_deg/dec_deg/roll_deg, quaternion or fit; got {forms or 'none'}")
    if "quaternion" in block:
        q = block["quaternion"]
        if not isinstance(q, (list, tuple)) or len(q) != 4:
            raise _fail(source, "attitude.quaternion", f"must be [q_w, q_x, q_y, q_z], got {q!r}")
        values = tuple(_number(c, source, "attitude.quaternion") for c in q)
        norm = math.sqrt(sum(c * c for c in values))
        if abs(norm - 1.0) > 1e-6:
            raise _fail(source, "attitude.quaternion", f"must be a unit quaternion, its norm is {norm:.9g}")
        return AttitudeSpec(quaternion=values)
    if "fit" in block:
        fit = _mapping(block["fit"], source, "attitude.fit", {"centroids", "catalog"})
        if not {"centroids", "catalog"} <= set(fit):
            raise _fail(source, "attitude.fit", "needs both 'centroids' (table) and 'catalog' (table catalog)")
        return AttitudeSpec(fit_centroids=root / str(fit["centroids"]), fit_catalog=root / str(fit["catalog"]))
    for key in ("ra_deg", "dec_deg"):
        if key not in block:
            raise _fail(source, f"attitude.{key}", "is required with the RA/Dec/roll form")
    ra = _number(block["ra_deg"], source, "attitude.ra_deg")
    dec = _number(block["dec_deg"], source, "attitude.dec_deg")
    roll = _number(block.get("roll_deg", 0.0), source, "attitude.roll_deg")
    if abs(dec) > 90.0:
        raise _fail(source, "attitude.dec_deg", f"must be within [-90, 90], got {dec}")
    return AttitudeSpec(radec_roll_deg=(ra, dec, roll))


def _parse_stars(value: Any, source: str, root: Path) -> StarsSpec:
    block = _mapping(value, source, "stars", {"catalog", "mag_limit", "ids", "default_mag", "margin_px"})
    catalog = block.get("catalog")
    if catalog is not None:
        catalog = str(catalog)
        if catalog.lower() not in ("hipparcos", "gaia"):
            catalog = str(root / catalog)
    ids = block.get("ids")
    if ids is not None:
        if not isinstance(ids, (list, tuple)) or not ids:
            raise _fail(source, "stars.ids", "must be a non-empty list of star ids")
        ids = tuple(str(i) for i in ids)
    limit = block.get("mag_limit")
    default = block.get("default_mag")
    margin = _number(block.get("margin_px", 8.0), source, "stars.margin_px", non_negative=True)
    return StarsSpec(catalog, None if limit is None else _number(limit, source, "stars.mag_limit"), ids,
                     None if default is None else _number(default, source, "stars.default_mag"), margin)


def _parse_body(value: Any, source: str, where: str) -> BodySpec:
    block = _mapping(value, source, where, {"name", "position", "mag", "radius_km", "geometric_albedo", "scattering",
                                            "draw"})
    if not block.get("name"):
        raise _fail(source, f"{where}.name", "is required")
    position = _framed(block["position"], source, f"{where}.position")[0] if "position" in block else None
    mag = None if block.get("mag") is None else _number(block["mag"], source, f"{where}.mag")
    radius = None if block.get("radius_km") is None else _number(block["radius_km"], source, f"{where}.radius_km", positive=True)
    albedo = block.get("geometric_albedo")
    albedo = None if albedo is None else _number(albedo, source, f"{where}.geometric_albedo", positive=True)
    if mag is None and (radius is None or albedo is None):
        raise _fail(source, where, "give either mag, or radius_km and geometric_albedo")
    law = str(block.get("scattering", "lambert")).lower()
    if law not in SCATTERING_LAWS:
        raise _fail(source, f"{where}.scattering", f"must be one of {SCATTERING_LAWS}, got {law!r}")
    draw = str(block.get("draw", "auto")).lower()
    if draw not in DRAW_MODES:
        raise _fail(source, f"{where}.draw", f"must be one of {DRAW_MODES}, got {draw!r}")
    if draw == "disk" and radius is None:
        raise _fail(source, f"{where}.draw", "disk needs radius_km")
    return BodySpec(str(block["name"]), position, mag, radius, albedo, law, draw)


def parse_scene(spec: Mapping[str, Any], source: str = "scene", root: str | Path = ".") -> Scene:
    """Validate a scene mapping (docs/scene.md) into a :class:`Scene`; InputError names ``source`` and the field."""
    root = Path(root)
    spec = _mapping(spec, source, "(top level)", SCENE_KEYS)
    for key in ("epoch_utc", "camera", "observer", "attitude"):
        if key not in spec:
            raise _fail(source, key, "is required")
    epoch = str(spec["epoch_utc"])
    try:
        epoch_to_jyear(epoch)
    except InputError as error:
        raise _fail(source, "epoch_utc", str(error)) from None
    camera = camera_from_dict(spec["camera"], source=f"{source}: camera")
    observer, velocity = _framed(spec["observer"], source, "observer", with_sigma=True)
    bodies_raw = spec.get("bodies") or []
    if not isinstance(bodies_raw, list):
        raise _fail(source, "bodies", "must be a list of body blocks")
    bodies = tuple(_parse_body(b, source, f"bodies[{i}]") for i, b in enumerate(bodies_raw))
    names = [b.name.lower() for b in bodies]
    if len(set(names)) != len(names):
        raise _fail(source, "bodies", "body names must be unique")
    ephemeris = spec.get("ephemeris")
    if ephemeris is not None and not isinstance(ephemeris, Mapping):
        raise _fail(source, "ephemeris", "must be a mapping such as {kind: table, path: FILE}")
    corrections = _mapping(spec.get("corrections"), source, "corrections", {"light_time", "aberration"})
    photometry = _dataclass_from(PhotometryOptions, spec.get("photometry") or {}, source, "photometry")
    if not photometry.exposure_s > 0:
        raise _fail(source, "photometry.exposure_s", f"must be > 0 s, got {photometry.exposure_s}")
    if not photometry.zero_point_e_s > 0 or photometry.sky_e_s_px < 0:
        raise _fail(source, "photometry", "zero_point_e_s must be > 0 and sky_e_s_px >= 0")
    detector = DetectorOptions.from_mapping(spec.get("detector") or {}, f"{source}: field detector")
    time_tag_error = _number(spec.get("time_tag_error_s", 0.0), source, "time_tag_error_s")
    seed = spec.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _fail(source, "seed", f"must be a non-negative integer, got {seed!r}")
    return Scene(
        epoch_utc=epoch, camera=camera, observer=observer, attitude=_parse_attitude(spec["attitude"], source, root),
        observer_velocity_km_s=velocity, stars=_parse_stars(spec.get("stars"), source, root), bodies=bodies,
        ephemeris=None if ephemeris is None else dict(ephemeris),
        sun=_framed(spec["sun"], source, "sun")[0] if spec.get("sun") is not None else None,
        light_time=bool(corrections.get("light_time", False)), aberration=bool(corrections.get("aberration", False)),
        photometry=photometry, detector=detector, seed=seed, time_tag_error_s=time_tag_error, root=root,
        source=source)


def load_scene(path: str | Path, root: str | Path | None = None) -> Scene:
    """Read a scene YAML file; relative paths inside are taken from ``root`` (default: the current directory)."""
    path = Path(path)
    spec = read_yaml(path, "scene file")
    return parse_scene(spec, source=str(path), root=Path.cwd() if root is None else root)


def merge_blocks(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """Deep merge of two scene mappings: nested mappings merge, anything else in ``override`` wins."""
    out = copy.deepcopy(dict(base))
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge_blocks(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def scene_spec_from_imageset(imageset: Any, image_id: str) -> dict[str, Any]:
    """The scene mapping of one image of a synthetic image set (docs/scene.md, "In an image set").

    The set's ``scene:`` merged with the image's ``scene:``; then, where the
    scene does not say: ``epoch_utc`` from the image, ``camera`` from the set,
    ``observer`` from the image's ``truth``, ``stars.catalog`` (and
    ``mag_limit``) from ``star_catalog``, ``ephemeris`` and ``corrections``
    from the set, and ``seed`` = the set's seed plus the image's index.
    """
    image = imageset.image(image_id)
    spec = merge_blocks(imageset.spec.get("scene") or {}, image.spec.get("scene") or {})
    spec.setdefault("epoch_utc", image.epoch_utc)
    spec.setdefault("camera", imageset.spec["camera"])
    if "observer" not in spec:
        if "truth" not in image.spec:
            raise InputError(f"{imageset.path}: image {image_id}: a synthetic image needs scene.observer or truth")
        spec["observer"] = {k: v for k, v in image.spec["truth"].items() if k != "sigma_km"}
    stars = dict(spec.get("stars") or {})
    catalog = imageset.spec.get("star_catalog", {})
    if "catalog" not in stars and catalog:
        stars["catalog"] = catalog["path"] if catalog.get("kind") == "table" else catalog.get("kind")
        if "mag_limit" in catalog and "mag_limit" not in stars:
            stars["mag_limit"] = catalog["mag_limit"]
    spec["stars"] = stars
    spec.setdefault("ephemeris", imageset.spec.get("ephemeris"))
    corrections = imageset.spec.get("corrections", {})
    spec.setdefault("corrections", {"light_time": corrections.get("light_time", True),
                                    "aberration": corrections.get("aberration", True)})
    index = [i.id for i in imageset.images].index(image_id)
    spec["seed"] = int(spec.get("seed", 0)) + index
    return spec


def scene_from_imageset(imageset: Any, image_id: str) -> Scene:
    """The validated :class:`Scene` of one image of a synthetic image set (an :class:`opnav.imageset.ImageSet`)."""
    if imageset.source != "synthetic":
        raise InputError(f"{imageset.path}: source is {imageset.source!r}; only 'synthetic' sets are rendered")
    spec = scene_spec_from_imageset(imageset, image_id)
    return parse_scene(spec, source=f"{imageset.path}: image {image_id}: scene", root=imageset.root)
