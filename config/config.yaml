# opnav workflow configuration. Validated against workflow/schemas/config.schema.yaml.
# offline: true never touches the network (the shipped default); false fetches what is missing.
offline: true
imagesets:
  - paper_sim_centroids
  - paper_sim_image
  - paper_lorri_synth
  - paper_lorri_pds
  - cruise_earth_moon
  - lorri_file_example
  - aster_cruise_synth
# Frames per job of the per-image stages and of rendering (docs/overview.md): a job pays the start-up
# (~0.15 s of CPU for Python and Snakemake's script preamble, ~3.5 s for opnav's imports and the set's catalog,
# database and ephemeris: benchmarks/bench_stream.py) once per chunk.
chunk_size: 50
# The only hosts fetch rules may contact, over https (PDS Ring-Moon Systems Node, CDS VizieR, JPL Horizons).
allowed_hosts:
  - pds-rings.seti.org
  - vizier.cds.unistra.fr
  - ssd.jpl.nasa.gov
