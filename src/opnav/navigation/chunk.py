"""A chunk of frames through the whole chain in one job: the per-image tables and one status row per frame.

The workflow runs the per-image stages in chunks (docs/overview.md): one
Snakemake job loads the set's warm context once (:class:`ChainContext`) and
runs :func:`opnav.navigation.frame.run_frame` on each of its frames, writing
for each the tables of the data contract (``results/S/detections/I.parquet``,
``stars/``, ``attitude/``, ``targets/``, ``fixes/``; the paths are the
caller's) and a row of the set's ``status`` table (opnav.tables): the stage
that stopped the chain, the status and the reason, the counts and the CPU
time of every stage. One bad frame never stops the others: its tables are
written empty (the reason in their metadata) and its status row says why.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import pandas as pd

from opnav.errors import InputError, NoSolutionError
from opnav.image.run import FileDetections, write_detections
from opnav.navigation.context import ChainContext
from opnav.navigation.fixes import navigate_observations
from opnav.navigation.frame import FrameNavigation, run_frame
from opnav.navigation.given_centroids import observations_from_centroids
from opnav.navigation.status import BAD_INPUT, ERROR, NO_SOLUTION, OK, STAGES, status_row, status_table
from opnav.tables import empty_table, write_table

log = logging.getLogger(__name__)


class ChunkResult(NamedTuple):
    """What a chunk job gives besides the per-image tables: its status rows and all its fixes."""

    status: pd.DataFrame
    """The ``status`` table of the chunk's frames, in their order."""
    fixes: pd.DataFrame
    """Every fix of the chunk (the per-image fixes tables joined), for the set's fixes.parquet."""


@dataclass(frozen=True)
class FrameOutputs:
    """Where one frame's tables go (None: not written, as for given centroids)."""

    fixes: Path
    detections: Path | None = None
    stars: Path | None = None
    attitude: Path | None = None
    targets: Path | None = None
    wcs: Path | None = None
    """The frame's TAN-SIP WCS (``results/S/wcs/I.wcs``), written when star ID solved it and removed when it did
    not (a stale file of an earlier run must not describe a frame that no longer solves)."""


TABLE_KINDS = ("detections", "stars", "attitude", "targets", "fixes")
"""The per-image tables a chunk writes (fixes only for given centroids)."""


def frame_outputs(images: Sequence[str], **paths: Sequence[str | Path] | None) -> dict[str, FrameOutputs]:
    """Per image, where its tables (and its WCS) go, from one list of paths per table kind (each in image order,
    or None) and ``wcs``."""
    unknown = set(paths) - set(TABLE_KINDS) - {"wcs"}
    if unknown or paths.get("fixes") is None:
        raise InputError(f"frame outputs: expected lists for {TABLE_KINDS} (fixes required), got {sorted(paths)}")
    for kind, listed in paths.items():
        if listed is not None and len(listed) != len(images):
            raise InputError(f"frame outputs: {len(listed)} {kind} paths for {len(images)} images")
    return {image: FrameOutputs(**{kind: Path(listed[i]) for kind, listed in paths.items() if listed is not None})
            for i, image in enumerate(images)}


def write_frame_tables(result: FrameNavigation, outputs: FrameOutputs, camera: Any = None) -> None:
    """Write the tables of one frame (those with a path) and its WCS; the reason goes into the metadata of empty
    ones. ``camera``: the set's, for the WCS of an attitude solved without a camera refit."""
    failed = {"opnav.stage_status": result.status, "opnav.stage_reason": result.reason} if result.reason else {}
    if outputs.detections is not None:
        write_detections(FileDetections(result.detections, result.detection_metadata), outputs.detections)
    if outputs.stars is not None:
        write_table(result.stars, outputs.stars, "stars", frame="ICRF", extra_metadata=failed)
    if outputs.attitude is not None:
        write_table(result.attitude_table, outputs.attitude, "attitude", frame="ICRF", extra_metadata=failed)
    if outputs.targets is not None:
        write_table(result.targets, outputs.targets, "targets", frame="ICRF", extra_metadata=failed)
    write_table(result.fixes, outputs.fixes, "fixes", extra_metadata=failed)
    if outputs.wcs is not None:
        if result.attitude is None:
            outputs.wcs.unlink(missing_ok=True)
        else:
            _write_wcs(result, outputs.wcs, camera)


def _write_wcs(result: FrameNavigation, path: Path, camera: Any) -> None:
    """The solved frame's TAN-SIP WCS (opnav.starid.wcs) with the camera star ID refitted, else ``camera``."""
    from opnav.starid.wcs import write_wcs

    attitude = result.attitude
    try:
        write_wcs(path, attitude.matrix, attitude.camera.camera if attitude.camera is not None else camera,
                  result.epoch_utc or None)
    except Exception:  # one frame's WCS never stops the others: logged with its traceback, the file left out
        log.exception("%s: the WCS was not written", path)
        path.unlink(missing_ok=True)


def header_prior(metadata_path: Path | None, context: ChainContext) -> dict[str, Any] | None:
    """The attitude prior a fetched frame's header gives (its ``.json`` metadata), for star ID; None without one."""
    if metadata_path is None:
        return None
    from opnav.fetch.products import header_attitude_prior

    form = (context.imageset.spec.get("pds") or {}).get("header_prior", "wcs")
    return header_attitude_prior(metadata_path, form=form)


def run_chunk(context: ChainContext, frames: Mapping[str, Path], outputs: Mapping[str, FrameOutputs],
              metadata: Mapping[str, Path] | None = None) -> ChunkResult:
    """Run the chain on every frame (image id -> frame file) and write its tables; the chunk's status and fixes.

    ``metadata`` (image id -> header metadata ``.json`` of a fetched frame) gives star ID its
    attitude prior. Frames are processed in the given order; a frame whose header prior is
    unreadable is recorded as ``bad_input`` like any other bad frame.
    """
    rows, fixes = [], []
    if frames:
        from opnav.compile_ahead import compile_star_id_ahead

        compile_star_id_ahead()  # a fresh installation: star ID's loops compile beside detection's (2 cores)
    for image_id, frame in frames.items():
        try:
            prior = header_prior((metadata or {}).get(image_id), context)
        except InputError as error:
            result = _stopped(context, image_id, "read", BAD_INPUT, str(error))
        else:
            result = run_frame(context, frame, image_id, prior)
        start = time.process_time()
        write_frame_tables(result, outputs[image_id], context.camera)
        rows.append(status_row(context.imageset.name, image_id, result, time.process_time() - start))
        fixes.append(result.fixes)
    _log_summary(context, rows)
    return ChunkResult(status_table(rows), _joined_fixes(fixes))


def run_centroid_chunk(context: ChainContext, image_ids: Sequence[str],
                       outputs: Mapping[str, FrameOutputs]) -> ChunkResult:
    """Fixes of each image of a ``source: centroids`` set (identified centroids given as tables); status and fixes."""
    rows, frame_fixes = [], []
    for image_id in image_ids:
        start = time.process_time()
        try:
            observations = observations_from_centroids(context, image_id)
            fixes = navigate_observations(observations, context.imageset.spec.get("fixes"))
        except (InputError, NoSolutionError) as error:
            status = BAD_INPUT if isinstance(error, InputError) else NO_SOLUTION
            log.error("%s/%s: %s: %s", context.imageset.name, image_id, status, error)
            result = _stopped(context, image_id, "fixes", status, f"fixes: {error}")
        else:
            reason = "" if len(fixes) else "no position fix (see the log for each combination)"
            result = FrameNavigation(empty_table("detections"), empty_table("stars"), None, empty_table("attitude"),
                                     empty_table("targets"), fixes, reason, "fixes", OK if len(fixes) else NO_SOLUTION)
        result.cpu_s["fixes"] = time.process_time() - start
        start = time.process_time()
        write_frame_tables(result, outputs[image_id])
        rows.append(status_row(context.imageset.name, image_id, result, time.process_time() - start))
        frame_fixes.append(result.fixes)
    _log_summary(context, rows)
    return ChunkResult(status_table(rows), _joined_fixes(frame_fixes))


def _joined_fixes(tables: Sequence[pd.DataFrame]) -> pd.DataFrame:
    """The fixes of several frames in one table (an empty one when none has a fix)."""
    filled = [table for table in tables if len(table)]
    return pd.concat(filled, ignore_index=True) if filled else empty_table("fixes")


def _stopped(context: ChainContext, image_id: str, stage: str, status: str, reason: str) -> FrameNavigation:
    """The result of a frame stopped before the chain ran (empty tables, the reason)."""
    from opnav.starid import no_solution_attitude_table

    return FrameNavigation(empty_table("detections"), empty_table("stars"), None, no_solution_attitude_table(reason),
                           empty_table("targets"), empty_table("fixes"), reason, stage, status)


def _log_summary(context: ChainContext, rows: Sequence[Mapping[str, Any]]) -> None:
    """One line for the chunk: frames, how many failed and where, mean CPU per stage."""
    failed = [row for row in rows if row["status"] != OK]
    errors = sum(1 for row in failed if row["status"] == ERROR)
    cpu = {stage: sum(row[f"{stage}_cpu_s"] for row in rows) / max(len(rows), 1) for stage in (*STAGES, "write")}
    log.info("%s: %d frames, %d without a fix (%d errors); mean CPU per frame %s", context.imageset.name, len(rows),
             len(failed), errors, ", ".join(f"{stage} {1e3 * value:.1f}" for stage, value in cpu.items()) + " ms")
