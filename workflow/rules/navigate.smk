# The per-image chain — detection, star ID and attitude, target ID (SIRA), position fixes — in chunks of
# `chunk_size` frames, one job per chunk (docs/overview.md): each job loads the set's warm context once
# (opnav.navigation.ChainContext) and writes, for each of its images, the tables of the data contract
# (results/S/{detections,stars,attitude,targets,fixes}/I.parquet), the chunk's status rows and its fixes
# (results/S/chunks/cNNN.status.parquet, cNNN.fixes.parquet). `source: centroids` sets (identified centroids given as tables) start at
# the fixes. A chunk job's one frame input is the chunk's frame manifest (resources/S/chunks/cNNN.frames.json,
# written by rendering, or by frames_S_cNNN from user or fetched files): Snakemake tests every input against
# every output when a job ends, and a chunk has thousands of outputs. Per set, gather_set writes
# results/S/fixes.parquet and results/S/status.parquet.


for _name in sets_with_source("file", "pds"):
    for _chunk, _images in image_chunks(_name).items():

        rule:
            name:
                f"frames_{_name}_{_chunk}"
            input:
                frames=[frame_file(_name, image) for image in _images],
                metadata=([f"resources/{_name}/images/{image}.json" for image in _images]
                          if IMAGESETS[_name].source == "pds" else []),
            output:
                manifest=frame_manifest(_name, _chunk),
            params:
                imageset=_name,
                images=list(_images),
            log:
                f"logs/{_name}/frames/{_chunk}.log",
            conda:
                "../envs/opnav.yaml"
            script:
                "../scripts/frame_manifest.py"


for _name in sets_with_source(*IMAGE_SOURCES, "centroids"):
    _source = IMAGESETS[_name].source
    for _chunk, _images in image_chunks(_name).items():

        rule:
            name:
                f"navigate_{_name}_{_chunk}"
            input:
                imageset=str(IMAGESET_DIR / f"{_name}.yaml"),
                manifest=[frame_manifest(_name, _chunk)] if _source != "centroids" else [],
                ephemerides=ephemeris_files(_name),
                star_catalog=star_catalog_files(_name),  # a kind-tycho2 set's fetched stars (fetch.smk), online
            output:
                # the chunk's own tables first: Snakemake finds the producer of a file by trying a rule's outputs
                # in order (a regex compiled for each one tried), and gather_set asks for these
                status=f"results/{_name}/chunks/{_chunk}.status.parquet",
                chunk_fixes=f"results/{_name}/chunks/{_chunk}.fixes.parquet",
                **({stage: stage_tables(_name, _images, stage) for stage in ("detections", "stars", "attitude",
                                                                              "targets")}
                   if _source != "centroids" else {}),
                fixes=stage_tables(_name, _images, "fixes"),
            params:
                images=list(_images),
                # the TAN-SIP WCS of every solved frame (not declared: an unsolved frame has none)
                wcs=[f"results/{_name}/wcs/{image}.wcs" for image in _images] if _source != "centroids" else None,
            log:
                f"logs/{_name}/navigate/{_chunk}.log",
            conda:
                "../envs/opnav.yaml"
            script:
                "../scripts/navigate_chunk.py"


rule gather_set:
    """All fixes of an image set in one table (results/S/fixes.parquet), and the status of every image
    (results/S/status.parquet: the stage its chain reached, its status and the reason); one job per set."""
    input:
        fixes=lambda wildcards: chunk_tables(wildcards, "fixes"),
        status=lambda wildcards: chunk_tables(wildcards, "status"),
    output:
        fixes="results/{imageset}/fixes.parquet",
        status="results/{imageset}/status.parquet",
    log:
        "logs/{imageset}/gather.log",
    conda:
        "../envs/opnav.yaml"
    script:
        "../scripts/gather_set.py"
