# Simulation: synthetic frames and their truth tables for `source: synthetic` image sets (docs/scene.md),
# rendered in chunks of `chunk_size` frames, one job per chunk (docs/overview.md), a log line per frame; each
# chunk also writes its frame manifest, the one input of the chunk's navigation job (opnav.navigation.manifest).


for _name in sets_with_source("synthetic"):
    for _chunk, _images in image_chunks(_name).items():

        rule:
            name:
                f"render_{_name}_{_chunk}"
            input:
                imageset=str(IMAGESET_DIR / f"{_name}.yaml"),
                data=IMAGESETS[_name].scene_inputs,
            output:
                manifest=frame_manifest(_name, _chunk),  # first: what the chunk's navigation job asks for (navigate.smk)
                images=[f"resources/{_name}/images/{image}.fits" for image in _images],
                truth=[f"resources/{_name}/truth/{image}.parquet" for image in _images],
            params:
                images=list(_images),
            log:
                f"logs/{_name}/render/{_chunk}.log",
            conda:
                "../envs/opnav.yaml"
            script:
                "../scripts/render_chunk.py"
