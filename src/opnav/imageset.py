"""Image-set files (config/imagesets/*.yaml): loading, schema validation and typed access.

The schema is ``opnav/schemas/imageset.schema.yaml`` (the workflow's
``workflow/schemas/imageset.schema.yaml`` is the same file); docs/imagesets.md
describes every field. Errors name the file and the field.
"""

from __future__ import annotations

import logging
import os
import re
import warnings
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np

from opnav.camera import PinholeCamera, camera_from_dict
from opnav.errors import InputError
from opnav.frames import Frame, FramedVector
from opnav.yaml_files import load_yaml_text, read_yaml

log = logging.getLogger(__name__)

DEFAULT_CENTROID_SIGMA_PX = 0.1
"""1-σ centroid error per axis (px) assumed when neither detections nor the set give one."""


@cache
def imageset_schema() -> dict[str, Any]:
    """The image-set JSON schema (parsed once; treat as read-only)."""
    text = resources.files("opnav").joinpath("schemas/imageset.schema.yaml").read_text()
    return load_yaml_text(text)


def _field_path(error: jsonschema.ValidationError) -> str:
    parts = [str(p) for p in error.absolute_path]
    return ".".join(parts) if parts else "(top level)"


def validate_imageset(spec: Any, source: str) -> None:
    """Check ``spec`` against the image-set schema; raise InputError naming ``source`` and the field."""
    validator = jsonschema.Draft202012Validator(imageset_schema())
    errors = sorted(validator.iter_errors(spec), key=lambda e: list(e.absolute_path))
    if errors:
        first = errors[0]
        more = f" (and {len(errors) - 1} more problem(s))" if len(errors) > 1 else ""
        raise InputError(f"{source}: field {_field_path(first)}: {first.message}{more}")


_ISO_UTC = re.compile(r"^\d{4}-\d{2}-\d{2}(?:[T ]\d{2}:\d{2}(?::\d{2}(?:\.\d+)?)?)?Z?$")
"""``YYYY-MM-DD[THH:MM[:SS[.fff]]][Z]`` (a space may replace the ``T``)."""


def parse_epoch_utc(text: Any, source: str, field: str) -> Any:
    """The astropy ``Time`` (UTC) of an ISO 8601 UTC string; one-line InputError naming ``source`` and ``field``.

    ERFA's warnings (e.g. "dubious year" for a year beyond its leap-second table) are kept out of the
    output here: a malformed epoch is refused in one line, a valid one is returned.
    """
    from astropy.time import Time
    from erfa import ErfaWarning

    if not isinstance(text, str) or not _ISO_UTC.match(text.strip()):
        raise InputError(f"{source}: field {field}: {text!r} is not a UTC ISO 8601 date/time "
                         "(YYYY-MM-DDTHH:MM:SS[.fff])")
    value = text.strip().rstrip("Z")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ErfaWarning)
        try:
            return Time(value, format="isot" if "T" in value else "iso", scale="utc")
        except ValueError as error:
            lines = [line.strip() for line in str(error).splitlines() if line.strip()]
            reason = lines[-1].replace('ERFA function "dtf2d" yielded 1 of ', "").replace('"', "").replace("ErfaError: ", "")
            raise InputError(f"{source}: field {field}: {text!r} is not a valid UTC date/time ({reason})") from None


@cache
def _de421_span_jd() -> tuple[float, float, str, str]:
    """First and last TDB Julian dates of the bundled DE421 and their ISO labels (read once: immutable)."""
    from astropy.time import Time

    from opnav.ephemeris.de421 import De421Provider

    provider = De421Provider()
    try:
        first, last = provider.span_tdb
    finally:
        provider.close()
    return float(Time(first, scale="tdb").jd), float(Time(last, scale="tdb").jd), first, last


def check_epochs(spec: dict[str, Any], source: str) -> None:
    """Every image's ``epoch_utc`` is a valid UTC time and, for the bundled DE421, inside its span.

    One-line :class:`InputError` naming ``source`` and the field (``images.N.epoch_utc``) otherwise.
    """
    ephemeris = spec.get("ephemeris") or {}
    check_span = ephemeris.get("kind") == "de421" and not ephemeris.get("path")
    if _all_epochs_valid(spec["images"], check_span):  # one astropy call for all; the loop below names a bad one
        return
    for index, image in enumerate(spec["images"]):
        field = f"images.{index}.epoch_utc (image {image['id']!r})"
        epoch = parse_epoch_utc(image["epoch_utc"], source, field)
        if check_span:
            first_jd, last_jd, first, last = _de421_span_jd()
            from erfa import ErfaWarning

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ErfaWarning)
                jd = float(epoch.tdb.jd)
            if not first_jd <= jd <= last_jd:
                raise InputError(f"{source}: field {field}: {image['epoch_utc']!r} is outside the span of the "
                                 f"set's ephemeris de421 ({first} to {last} TDB)")


def _all_epochs_valid(images: list[dict[str, Any]], check_span: bool) -> bool:
    """True when every ``epoch_utc`` is a valid ISO UTC date-time (and inside DE421 when ``check_span``),
    checked in one astropy call (a set of 1000 frames: 10 ms instead of a second); False: look one by one."""
    from astropy.time import Time
    from erfa import ErfaWarning

    texts = [image.get("epoch_utc") for image in images]
    if not all(isinstance(text, str) and _ISO_UTC.match(text.strip()) and "T" in text for text in texts):
        return False
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ErfaWarning)
        try:
            epochs = Time([text.strip().rstrip("Z") for text in texts], format="isot", scale="utc")
        except ValueError:
            return False
        if not check_span:
            return True
        first_jd, last_jd, _, _ = _de421_span_jd()
        jd = epochs.tdb.jd
    return bool(((jd >= first_jd) & (jd <= last_jd)).all())


def framed_position(block: dict[str, Any]) -> FramedVector:
    """A ``{frame, origin, position_km}`` block as a FramedVector (km)."""
    return FramedVector(np.asarray(block["position_km"], dtype=float), Frame.parse(block["frame"]), block["origin"])


@dataclass(frozen=True)
class ImageSpec:
    """One image of a set, as its file describes it."""

    id: str
    epoch_utc: str
    spec: dict[str, Any]
    """The image's whole block (centroids, file, scene, truth, prior, ...)."""

    @property
    def truth(self) -> FramedVector | None:
        """True observer position, if the set knows it."""
        return framed_position(self.spec["truth"]) if "truth" in self.spec else None

    @property
    def prior(self) -> FramedVector | None:
        """A-priori observer position, if given."""
        return framed_position(self.spec["prior"]) if "prior" in self.spec else None


@dataclass(frozen=True)
class ImageSet:
    """A validated image set."""

    name: str
    path: Path
    spec: dict[str, Any]
    root: Path
    """Directory that relative paths in the file are resolved against (the project root)."""

    @property
    def source(self) -> str:
        """centroids, synthetic, file or pds."""
        return self.spec["source"]

    @property
    def camera(self) -> PinholeCamera:
        """The set's camera model."""
        return camera_from_dict(self.spec["camera"], source=f"{self.path}: camera")

    @property
    def images(self) -> list[ImageSpec]:
        """The set's images, in file order."""
        return [ImageSpec(str(block["id"]), str(block["epoch_utc"]), block) for block in self.spec["images"]]

    @property
    def scene_inputs(self) -> list[str]:
        """Files a synthetic set's rendering reads (table catalog, ephemeris table, attitude-fit tables), as written
        in the set (relative to the project root), for the workflow's ``input:`` (here, not in opnav.simulate:
        the Snakefile asks for them and importing the simulator costs 0.8 s)."""
        paths = []
        catalog = self.spec.get("star_catalog") or {}
        if catalog.get("kind") == "table" and catalog.get("path"):
            paths.append(str(catalog["path"]))
        ephemeris = self.spec.get("ephemeris") or {}
        if ephemeris.get("path"):
            paths.append(str(ephemeris["path"]))
        blocks = [self.spec.get("scene") or {}] + [image.spec.get("scene") or {} for image in self.images]
        for block in blocks:
            fit = (block.get("attitude") or {}).get("fit") or {}
            paths += [str(fit[key]) for key in ("centroids", "catalog") if key in fit]
            stars = block.get("stars") or {}
            if stars.get("catalog") and str(stars["catalog"]).lower() not in ("hipparcos", "gaia"):
                paths.append(str(stars["catalog"]))
            if (block.get("ephemeris") or {}).get("path"):
                paths.append(str(block["ephemeris"]["path"]))
        return sorted(set(paths))

    def image(self, image_id: str) -> ImageSpec:
        """The image with id ``image_id``; InputError naming the set when absent."""
        for block in self.spec["images"]:  # the blocks, not :attr:`images`: one ImageSpec, not one per image
            if str(block["id"]) == image_id:
                return ImageSpec(str(block["id"]), str(block["epoch_utc"]), block)
        raise InputError(f"{self.path}: no image with id {image_id!r}")

    def with_image_fields(self, image_id: str, **fields: Any) -> ImageSet:
        """A copy of the set whose image ``image_id`` has ``fields`` added (e.g. an attitude prior read from
        the image's own header); the file on disk is unchanged."""
        self.image(image_id)
        images = [{**block, **fields} if str(block["id"]) == image_id else block for block in self.spec["images"]]
        return ImageSet(self.name, self.path, {**self.spec, "images": images}, self.root)

    @property
    def centroid_sigma_px(self) -> float:
        """1-σ centroid error per axis assumed where the detections give none, px."""
        return float(self.spec.get("centroid_sigma_px", DEFAULT_CENTROID_SIGMA_PX))

    @property
    def light_time(self) -> bool:
        """Whether apparent directions include light time."""
        return bool(self.spec.get("corrections", {}).get("light_time", True))

    @property
    def aberration(self) -> bool:
        """Whether apparent directions include stellar aberration."""
        return bool(self.spec.get("corrections", {}).get("aberration", True))

    def resolve(self, relative: str) -> Path:
        """A path from the file, resolved against the project root; InputError if missing."""
        path = (self.root / relative).resolve()
        if not path.exists():
            raise InputError(f"{self.path}: file {relative!r} does not exist (looked for {path})")
        return path


def _checked_spec(path: Path) -> dict[str, Any]:
    """The content of an image-set file, parsed and checked (schema, name, ids, camera, epochs)."""
    spec = read_yaml(path, "image set")
    validate_imageset(spec, str(path))
    if spec["name"] != path.stem:
        raise InputError(f"{path}: field name: {spec['name']!r} must equal the file name {path.stem!r}")
    counts = Counter(str(image["id"]) for image in spec["images"])
    duplicated = sorted(i for i, count in counts.items() if count > 1)
    if duplicated:
        raise InputError(f"{path}: field images: duplicate image id(s) {duplicated}")
    camera_from_dict(spec["camera"], source=f"{path}: camera")
    check_epochs(spec, str(path))
    return spec


WORKFLOW_CACHE_DIR = Path("resources/.imagesets")
"""The ``cache_dir`` of :func:`load_imageset` in the workflow (relative to the project root: its working
directory); no image set can be named so (set names have no dot)."""

CHECKED_CACHE_VERSION = 1
"""Part of the key of :func:`load_imageset`'s cache: raise it when the checks of :func:`_checked_spec` change."""


def _cached_checked_spec(path: Path, cache_dir: Path) -> dict[str, Any]:
    """:func:`_checked_spec` through a cache of checked contents (:func:`load_imageset`)."""
    import hashlib
    import json

    try:
        content = path.read_bytes()
    except OSError as failure:
        raise InputError(f"{path}: cannot read image set: {failure.strerror}") from None
    schema = resources.files("opnav").joinpath("schemas/imageset.schema.yaml").read_bytes()
    key = hashlib.sha256(b"%d\0%s\0%s" % (CHECKED_CACHE_VERSION, schema, content)).hexdigest()[:32]
    cached = cache_dir / f"{path.stem}-{key}.json"
    try:
        return json.loads(cached.read_text())
    except (OSError, ValueError):  # absent, or unreadable/partial: checked again below
        pass
    spec = _checked_spec(path)
    text = json.dumps(spec)
    if json.loads(text) != spec:  # e.g. non-string mapping keys: no faithful JSON copy, not cached
        return spec
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
        partial = cached.with_name(f"{cached.name}.{os.getpid()}.part")
        partial.write_text(text)
        partial.replace(cached)
        for stale in cache_dir.glob(f"{path.stem}-*.json"):  # earlier contents of the same file
            if stale != cached:
                stale.unlink(missing_ok=True)
    except OSError as failure:  # a read-only project still loads its sets
        log.warning("%s: image-set cache not written (%s)", cache_dir, failure)
    return spec


def load_imageset(path: str | Path, root: str | Path | None = None,
                  cache_dir: str | Path | None = None) -> ImageSet:
    """Read and validate an image-set file. ``root`` defaults to the directory above ``config/``.

    ``cache_dir`` (the workflow's ``resources/.imagesets``): where the checked content of the file is kept,
    as JSON named by the SHA-256 of the file's bytes, the schema and :data:`CHECKED_CACHE_VERSION`; a later
    load of the same bytes reads it instead of parsing and validating the YAML again (1.3 s of CPU for a set
    of 1000 images, in the Snakemake process and in every chunk job). The cache holds only what these bytes
    determine: the star catalog and the root are resolved on every load.
    """
    path = Path(path)
    spec = _checked_spec(path) if cache_dir is None else _cached_checked_spec(path, Path(cache_dir))
    if root is None:
        root = path.resolve().parent.parent.parent if path.resolve().parent.name == "imagesets" else Path.cwd()
    root = Path(root).resolve()
    from opnav.catalog import resolve_star_catalog  # scipy-backed module: imported when a set is loaded

    spec["star_catalog"] = resolve_star_catalog(spec["star_catalog"], spec["name"], root)
    return ImageSet(spec["name"], path, spec, root)


def load_imagesets(names: Iterable[str], directory: str | Path, config: str = "config/config.yaml",
                   cache_dir: str | Path | None = None) -> dict[str, ImageSet]:
    """The image sets ``names`` from ``directory``/NAME.yaml, validated (checked once per file content with
    ``cache_dir``: :func:`load_imageset`); InputError naming ``config`` for a name without a file, or the set's
    file and field for a bad set (the workflow's start)."""
    directory = Path(directory)
    sets = {}
    for name in names:
        path = directory / f"{name}.yaml"
        if not path.exists():
            raise InputError(f"{config}: field imagesets: no image set file {path}")
        sets[name] = load_imageset(path, cache_dir=cache_dir)
    return sets
