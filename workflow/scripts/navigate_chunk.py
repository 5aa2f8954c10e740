"""Snakemake adapter: the whole chain on a chunk of frames of one image set (opnav.navigation.chunk).

Reads the chunk's frames from its manifest (resources/S/chunks/cNNN.frames.json) and writes each image's
tables (results/S/{detections,stars,attitude,targets,fixes}/I.parquet; fixes only for given centroids) and
the TAN-SIP WCS of each solved frame (results/S/wcs/I.wcs), and
the chunk's status table (results/S/chunks/cNNN.status.parquet: every image, its stage, status and reason)
and fixes (cNNN.fixes.parquet, for the set's fixes.parquet). A bad frame is recorded there, never stops the
others.
"""
import resource

STARTED = resource.getrusage(resource.RUSAGE_SELF)  # CPU of Python and Snakemake's script preamble so far

from opnav.imageset import WORKFLOW_CACHE_DIR, load_imageset  # noqa: E402
from opnav.navigation import (ChainContext, frame_outputs, log_job_cpu, read_frame_manifest,  # noqa: E402
                              run_centroid_chunk, run_chunk)
from opnav.tables import write_table  # noqa: E402
from opnav.workflow_logging import log_to  # noqa: E402

with log_to(snakemake.log[0]):
    imageset = load_imageset(snakemake.input.imageset, cache_dir=WORKFLOW_CACHE_DIR)  # checked by the Snakefile
    context = ChainContext.for_imageset(imageset, offline=snakemake.config["offline"])
    images = snakemake.params.images
    outputs = frame_outputs(images, wcs=snakemake.params.wcs, **{kind: getattr(snakemake.output, kind, None)
                                                                 for kind in ("detections", "stars", "attitude",
                                                                              "targets", "fixes")})
    if imageset.source == "centroids":
        chunk = run_centroid_chunk(context, images, outputs)
    else:
        manifest = read_frame_manifest(snakemake.input.manifest[0])
        chunk = run_chunk(context, manifest.frames, outputs, manifest.metadata)
    write_table(chunk.status, snakemake.output.status, "status")
    write_table(chunk.fixes, snakemake.output.chunk_fixes, "fixes")
    log_job_cpu(chunk.status, STARTED)
