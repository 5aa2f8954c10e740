"""Star identification of one image of an image set, for the workflow (workflow/rules/starid.smk).

The set's ``star_catalog: {kind: hipparcos|gaia|table, path?, mag_limit?}`` gives the
catalog; its optional ``starid:`` block gives :class:`StarIdOptions` fields plus
``prior: {ra_deg, dec_deg, roll_deg, sigma_deg?, roll_sigma_deg?}`` or
``prior: {quaternion, quaternion_order, quaternion_direction, instrument_to_camera?,
sigma_deg?, roll_sigma_deg?}`` (an a-priori attitude for every image; the
quaternion's conventions are explicit, see :mod:`opnav.starid.prior`); an image's
own ``attitude_prior:`` block (same keys) overrides it. A prior switches
``mode: auto`` to tracking.

An image without a solution does not stop the workflow: its stars table is
empty and its attitude table holds the marker row of
:func:`opnav.starid.no_solution_attitude_table` (NaN values, ``n_stars`` 0,
``method`` ``none``, the reason in ``reason`` and in the metadata key
``opnav.starid_error``), and the reason is logged at ERROR.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from opnav.errors import InputError, NoSolutionError
from opnav.imageset import ImageSet
from opnav.tables import empty_table, read_table, write_table

log = logging.getLogger(__name__)

RADEC_KEYS = ("ra_deg", "dec_deg", "roll_deg")
QUATERNION_KEYS = ("quaternion", "quaternion_order", "quaternion_direction", "instrument_to_camera")
SIGMA_KEYS = ("sigma_deg", "roll_sigma_deg")
PRIOR_KEYS = {*RADEC_KEYS, *QUATERNION_KEYS, *SIGMA_KEYS}


def _prior_number(block: dict[str, Any], key: str, source: str) -> float:
    value = block[key]
    if isinstance(value, bool):
        raise InputError(f"{source}: attitude prior {key} must be a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{source}: attitude prior {key} must be a number, got {value!r}") from None
    if not np.isfinite(number):
        raise InputError(f"{source}: attitude prior {key} must be finite, got {value!r}")
    return number


def _prior_options(block: Any, source: str) -> dict[str, Any]:
    """``identify_stars`` options of an ``attitude_prior`` block: boresight/roll or quaternion form (docs/imagesets.md).

    The RA/Dec/roll form gives ``prior_radec_roll_deg``; the quaternion form gives ``prior_matrix``
    (:func:`opnav.starid.prior.prior_from_quaternion`). Every bad combination is an InputError naming ``source``.
    """
    from opnav.starid.prior import QUATERNION_DIRECTIONS, QUATERNION_ORDERS, prior_from_quaternion

    if not isinstance(block, dict):
        raise InputError(f"{source}: attitude prior must be a mapping, got {block!r}")
    unknown = set(block) - PRIOR_KEYS
    if unknown:
        raise InputError(f"{source}: attitude prior has unknown key(s) {sorted(unknown)}; known: {sorted(PRIOR_KEYS)}")
    radec = [k for k in RADEC_KEYS if k in block]
    quaternion = [k for k in QUATERNION_KEYS if k in block]
    if radec and quaternion:
        raise InputError(f"{source}: attitude prior gives both {radec} and {quaternion}: give either ra_deg, "
                         "dec_deg, roll_deg or a quaternion (with quaternion_order, quaternion_direction), not both")
    options: dict[str, Any] = {}
    if radec:
        missing = [k for k in RADEC_KEYS if k not in block]
        if missing:
            raise InputError(f"{source}: attitude prior needs ra_deg, dec_deg and roll_deg together; missing {missing}")
        ra, dec, roll = (_prior_number(block, k, source) for k in RADEC_KEYS)
        if not -90.0 <= dec <= 90.0:
            raise InputError(f"{source}: attitude prior dec_deg {dec} is outside [-90, 90]")
        options["prior_radec_roll_deg"] = (ra, dec, roll)
    elif quaternion:
        missing = [k for k in QUATERNION_KEYS[:3] if k not in block]
        if missing:
            raise InputError(f"{source}: a quaternion attitude prior needs quaternion, quaternion_order "
                             f"({' or '.join(QUATERNION_ORDERS)}) and quaternion_direction "
                             f"({' or '.join(QUATERNION_DIRECTIONS)}); missing {missing}")
        options["prior_matrix"] = prior_from_quaternion(
            block["quaternion"], block["quaternion_order"], block["quaternion_direction"],
            block.get("instrument_to_camera"), source=f"{source}: attitude prior")
    else:
        raise InputError(f"{source}: attitude prior needs ra_deg, dec_deg, roll_deg or a quaternion "
                         f"(with quaternion_order, quaternion_direction); got keys {sorted(block)}")
    for key, option in (("sigma_deg", "prior_sigma_deg"), ("roll_sigma_deg", "prior_roll_sigma_deg")):
        if key in block:
            value = _prior_number(block, key, source)
            if not value > 0:
                raise InputError(f"{source}: attitude prior {key} must be positive, got {value}")
            options[option] = value
    return options


def starid_options(imageset: ImageSet, image_id: str) -> dict[str, Any]:
    """``identify_stars`` keyword options for one image of ``imageset`` (module docstring)."""
    image = imageset.image(image_id)
    catalog_block = imageset.spec["star_catalog"]
    kind = catalog_block["kind"]
    if kind == "table":
        if "path" not in catalog_block:
            raise InputError(f"{imageset.path}: star_catalog: kind table needs a path")
        catalog: str = str(imageset.resolve(catalog_block["path"]))
    elif kind in ("hipparcos", "gaia"):
        catalog = kind
    else:
        raise InputError(f"{imageset.path}: star_catalog: kind {kind!r} is not supported by star ID yet "
                         "(hipparcos, gaia or table)")
    block = dict(imageset.spec.get("starid") or {})
    options: dict[str, Any] = {"catalog": catalog, "epoch_utc": image.epoch_utc,
                               "centroid_sigma_px": imageset.centroid_sigma_px}
    if "mag_limit" in catalog_block:
        options["mag_limit"] = float(catalog_block["mag_limit"])
    prior_block = block.pop("prior", None)
    options.update(block)
    if "attitude_prior" in image.spec:
        prior_block = image.spec["attitude_prior"]
    if prior_block is not None:
        options.update(_prior_options(prior_block, f"{imageset.path}: image {image_id}"))
    return options


def run_starid(detections_path: str | Path, imageset: ImageSet, image_id: str, stars_path: str | Path,
               attitude_path: str | Path) -> bool:
    """Identify the stars of one image and write both tables; False (tables with the marker) when unsolved."""
    from opnav.starid import attitude_table, identify_stars, no_solution_attitude_table

    detections = read_table(detections_path, "detections")
    options = starid_options(imageset, image_id)
    try:
        stars, attitude = identify_stars(detections, imageset.camera, **options)
    except NoSolutionError as error:
        reason = f"{imageset.name}/{image_id}: no star-ID solution: {error}"
        log.error("%s", reason)
        write_table(empty_table("stars"), stars_path, "stars", frame="ICRF",
                    extra_metadata={"opnav.starid_error": reason})
        write_table(no_solution_attitude_table(str(error)), attitude_path, "attitude", frame="ICRF",
                    extra_metadata={"opnav.starid_error": reason})
        return False
    log.info("%s/%s: %d stars, %s, sigma %.2f arcsec", imageset.name, image_id, len(stars), attitude.method,
             attitude.sigma_arcsec)
    write_table(stars, stars_path, "stars", frame="ICRF")
    write_table(attitude_table(attitude), attitude_path, "attitude", frame="ICRF")
    return True
