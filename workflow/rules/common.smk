# Shared definitions: the validated image sets and the paths every stage uses.
import logging
import sys
from pathlib import Path

from snakemake.logging import logger

from opnav.errors import InputError
from opnav.imageset import WORKFLOW_CACHE_DIR, load_imagesets
from opnav.tables import remove_corrupt_tables

config["offline"] = str(config["offline"]).strip().lower() != "false"  # `--config offline=false` is a string

IMAGESET_DIR = Path(config.get("imageset_dir", "config/imagesets"))
if workflow.is_main_process:  # truncated/corrupt tables are removed (a WARNING names each) so they are rebuilt
    remove_corrupt_tables("results")


try:  # each set checked once per content of its file (WORKFLOW_CACHE_DIR)
    IMAGESETS = load_imagesets(config["imagesets"], IMAGESET_DIR, cache_dir=WORKFLOW_CACHE_DIR)
except InputError as error:  # one line naming the file and the field, exit status 2 (docs/cli.md)
    logger.error(f"opnav: error: {error}")
    sys.exit(2)


def imageset_file(wildcards):
    """The YAML file of the image set of a job."""
    return str(IMAGESET_DIR / f"{wildcards.imageset}.yaml")


def image_ids(name):
    """Image ids of a set, in file order."""
    return [image.id for image in IMAGESETS[name].images]


def ephemeris_files(name):
    """The ephemeris file an image set reads: its table, or its Horizons cache; none for DE421."""
    spec = IMAGESETS[name].spec["ephemeris"]
    if spec["kind"] == "table":
        return [spec["path"]]
    if spec["kind"] == "horizons":
        return [f"resources/ephemerides/{name}.parquet"]
    return []


def ephemeris_inputs(wildcards):
    """:func:`ephemeris_files` of the job's image set (an input function)."""
    return ephemeris_files(wildcards.imageset)


def sets_with_source(*sources):
    """Names of the configured sets whose images come from one of ``sources``."""
    return [name for name, imageset in IMAGESETS.items() if imageset.source in sources]


OFFLINE = bool(config["offline"])


# ---- chunks: the per-image stages run in chunks of frames, one job per chunk (docs/overview.md)
CHUNK_SIZE = int(config.get("chunk_size", 50))
IMAGE_SOURCES = ("synthetic", "file", "pds")
"""Sources whose images go through the whole chain (detection to fixes); `centroids` sets start at the fixes."""


def image_chunks(name):
    """The image ids of a set in chunks of CHUNK_SIZE (file order), labelled c000, c001, ..."""
    ids = image_ids(name)
    return {f"c{k // CHUNK_SIZE:03d}": ids[k:k + CHUNK_SIZE] for k in range(0, len(ids), CHUNK_SIZE)}


def frame_file(name, image):
    """Where the pixels of one image live: rendered or fetched frames under resources/, or a user file."""
    imageset = IMAGESETS[name]
    if imageset.source == "file":
        return imageset.image(image).spec["file"]
    return f"resources/{name}/images/{image}.fits"


def frame_manifest(name, chunk):
    """The frame manifest of a chunk (opnav.navigation.manifest): written by rendering or by frames_S_cNNN."""
    return f"resources/{name}/chunks/{chunk}.frames.json"


def stage_tables(name, images, stage):
    """The per-image tables of one stage (detections, stars, attitude, targets, fixes) of some images."""
    return [f"results/{name}/{stage}/{image}.parquet" for image in images]


def chunk_tables(wildcards, kind):
    """The per-chunk tables (kind `status` or `fixes`) of a set, which gather_set joins into results/S/."""
    return [f"results/{wildcards.imageset}/chunks/{chunk}.{kind}.parquet" for chunk in image_chunks(wildcards.imageset)]


def report_failed_frames():
    """One line per set on how many frames gave no fix and why (from results/S/status.parquet), at the run's end."""
    from opnav.navigation import failed_summary, read_status

    for name in IMAGESETS:
        path = Path(f"results/{name}/status.parquet")
        if path.exists():
            status = read_status(path)
            summary = failed_summary(name, status)
            (logger.warning if (status["status"] != "ok").any() else logger.info)(f"opnav: {summary}")


# ---- fetching (workflow/rules/fetch.smk, docs/fetching.md)
PDS_SETS = sets_with_source("pds")


def pds_params(wildcards):
    """The set's `pds` block (a plain dict, so that editing other fields does not trigger refetches)."""
    return dict(IMAGESETS[wildcards.imageset].spec.get("pds", {}))


def pds_candidate_labels(wildcards):
    """Labels of every candidate product of the set (known once the candidates checkpoint ran)."""
    from opnav.fetch.products import candidate_products

    table = checkpoints.pds_candidates.get(imageset=wildcards.imageset).output.candidates
    return [f"resources/{wildcards.imageset}/pds/products/{p}.lbl" for p in candidate_products(table)]


def pds_selected_files(wildcards):
    """FITS file and label of the product selected for one image."""
    from opnav.fetch.products import selected_product

    table = checkpoints.pds_select.get(imageset=wildcards.imageset).output.selection
    base = f"resources/{wildcards.imageset}/pds/products/{selected_product(table, wildcards.image)}"
    return {"fits": f"{base}.fit", "label": f"{base}.lbl"}


def pds_image_files(name):
    """The fetched frames of a `source: pds` set (fetch.smk makes them; docs/fetching.md)."""
    return [f"resources/{name}/images/{image}.{ext}" for image in image_ids(name) for ext in ("fits", "json")]


def _runnable_pds_sets():
    """The `source: pds` sets that can run: all when online, else those whose frames are cached.

    Each skipped set gets one message naming what is missing and how to fetch it.
    """
    runnable = []
    for name in sets_with_source("pds"):
        from opnav.fetch.products import missing_images  # imported only when a set fetches from PDS

        missing = missing_images(name, image_ids(name))
        if missing and OFFLINE:
            logger.warning(
                f"opnav: skipping image set {name}: {len(missing)} of {len(image_ids(name))} PDS frames not cached "
                f"(resources/{name}/images/{{{','.join(missing)}}}.fits); fetch them with "
                "`snakemake -j2 --config offline=false`"
            )
        else:
            runnable.append(name)
    return runnable


RUNNABLE_PDS_SETS = _runnable_pds_sets()
TABLE7_SETS = [name for name in ("paper_lorri_synth", "paper_lorri_pds")
               if name in IMAGESETS and (IMAGESETS[name].source != "pds" or name in RUNNABLE_PDS_SETS)]


def table7_fixes(wildcards):
    """The LORRI sets' fixes: the synthetic set always, the real frames when they are cached or fetched."""
    return {name: f"results/{name}/fixes.parquet" for name in TABLE7_SETS}


def final_outputs():
    """Everything `snakemake` builds by default (a `source: pds` set only when online or cached)."""
    outputs = []
    for name, imageset in IMAGESETS.items():
        if imageset.source == "pds" and name not in RUNNABLE_PDS_SETS:
            continue
        if imageset.source == "pds":
            outputs += pds_image_files(name)
        outputs += [f"results/{name}/fixes.parquet", f"results/{name}/status.parquet"]
    if "paper_sim_centroids" in IMAGESETS:
        outputs += ["results/tables/table4.parquet", "results/tables/table4.md"]
    if "paper_lorri_synth" in IMAGESETS:
        outputs += ["results/tables/table7.parquet", "results/tables/table7.md"]
    return outputs


wildcard_constraints:
    imageset="[A-Za-z0-9_]+",
    image="[A-Za-z0-9_.-]+",


# Tycho-2 sets (`star_catalog: {kind: tycho2}`): rule fetch_tycho2 in fetch.smk.
TYCHO2_SETS = [name for name, imageset in IMAGESETS.items() if "tycho2" in imageset.spec["star_catalog"]]


def star_catalog_files(name):
    """The fetched Tycho-2 table star ID of set `name` waits for when online; nothing otherwise."""
    if name in TYCHO2_SETS and not config["offline"]:
        return [f"resources/catalogs/tycho2/{name}.parquet"]
    return []


def tycho2_pointing_files(wildcards):
    """A fetched set's frame metadata (header pointing: the centre of each field's cone)."""
    if IMAGESETS[wildcards.imageset].source == "pds":
        return [f"resources/{wildcards.imageset}/images/{image}.json" for image in image_ids(wildcards.imageset)]
    return []
