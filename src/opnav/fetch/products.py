"""The workflow's PDS steps for one image set: index → candidates → labels → selection → data → images.

Each function is one Snakemake job (workflow/rules/fetch.smk); paths are
given by the rule. Network access goes through :func:`opnav.fetch.http.download`
with the workflow's :class:`~opnav.fetch.http.FetchPolicy` (offline refuses).

The set's ``pds`` block (schema: ``opnav/schemas/imageset.schema.yaml``)::

    pds:
      index_label_url: https://pds-rings.seti.org/holdings/metadata/NHxxLO_xxxx/NHPELO_2001/NHPELO_2001_index.lbl
      index_table_url: ...index.tab        # default: the label URL with .lbl → .tab
      volume_url: https://pds-rings.seti.org/holdings/volumes/NHxxLO_xxxx/NHPELO_2001
      time_tolerance_s: 1.5                # image time vs exposure interval
      binning: 4                           # 4×4 → 256×256
      apids: [...]                         # optional TELEMETRY_APPLICATION_ID filter
      max_candidates: 4                    # labels fetched per image to find the binning

An image may name its product directly with ``product_id:
lor_0284457478_0x633_sci`` and ``file_specification: data/.../x.lbl``; it
then skips the time match.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from opnav.errors import InputError
from opnav.fetch import lorri, pds
from opnav.fetch.http import FetchPolicy, download
from opnav.fetch.provenance import is_verified, write_sidecar

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PdsSource:
    """An image set's ``pds`` block (module docstring)."""

    index_label_url: str
    index_table_url: str
    volume_url: str
    time_tolerance_s: float = 1.5
    binning: int = 4
    apids: tuple[str, ...] = ()
    max_candidates: int = 4

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any], source: str = "image set") -> PdsSource:
        """From an image set's ``pds`` mapping; InputError naming ``source`` when a field is missing."""
        try:
            label_url = str(spec["index_label_url"])
            volume_url = str(spec["volume_url"])
        except (KeyError, TypeError):
            raise InputError(f"{source}: field pds needs index_label_url and volume_url") from None
        table_url = str(spec.get("index_table_url") or (label_url[:-4] + ".tab" if label_url.lower().endswith(".lbl")
                                                        else ""))
        if not table_url:
            raise InputError(f"{source}: field pds.index_table_url is needed when the label URL does not end in .lbl")
        return cls(label_url, table_url, volume_url, float(spec.get("time_tolerance_s", 1.5)),
                   int(spec.get("binning", 4)), tuple(spec.get("apids", ()) or ()), int(spec.get("max_candidates", 4)))


def fetch_index(source: PdsSource, label_out: str | Path, table_out: str | Path, policy: FetchPolicy) -> None:
    """Download the index label, then its table, checking the table's size against the label."""
    download(source.index_label_url, label_out, policy, product="index label")
    label = pds.read_label(label_out)
    layout = pds.table_layout(label, str(label_out))
    download(source.index_table_url, table_out, policy, product="index table",
             expected_size=layout.rows * layout.row_bytes)


def write_candidates(source: PdsSource, images: Sequence[Mapping[str, Any]], index_label: str | Path,
                     index_table: str | Path, out: str | Path) -> pd.DataFrame:
    """Candidates per image (:func:`opnav.fetch.pds.select_candidates`) as CSV; images with a product_id pass."""
    named = [img for img in images if img.get("product_id")]
    timed = [(str(img["id"]), str(img["epoch_utc"])) for img in images if not img.get("product_id")]
    frames = []
    if timed:
        index = pds.read_index(index_label, index_table)
        frames.append(pds.select_candidates(index, timed, source.time_tolerance_s, source.apids or None,
                                            source.max_candidates, str(index_table)))
    for img in named:
        spec = str(img.get("file_specification", ""))
        if not spec:
            raise InputError(f"image {img['id']}: product_id needs file_specification (the label path in the volume)")
        frames.append(pd.DataFrame([{"image": str(img["id"]), "rank": 0, "product": pds.product_name(spec),
                                     "file_specification": spec, "start_time": "", "stop_time": "",
                                     "delta_s": 0.0, "apid": ""}]))
    table = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=pds.CANDIDATE_COLUMNS)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(out, index=False)
    for image, rows in table.groupby("image"):
        log.info("image %s: %d candidate(s), nearest %s at %.3f s", image, len(rows), rows["product"].iloc[0],
                 rows["delta_s"].iloc[0])
    return table


def read_csv(path: str | Path) -> pd.DataFrame:
    """A candidates/selection CSV written by this module (strings kept as strings)."""
    return pd.read_csv(path, dtype=str, keep_default_na=False)


def candidate_products(candidates_csv: str | Path) -> list[str]:
    """Distinct candidate product names, in file order."""
    return list(dict.fromkeys(read_csv(candidates_csv)["product"]))


def _product_row(table_csv: str | Path, product: str, missing: str) -> pd.Series:
    """The first row of ``table_csv`` for ``product``; InputError "<file>: product <p> <missing>" if none."""
    rows = read_csv(table_csv)
    rows = rows[rows["product"] == product]
    if rows.empty:
        raise InputError(f"{table_csv}: product {product} {missing}")
    return rows.iloc[0]


def fetch_product_label(source: PdsSource, candidates_csv: str | Path, product: str, out: str | Path,
                        policy: FetchPolicy) -> None:
    """Download one product's label (its URL from the candidates table)."""
    row = _product_row(candidates_csv, product, "is not a candidate")
    url = pds.product_label_url(source.volume_url, row["file_specification"])
    download(url, out, policy, product=f"{product} label")


def write_selection(candidates_csv: str | Path, labels: Mapping[str, str | Path], binning: int,
                    out: str | Path) -> pd.DataFrame:
    """Per image, the chosen product (wanted binning, nearest in time) and its data file and size, as CSV."""
    candidates = read_csv(candidates_csv)
    candidates["rank"] = candidates["rank"].astype(int)
    parsed = {product: pds.product_label(pds.read_label(path), str(path)) for product, path in labels.items()}
    rows = []
    for image in dict.fromkeys(candidates["image"]):
        product = pds.choose_product(candidates, parsed, binning, image)
        label = parsed[product]
        row = candidates[(candidates["image"] == image) & (candidates["product"] == product)].iloc[0]
        rows.append({"image": image, "product": product, "file_specification": row["file_specification"],
                     "data_file": label.data_file, "expected_bytes": label.expected_bytes or "",
                     "lines": label.lines, "line_samples": label.line_samples, "delta_s": row["delta_s"]})
    table = pd.DataFrame(rows)
    table.to_csv(out, index=False)
    return table


def selected_product(selection_csv: str | Path, image: str) -> str:
    """The product chosen for ``image``; InputError if the selection lacks it."""
    rows = read_csv(selection_csv)
    rows = rows[rows["image"] == image]
    if rows.empty:
        raise InputError(f"{selection_csv}: no product selected for image {image}")
    return rows["product"].iloc[0]


def fetch_product_data(source: PdsSource, selection_csv: str | Path, product: str, out: str | Path,
                       policy: FetchPolicy) -> None:
    """Download the FITS file a selected product's label points to, checking its stated size."""
    row = _product_row(selection_csv, product, "was not selected")
    label_url = pds.product_label_url(source.volume_url, row["file_specification"])
    expected = int(row["expected_bytes"]) if row["expected_bytes"] else None
    download(pds.data_file_url(label_url, row["data_file"]), out, policy, product=product, expected_size=expected)


def make_image(fits_path: str | Path, label_path: str | Path, image_id: str, fits_out: str | Path,
               label_out: str | Path, metadata_out: str | Path) -> dict[str, Any]:
    """Write the image in opnav orientation (FITS), a copy of its label, and its metadata (JSON).

    The FITS primary HDU holds float32 pixels with row 0 at the top and the
    original header with the WCS re-oriented (:func:`opnav.fetch.lorri.to_opnav_orientation`).
    The JSON holds :class:`~opnav.fetch.lorri.LorriMetadata` (with the raw SPCQ*
    quaternion, ``header_quaternion_j2000_to_lorri_wxyz``) plus the WCS prior
    attitude (``prior_attitude``: ICRF → camera uvw, scalar-first quaternion,
    boresight RA/Dec/roll) and beside it the prior from the header quaternion
    (``prior_attitude_quaternion``: the same fields, the conventions used and its
    difference from the WCS prior in arcsec; null when the header has no usable
    quaternion).
    """
    from astropy.io import fits

    label = pds.product_label(pds.read_label(label_path), str(label_path))
    try:
        with fits.open(fits_path, memmap=False) as hdus:
            data = np.asarray(hdus[0].data, dtype=np.float32)
            header = hdus[0].header.copy()
    except (OSError, ValueError, TypeError, IndexError) as error:
        raise InputError(f"{fits_path}: cannot read FITS product: {error}") from None
    if data.ndim != 2 or data.shape != (label.lines, label.line_samples):
        raise InputError(f"{fits_path}: image shape {data.shape} differs from the label's "
                         f"{label.lines}x{label.line_samples}")
    metadata = lorri.lorri_metadata(header, str(fits_path))
    oriented = lorri.to_opnav_orientation(data, header, label.line_display_direction,
                                          label.sample_display_direction)
    prior = lorri.prior_attitude_from_wcs(oriented.header, str(fits_path))
    quaternion_prior = _quaternion_prior_record(metadata, oriented, prior, str(fits_path))
    out_header = oriented.header
    for key in ("SIMPLE", "BITPIX", "NAXIS", "NAXIS1", "NAXIS2", "EXTEND", "BSCALE", "BZERO", "BLANK"):
        out_header.remove(key, ignore_missing=True, remove_all=True)
    Path(fits_out).parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(f"{fits_out}.part")
    fits.PrimaryHDU(oriented.pixels, header=out_header).writeto(tmp, overwrite=True)
    tmp.replace(fits_out)
    Path(label_out).write_bytes(Path(label_path).read_bytes())
    record = {"image": image_id, "product": label.product_id, "frame": "ICRF", **metadata.to_dict(),
              "pixel_orientation": "row 0 = top, x right (opnav)", "flipped_rows": oriented.flipped_rows,
              "flipped_columns": oriented.flipped_columns, "label_start_time": label.start_time,
              "label_stop_time": label.stop_time,
              "prior_attitude": {"source": "header WCS (a prior, not truth)", "q_w": prior.q_wxyz[0],
                                 "q_x": prior.q_wxyz[1], "q_y": prior.q_wxyz[2], "q_z": prior.q_wxyz[3],
                                 "ra_deg": prior.ra_deg, "dec_deg": prior.dec_deg, "roll_deg": prior.roll_deg,
                                 "pixel_scale_arcsec": prior.pixel_scale_arcsec},
              "prior_attitude_quaternion": quaternion_prior}
    Path(metadata_out).write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
    write_sidecar(fits_out, {"source": str(fits_path), "query": {"derived_from": [str(fits_path), str(label_path)],
                                                                 "step": "opnav.fetch.products.make_image"}})
    log.info("%s: %s -> %s (%dx%d, binning %d, mid-exposure %s)", image_id, label.product_id, fits_out,
             metadata.width_px, metadata.height_px, metadata.binning, metadata.epoch_utc)
    return record


QUATERNION_WCS_WARN_ARCSEC = 60.0
"""Header quaternion and WCS priors further apart than this (arcsec; ~15 binned pixels) are logged as a warning:
on a consistent header they differ by about one pixel (the WCS's reference pixel)."""


def _quaternion_prior_record(metadata: lorri.LorriMetadata, oriented: lorri.Oriented, wcs_prior: lorri.PriorAttitude,
                             source: str) -> dict[str, Any] | None:
    """The ``prior_attitude_quaternion`` block of the metadata JSON, or None (logged) without a usable SPCQ*."""
    from opnav.starid.prior import prior_difference_arcsec

    try:
        prior = lorri.prior_attitude_from_quaternion(metadata.header_quaternion_j2000_to_lorri_wxyz,
                                                     oriented.flipped_rows, oriented.flipped_columns, source)
    except InputError as error:
        log.warning("%s: no quaternion prior: %s", source, error)
        return None
    total, boresight, roll = prior_difference_arcsec(prior.matrix, wcs_prior.matrix)
    level = logging.WARNING if total > QUATERNION_WCS_WARN_ARCSEC else logging.INFO
    log.log(level, "%s: header quaternion vs WCS prior: %.2f arcsec (boresight %.2f, roll %.2f)%s", source, total,
            boresight, roll, "; they disagree, check the header" if level == logging.WARNING else "")
    return {"source": "header SPCQ* quaternion (a prior, not truth)",
            "header_quaternion": list(metadata.header_quaternion_j2000_to_lorri_wxyz),
            "quaternion_order": lorri.HEADER_QUATERNION_ORDER,
            "quaternion_direction": lorri.HEADER_QUATERNION_DIRECTION,
            "instrument_frame": "NH_LORRI",
            "instrument_to_camera": [list(row) for row in lorri.NH_LORRI_TO_CAMERA],
            "q_w": prior.q_wxyz[0], "q_x": prior.q_wxyz[1], "q_y": prior.q_wxyz[2], "q_z": prior.q_wxyz[3],
            "ra_deg": prior.ra_deg, "dec_deg": prior.dec_deg, "roll_deg": prior.roll_deg,
            "minus_wcs_prior_arcsec": {"total": total, "boresight": boresight, "roll": roll}}


def image_outputs(imageset: str, image_id: str) -> dict[str, str]:
    """Paths of one fetched image's outputs under resources/."""
    base = f"resources/{imageset}/images/{image_id}"
    return {"fits": f"{base}.fits", "label": f"{base}.lbl", "metadata": f"{base}.json"}


def missing_images(imageset: str, image_ids: Sequence[str], root: str | Path = ".") -> list[str]:
    """The image ids whose fetched outputs are absent or fail their sha256 check (no network)."""
    root = Path(root)
    missing = []
    for image_id in image_ids:
        paths = image_outputs(imageset, image_id)
        if not (is_verified(root / paths["fits"]) and (root / paths["metadata"]).is_file()):
            missing.append(image_id)
    return missing


HEADER_PRIOR_SIGMA_DEG = 0.05
"""1-σ pointing error assumed for a LORRI header (WCS) prior, degrees (180″: a few times the paper's 60″)."""
HEADER_PRIOR_ROLL_SIGMA_DEG = 2.0
"""1-σ roll error assumed for a LORRI header prior, degrees."""


HEADER_PRIOR_FORMS = ("wcs", "quaternion")
"""Header pointings :func:`header_attitude_prior` can give: the WCS (default) or the SPCQ* quaternion."""


def header_attitude_prior(metadata_path: str | Path, sigma_deg: float = HEADER_PRIOR_SIGMA_DEG,
                          roll_sigma_deg: float = HEADER_PRIOR_ROLL_SIGMA_DEG, form: str = "wcs") -> dict[str, Any]:
    """The ``attitude_prior`` block (docs/imagesets.md) of a fetched frame, from its metadata JSON.

    ``form="wcs"`` (default): ``{ra_deg, dec_deg, roll_deg}`` of the header WCS prior.
    ``form="quaternion"``: ``{quaternion, quaternion_order, quaternion_direction, instrument_to_camera}`` of
    the header's SPCQ* quaternion with the NH_LORRI → uvw alignment (:mod:`opnav.fetch.lorri`); it needs the
    LORRI layout (rows reversed, columns kept). On the real header checked the two agree to one binned pixel
    (5.8″, the WCS's reference pixel is one pixel off the image centre), so the WCS stays the default.
    The header pointing is a prior for star ID in tracking mode, never the attitude itself.
    """
    if form not in HEADER_PRIOR_FORMS:
        raise InputError(f"header attitude prior form must be one of {list(HEADER_PRIOR_FORMS)}, got {form!r}")
    try:
        record = json.loads(Path(metadata_path).read_text())
        if form == "wcs":
            prior = record["prior_attitude"]
            return {"ra_deg": float(prior["ra_deg"]), "dec_deg": float(prior["dec_deg"]),
                    "roll_deg": float(prior["roll_deg"]), "sigma_deg": sigma_deg, "roll_sigma_deg": roll_sigma_deg}
        raw = record["header_quaternion_j2000_to_lorri_wxyz"]
        if raw is None or any(c is None for c in raw):
            raise ValueError("the header has no SPCQA-SPCQZ quaternion")
        quaternion = [float(c) for c in raw]
        if not (record.get("flipped_rows") is True and record.get("flipped_columns") is False):
            raise ValueError("the NH_LORRI alignment is known only for rows reversed, columns kept; use form='wcs'")
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise InputError(f"{metadata_path}: no usable header attitude prior: {error}") from None
    lorri.prior_attitude_from_quaternion(quaternion, True, False, str(metadata_path))  # refuses a bad quaternion now
    return {"quaternion": quaternion, "quaternion_order": lorri.HEADER_QUATERNION_ORDER,
            "quaternion_direction": lorri.HEADER_QUATERNION_DIRECTION,
            "instrument_to_camera": [list(row) for row in lorri.NH_LORRI_TO_CAMERA],
            "sigma_deg": sigma_deg, "roll_sigma_deg": roll_sigma_deg}
