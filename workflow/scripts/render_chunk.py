"""Snakemake adapter: render a chunk of frames of a synthetic image set (resources/S/images/I.fits, truth/I.parquet).

One log line per frame (its number in the chunk and the wall time), then the chunk's frame manifest
(resources/S/chunks/cNNN.frames.json); a scene error stops the chunk with the file and the field named.
"""
import time

from opnav.imageset import WORKFLOW_CACHE_DIR, load_imageset
from opnav.navigation.manifest import write_frame_manifest
from opnav.simulate import scene_from_imageset, simulate, write_outputs
from opnav.workflow_logging import log_to

with log_to(snakemake.log[0]) as log:
    imageset = load_imageset(snakemake.input.imageset, cache_dir=WORKFLOW_CACHE_DIR)  # checked by the Snakefile
    frames = list(zip(snakemake.params.images, snakemake.output.images, snakemake.output.truth))
    for number, (image, fits_path, truth_path) in enumerate(frames, start=1):
        start = time.perf_counter()
        write_outputs(simulate(scene_from_imageset(imageset, image)), fits_path, truth_path)
        log.info("%s/%s rendered: frame %d of %d in this chunk, %.2f s", imageset.name, image, number, len(frames),
                 time.perf_counter() - start)
    write_frame_manifest(snakemake.output.manifest, imageset.name, snakemake.params.images, snakemake.output.images)
