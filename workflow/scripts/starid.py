"""Snakemake adapter: stars and attitude of one image (results/S/stars/I.parquet, results/S/attitude/I.parquet).

An image without a solution gets an empty stars table and a NaN attitude row whose `reason` says why.
"""
from opnav.imageset import load_imageset
from opnav.starid.job import run_starid
from opnav.workflow_logging import log_to

with log_to(snakemake.log[0]):
    imageset = load_imageset(snakemake.input.imageset)
    if "metadata" in snakemake.input.keys():  # a fetched frame: its header pointing is the attitude prior
        from opnav.fetch.products import header_attitude_prior

        form = (imageset.spec.get("pds") or {}).get("header_prior", "wcs")
        imageset = imageset.with_image_fields(
            snakemake.wildcards.image, attitude_prior=header_attitude_prior(snakemake.input.metadata, form=form))
    run_starid(snakemake.input.detections, imageset, snakemake.wildcards.image,
               snakemake.output.stars, snakemake.output.attitude)
