"""The whole per-image chain on one frame: detection -> star ID -> target ID -> fixes, with stage timings.

:func:`run_frame` is what the workflow's chunk jobs (:mod:`.chunk`) and
``opnav.navigate`` run for each frame, with the set's warm
:class:`~opnav.navigation.context.ChainContext`. It never raises for a
problem of the frame: a stage that finds no answer (``no_solution``), bad
input (``bad_input``: an unreadable file, an epoch off the header's) or an
unexpected failure (``error``, traceback logged) stops the chain there, and
the :class:`FrameNavigation` says which stage, why, and what each stage that
ran produced; the stages not reached hold empty tables. One line per frame
is logged with the CPU time of every stage.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from opnav.errors import InputError, NoSolutionError
from opnav.image.detect import detect, empty_detections
from opnav.image.io import read_image
from opnav.image.run import detect_image
from opnav.imageset import ImageSet, load_imageset
from opnav.navigation.context import ChainContext
from opnav.navigation.epoch_check import check_epoch
from opnav.navigation.image_chain import identify_image_targets, navigate_image
from opnav.navigation.status import BAD_INPUT, ERROR, NO_SOLUTION, OK, STAGES
from opnav.starid import Attitude, attitude_table, identify_stars, no_solution_attitude_table
from opnav.tables import empty_table
from opnav.targetid import matched_rows

log = logging.getLogger(__name__)



@dataclass(frozen=True, eq=False)
class FrameNavigation:
    """Every stage's output for one frame (DataFrames follow opnav.tables), and how far the chain got."""

    detections: pd.DataFrame
    stars: pd.DataFrame
    attitude: Attitude | None
    """None when star ID found no verified solution (or did not run)."""
    attitude_table: pd.DataFrame
    targets: pd.DataFrame
    fixes: pd.DataFrame
    reason: str = ""
    """Why the chain stopped early, empty when it gave fixes."""
    stage: str = "fixes"
    """The stage that stopped the chain (``fixes`` when it ran to the end)."""
    status: str = OK
    """One of :data:`opnav.navigation.status.STATUSES`."""
    cpu_s: dict[str, float] = field(default_factory=dict)
    """CPU seconds spent in each stage that ran (:data:`STAGES`)."""
    detection_metadata: dict[str, str] = field(default_factory=dict)
    """``opnav.``-prefixed metadata of the detections table (image source, size, epoch, options, error)."""
    error: Exception | None = field(default=None, repr=False)
    """The exception that stopped the chain, if any."""
    epoch_utc: str = ""
    """The image's epoch, UTC ISO (empty when the image is not in the set)."""

    @property
    def matched_targets(self) -> int:
        """Targets identified on a detection."""
        return len(matched_rows(self.targets)) if len(self.targets) else 0


class _Stopped(Exception):
    """Internal: a stage stopped the chain (carries the stage, the status and the original exception)."""

    def __init__(self, stage: str, status: str, error: Exception) -> None:
        text = str(error) if status != ERROR else f"{type(error).__name__}: {error}"
        super().__init__(text)
        self.stage, self.status, self.error, self.text = stage, status, error, text


def _timed(cpu: dict[str, float], stage: str, work: Any, *args: Any) -> Any:
    """``work(*args)``, its CPU time added to ``cpu[stage]``; exceptions become :class:`_Stopped`."""
    start = time.process_time()
    try:
        return work(*args)
    except NoSolutionError as error:
        raise _Stopped(stage, NO_SOLUTION, error) from None
    except InputError as error:
        raise _Stopped(stage, BAD_INPUT, error) from None
    except Exception as error:  # one bad frame never stops the others: recorded, traceback logged
        log.exception("%s: unexpected failure", stage)
        raise _Stopped(stage, ERROR, error) from None
    finally:
        cpu[stage] = cpu.get(stage, 0.0) + time.process_time() - start


def _check_handedness(attitude: Attitude, name: str) -> None:
    """InputError for a frame whose stars matched the sky only mirrored (Attitude.mirrored): the set's camera has
    the wrong handedness for it, and targets and fixes would be found in the mirror image."""
    if attitude.mirrored:
        raise InputError(f"{name}: the frame matches the sky only mirrored left-right ({attitude.n_stars} stars): "
                         "the image set's camera has the wrong handedness for it (a mirror, or a flipped readout "
                         "or file); flip the frame or the camera's x axis")


def _unmatched_reason(targets: pd.DataFrame, fixes_wanted: int = 2) -> str:
    """Why no fix came out: the target statuses (``Earth: matched; Moon: not_detected (…)``)."""
    if not len(targets):
        return "no target identification"
    parts = []
    for row in targets.itertuples(index=False):
        status = getattr(row, "status", "matched")
        note = getattr(row, "note", "")
        parts.append(f"{row.target}: {status}" + (f" ({note})" if note and status != "matched" else ""))
    matched = int((targets["status"] == "matched").sum()) if "status" in targets.columns else len(targets)
    return f"no position fix: {matched} of {len(targets)} targets identified, {fixes_wanted} needed ({'; '.join(parts)})"


def run_frame(context: ChainContext, frame: str | Path | np.ndarray, image_id: str,
              attitude_prior: dict[str, Any] | None = None) -> FrameNavigation:
    """The chain on ``frame`` (a FITS/PNG path, or pixels indexed [y, x] in DN) as image ``image_id``.

    ``attitude_prior`` (an ``attitude_prior:`` block, e.g. read from a fetched frame's header)
    overrides the image's own. A file's time tag (DATE-OBS, EXPTIME) is checked against the
    image's ``epoch_utc`` (opnav.navigation.epoch_check). Never raises for a problem of the frame
    (module docstring); an image id the set lacks is bad input of the ``read`` stage.
    """
    cpu: dict[str, float] = {}
    name = f"{context.imageset.name}/{image_id}"
    epoch_utc = context.image(image_id).epoch_utc if context.has_image(image_id) else ""
    detections = stars = attitude = attitude_rows = targets = fixes = None  # the stages not reached stay None
    metadata: dict[str, str] = {}
    try:
        if isinstance(frame, np.ndarray):
            _timed(cpu, "read", context.camera.check_image_size, frame.shape[-1], frame.shape[0], f"{name} (array)")
            epoch = _timed(cpu, "read", context.epoch, image_id)
            detections = _timed(cpu, "detect", detect, frame, None, context.detection)
            metadata = {"opnav.image_source": "array"}
        else:
            image = _timed(cpu, "read", read_image, frame)
            _timed(cpu, "read", context.camera.check_image_size, image.shape[1], image.shape[0], str(frame))
            epoch = _timed(cpu, "read", context.epoch, image_id)
            meta = image.metadata
            _timed(cpu, "read", check_epoch, epoch, meta.date_obs, meta.exptime_s, str(frame), image_id,
                   meta.date_obs_key or "DATE-OBS")
            found = _timed(cpu, "detect", detect_image, image, context.detection)
            detections, metadata = found.table, found.metadata
        options = _timed(cpu, "starid", context.starid_options, image_id, attitude_prior)
        stars, attitude = _timed(cpu, "starid", lambda: identify_stars(detections, context.camera, **options))
        _timed(cpu, "starid", _check_handedness, attitude, name)
        attitude_rows = _timed(cpu, "starid", attitude_table, attitude)
        result = _timed(cpu, "targets", identify_image_targets, context, image_id, detections, stars, attitude_rows)
        targets = _timed(cpu, "targets", result.table)
        fixes = _timed(cpu, "fixes", navigate_image, context, image_id, detections, stars, targets)
    except _Stopped as stopped:
        reason = f"{stopped.stage}: {stopped.text}"
        level = logging.WARNING if stopped.status == NO_SOLUTION else logging.ERROR
        log.log(level, "%s: %s: %s", name, stopped.status, reason)
        if stopped.stage in ("read", "detect"):
            metadata = {**metadata, "opnav.detect_error": stopped.text}
        result = FrameNavigation(empty_detections() if detections is None else detections,
                                 empty_table("stars") if stars is None else stars, attitude,
                                 no_solution_attitude_table(reason) if attitude_rows is None else attitude_rows,
                                 empty_table("targets") if targets is None else targets, empty_table("fixes"),
                                 reason, stopped.stage, stopped.status, cpu, metadata, stopped.error, epoch_utc)
    else:
        reason = "" if len(fixes) else _unmatched_reason(targets)
        result = FrameNavigation(detections, stars, attitude, attitude_rows, targets, fixes, reason, "fixes",
                                 OK if len(fixes) else NO_SOLUTION, cpu, metadata, epoch_utc=epoch_utc)
        if reason:
            log.warning("%s: %s: %s", name, result.status, reason)
    log.info("%s: %s: %d detections, %d stars, %d/%d targets, %d fixes; CPU %s", name, result.status,
             len(result.detections), len(result.stars), result.matched_targets, len(context.imageset.spec["targets"]),
             len(result.fixes), ", ".join(f"{stage} {1e3 * cpu[stage]:.1f}" for stage in STAGES if stage in cpu) + " ms")
    return result


def navigate(frame: str | Path | np.ndarray, imageset: ImageSet | str | Path, image_id: str,
             offline: bool = True, context: ChainContext | None = None) -> FrameNavigation:
    """Run the per-image chain on ``frame`` (a FITS/PNG path, or pixels indexed [y, x]) as image ``image_id``.

    The image set gives the camera, the detection, star-ID and target-ID
    options, the epoch, the a-priori state, the fixes to compute and the truth.
    ``offline`` forbids network access (Horizons). ``context`` (the set's warm
    :class:`ChainContext`) may be passed to reuse the loaded catalog, pattern
    database and ephemeris over many frames. A stage that finds no answer
    stops the chain with the reason in :attr:`FrameNavigation.reason`; bad
    input raises :class:`opnav.errors.InputError` (the message names the file), and an
    unexpected failure its own exception.
    """
    if context is None:
        if not isinstance(imageset, ImageSet):
            imageset = load_imageset(imageset)
        context = ChainContext.for_imageset(imageset, offline=offline)
    from opnav.compile_ahead import compile_star_id_ahead

    compile_star_id_ahead()  # a fresh installation: star ID's loops compile beside detection's (2 cores)
    result = run_frame(context, frame, image_id)
    if result.status in (BAD_INPUT, ERROR) and result.error is not None:
        raise result.error
    return result
