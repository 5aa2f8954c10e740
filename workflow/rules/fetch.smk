# Fetching real data for `source: pds` image sets (docs/fetching.md):
#   index (label + table) -> checkpoint pds_candidates (products near each image time)
#   -> one label fetch per candidate -> checkpoint pds_select (the wanted binning)
#   -> one FITS fetch per selected product -> resources/{imageset}/images/{image}.fits/.lbl/.json
# Network rules are localrules; each download retries transient failures itself (fetch_retries, with
# backoff; a dead network fails in under a minute: opnav.fetch.http), goes to a temporary name, is checked
# (size, checksum) and renamed. With `offline: true` these rules are not defined at all, so no job
# can touch the network; final_outputs() (common.smk) skips a set whose frames are not cached.
# Input functions and PDS_SETS live in common.smk.
if PDS_SETS and not config["offline"]:

    localrules:
        pds_index,
        pds_label,
        pds_data,

    rule pds_index:
        """Download the PDS index label and table of a `source: pds` set."""
        output:
            label="resources/{imageset}/pds/index.lbl",
            table="resources/{imageset}/pds/index.tab",
        params:
            pds=pds_params,
        log:
            "logs/{imageset}/fetch/pds_index.log",
        wildcard_constraints:
            imageset="|".join(PDS_SETS),
        conda:
            "../envs/opnav.yaml"
        script:
            "../scripts/fetch_pds_index.py"

    checkpoint pds_candidates:
        """Products of the index whose exposure is near each image's epoch_utc."""
        input:
            label="resources/{imageset}/pds/index.lbl",
            table="resources/{imageset}/pds/index.tab",
        output:
            candidates="resources/{imageset}/pds/candidates.csv",
        params:
            pds=pds_params,
            images=lambda wildcards: [image.spec for image in IMAGESETS[wildcards.imageset].images],
        log:
            "logs/{imageset}/fetch/pds_candidates.log",
        wildcard_constraints:
            imageset="|".join(PDS_SETS),
        conda:
            "../envs/opnav.yaml"
        script:
            "../scripts/pds_candidates.py"

    rule pds_label:
        """Download one candidate product's PDS3 label."""
        input:
            candidates=ancient("resources/{imageset}/pds/candidates.csv"),
        output:
            label="resources/{imageset}/pds/products/{product}.lbl",
        params:
            pds=pds_params,
        log:
            "logs/{imageset}/fetch/{product}_label.log",
        wildcard_constraints:
            imageset="|".join(PDS_SETS),
            product="[a-z0-9_]+",
        conda:
            "../envs/opnav.yaml"
        script:
            "../scripts/fetch_pds_label.py"

    checkpoint pds_select:
        """Per image, the nearest candidate with the wanted binning (read from its label)."""
        input:
            candidates="resources/{imageset}/pds/candidates.csv",
            labels=pds_candidate_labels,
        output:
            selection="resources/{imageset}/pds/selection.csv",
        params:
            pds=pds_params,
        log:
            "logs/{imageset}/fetch/pds_select.log",
        wildcard_constraints:
            imageset="|".join(PDS_SETS),
        conda:
            "../envs/opnav.yaml"
        script:
            "../scripts/pds_select.py"

    rule pds_data:
        """Download the FITS file of one selected product (size checked against its label)."""
        input:
            selection=ancient("resources/{imageset}/pds/selection.csv"),
            label=ancient("resources/{imageset}/pds/products/{product}.lbl"),
        output:
            fits="resources/{imageset}/pds/products/{product}.fit",
        params:
            pds=pds_params,
        log:
            "logs/{imageset}/fetch/{product}_data.log",
        wildcard_constraints:
            imageset="|".join(PDS_SETS),
            product="[a-z0-9_]+",
        conda:
            "../envs/opnav.yaml"
        script:
            "../scripts/fetch_pds_data.py"

    rule pds_image:
        """One fetched frame in opnav orientation (row 0 at the top), its label and metadata (header prior)."""
        input:
            unpack(pds_selected_files),
        output:
            fits="resources/{imageset}/images/{image}.fits",
            label="resources/{imageset}/images/{image}.lbl",
            metadata="resources/{imageset}/images/{image}.json",
        log:
            "logs/{imageset}/fetch/{image}_image.log",
        wildcard_constraints:
            imageset="|".join(PDS_SETS),
        conda:
            "../envs/opnav.yaml"
        script:
            "../scripts/pds_image.py"


# Tycho-2 for `star_catalog: {kind: tycho2}` sets (docs/fetching.md): one VizieR cone search per field, merged
# into resources/catalogs/tycho2/{imageset}.parquet (provenance sidecar). Offline no rule exists and the set
# reads its fetched file if verified, else its bundled `extract` (opnav.catalog.resolve_star_catalog).
# TYCHO2_SETS and the input functions live in common.smk.
if TYCHO2_SETS and not config["offline"]:

    localrules:
        fetch_tycho2,

    rule fetch_tycho2:
        """Tycho-2 (I/259) around every field of a set, with proper motions, cached with provenance."""
        input:
            imageset=imageset_file,
            metadata=tycho2_pointing_files,
        output:
            catalog="resources/catalogs/tycho2/{imageset}.parquet",
            sidecar="resources/catalogs/tycho2/{imageset}.parquet.json",
        log:
            "logs/{imageset}/fetch/tycho2.log",
        wildcard_constraints:
            imageset="|".join(TYCHO2_SETS),
        conda:
            "../envs/opnav.yaml"
        script:
            "../scripts/fetch_tycho2.py"
