"""Snakemake adapter: a set's fixes in one table, the status of every image in another, and one line on how
many frames gave no fix."""
import resource

STARTED = resource.getrusage(resource.RUSAGE_SELF)  # CPU of Python and Snakemake's script preamble so far

from opnav.navigation import failed_summary, log_job_cpu  # noqa: E402
from opnav.tables import gather_tables, write_table  # noqa: E402
from opnav.workflow_logging import log_to  # noqa: E402

with log_to(snakemake.log[0]) as log:
    write_table(gather_tables(snakemake.input.fixes, "fixes"), snakemake.output.fixes, "fixes")
    status = gather_tables(snakemake.input.status, "status")
    write_table(status, snakemake.output.status, "status")
    log.info("%s", failed_summary(snakemake.wildcards.imageset, status))
    log_job_cpu(None, STARTED)
