"""The ``status`` table of an image set: every image, the stage its chain reached, its status and the reason.

One row per image (opnav.tables ``status``; docs/tables.md): ``stage`` is the
stage that stopped the chain (``fixes`` when it ran to the end), ``status``
``ok`` (at least one fix), ``no_solution``, ``bad_input`` or ``error``, with
the reason, the counts of each stage and the CPU time of each. The workflow
writes one per chunk and gathers them into ``results/S/status.parquet``;
:func:`failed_summary` is the line the run prints about it.
"""

from __future__ import annotations

import logging
import resource
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from opnav.tables import columns, conform, empty_table, read_table

if TYPE_CHECKING:
    from opnav.navigation.frame import FrameNavigation

log = logging.getLogger(__name__)

STAGES = ("read", "detect", "starid", "targets", "fixes")
"""The stages of the chain, in order (``read``: the frame file and the epoch check)."""
OK, NO_SOLUTION, BAD_INPUT, ERROR = "ok", "no_solution", "bad_input", "error"
STATUSES = (OK, NO_SOLUTION, BAD_INPUT, ERROR)
"""``ok``: at least one fix; ``no_solution``: valid input without an answer at ``stage``; ``bad_input``:
the input of ``stage`` is wrong (the reason names the file); ``error``: an unexpected failure (a bug)."""


def status_row(imageset: str, image_id: str, result: "FrameNavigation", write_cpu_s: float) -> dict[str, Any]:
    """The ``status`` row of one frame; ``write_cpu_s``: CPU seconds spent writing its tables."""
    row: dict[str, Any] = {"imageset": imageset, "image": image_id, "stage": result.stage,
                           "status": result.status, "reason": result.reason,
                           "n_detections": len(result.detections), "n_stars": len(result.stars),
                           "n_targets": result.matched_targets, "n_fixes": len(result.fixes)}
    row.update({f"{stage}_cpu_s": result.cpu_s.get(stage, 0.0) for stage in STAGES})
    row["write_cpu_s"] = write_cpu_s
    return row


def status_table(rows: Sequence[Mapping[str, Any]]) -> pd.DataFrame:
    """The ``status`` table of a list of rows (an empty table for none)."""
    if not rows:
        return empty_table("status")
    return conform(pd.DataFrame(list(rows), columns=columns("status")), "status", source="status rows")


def read_status(path: str | Path) -> pd.DataFrame:
    """A set's ``status`` table (checked against its schema)."""
    return read_table(path, "status")


def failed_summary(imageset: str, status: pd.DataFrame) -> str:
    """One line: how many of the set's frames gave no fix, by status and stage, and the first reasons."""
    failed = status[status["status"] != OK]
    if failed.empty:
        return f"{imageset}: all {len(status)} frames gave fixes"
    counts = Counter(zip(failed["status"], failed["stage"]))
    kinds = ", ".join(f"{n} {status_} at {stage}" for (status_, stage), n in sorted(counts.items()))
    first = "; ".join(f"{row.image}: {row.reason}" for row in failed.head(2).itertuples(index=False))
    more = f"; … ({len(failed) - 2} more)" if len(failed) > 2 else ""
    return f"{imageset}: {len(failed)} of {len(status)} frames gave no fix ({kinds}): {first}{more}"


def log_job_cpu(status: pd.DataFrame | None, at_script_start: Any = None) -> float:
    """Log this process's CPU time split into start-up and the frames' stages; returns the process CPU, s.

    ``status``: the status rows of the frames this job ran (None for a job that runs no frame, such as
    gathering a set: all its CPU is then start-up and its own work). ``at_script_start``:
    ``resource.getrusage(RUSAGE_SELF)`` taken on the script's first line, i.e. after Python's start and
    Snakemake's script preamble; the rest of the start-up is opnav's imports and the warm context.
    benchmarks/bench_stream.py reads the line.
    """
    usage = resource.getrusage(resource.RUSAGE_SELF)
    total = usage.ru_utime + usage.ru_stime
    before = 0.0 if at_script_start is None else at_script_start.ru_utime + at_script_start.ru_stime
    frames = 0.0 if status is None else float(sum(status[f"{stage}_cpu_s"].sum() for stage in (*STAGES, "write")))
    log.info("job CPU %.2f s: frames %.2f s, start-up %.2f s (Python and Snakemake's script preamble %.2f s, "
             "opnav's imports, the warm context and work outside the frames %.2f s)", total, frames,
             total - frames, before, total - frames - before)
    return total
