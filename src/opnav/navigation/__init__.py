"""The single-frame navigation stage: one frame (or its stage tables) -> position fixes, with a warm context.

    image ─► detections ─► star ID ─► attitude ─► target ID (SIRA) ─► position fix (EODA)

Modules, each with one purpose:

* :mod:`.context` — :class:`ChainContext`, what every frame of a set shares, loaded once per job
  (camera, stage options, ephemeris, star catalog cut to the magnitude limit, pattern database);
* :mod:`.observations` — the records the fix needs (:class:`StarObservation`, :class:`TargetObservation`,
  :class:`ImageObservations`) and :func:`angular_sigma_rad`;
* :mod:`.measurements` — stage tables -> observations (aberration with the barycentric velocity, phase
  correction), :func:`attitude_with_covariance`;
* :mod:`.plan`, :mod:`.fixes`, :mod:`.rows` — which fixes a set asks for, computing them (with light time,
  :mod:`.light_time`), and the ``fixes`` rows;
* :mod:`.image_chain` — target ID and fixes on one image's tables;
* :mod:`.given_centroids` — sets of identified centroids given as tables (the paper's Table 1);
* :mod:`.epoch_check` — the set's epoch against the frame's DATE-OBS/EXPTIME;
* :mod:`.frame` — :func:`navigate` (``opnav.navigate``) and :func:`run_frame`: the whole chain on one
  frame, with stage timings and a status;
* :mod:`.chunk` — a chunk of frames in one workflow job: the per-image tables and the ``status`` rows;
* :mod:`.manifest` — the frame manifest a chunk job depends on (one input instead of hundreds);
* :mod:`.status` — the ``status`` table (every image: stage, status, reason, counts, CPU per stage).
"""

from opnav.lazy import lazy_names

# Imported on first use (opnav.lazy): the workflow's gathering and its end-of-run summary read the status
# table without loading the chain (detection, star ID, catalogs).
lazy_names(__name__, {
    "ChunkResult": "opnav.navigation.chunk",
    "FrameOutputs": "opnav.navigation.chunk",
    "frame_outputs": "opnav.navigation.chunk",
    "log_job_cpu": "opnav.navigation.status",
    "run_centroid_chunk": "opnav.navigation.chunk",
    "run_chunk": "opnav.navigation.chunk",
    "STAGES": "opnav.navigation.status",
    "STATUSES": "opnav.navigation.status",
    "failed_summary": "opnav.navigation.status",
    "read_status": "opnav.navigation.status",
    "status_row": "opnav.navigation.status",
    "status_table": "opnav.navigation.status",
    "ChainContext": "opnav.navigation.context",
    "FrameManifest": "opnav.navigation.manifest",
    "read_frame_manifest": "opnav.navigation.manifest",
    "write_frame_manifest": "opnav.navigation.manifest",
    "EPOCH_TOLERANCE_S": "opnav.navigation.epoch_check",
    "check_epoch": "opnav.navigation.epoch_check",
    "PositionsAtEmission": "opnav.navigation.fixes",
    "compute_fix": "opnav.navigation.fixes",
    "compute_fix_with_light_time": "opnav.navigation.fixes",
    "frames_mixed_fix": "opnav.navigation.fixes",
    "navigate_observations": "opnav.navigation.fixes",
    "FrameNavigation": "opnav.navigation.frame",
    "navigate": "opnav.navigation.frame",
    "run_frame": "opnav.navigation.frame",
    "observations_from_centroids": "opnav.navigation.given_centroids",
    "read_centroid_table": "opnav.navigation.given_centroids",
    "identify_image_targets": "opnav.navigation.image_chain",
    "navigate_image": "opnav.navigation.image_chain",
    "positions_at_emission": "opnav.navigation.light_time",
    "attitude_with_covariance": "opnav.navigation.measurements",
    "observer_velocity": "opnav.navigation.measurements",
    "star_attitude": "opnav.navigation.measurements",
    "star_observations": "opnav.navigation.measurements",
    "target_observations": "opnav.navigation.measurements",
    "ImageObservations": "opnav.navigation.observations",
    "StarObservation": "opnav.navigation.observations",
    "TargetObservation": "opnav.navigation.observations",
    "angular_sigma_rad": "opnav.navigation.observations",
    "FixRequest": "opnav.navigation.plan",
    "plan_fixes": "opnav.navigation.plan",
    "fix_row": "opnav.navigation.rows",
})

__all__ = ["ChainContext", "ChunkResult", "EPOCH_TOLERANCE_S", "FixRequest", "FrameManifest", "FrameNavigation",
           "FrameOutputs", "read_frame_manifest", "write_frame_manifest",
           "ImageObservations", "PositionsAtEmission", "STAGES", "STATUSES", "StarObservation",
           "TargetObservation", "angular_sigma_rad", "attitude_with_covariance", "check_epoch", "compute_fix",
           "compute_fix_with_light_time", "failed_summary", "fix_row", "frame_outputs", "frames_mixed_fix",
           "identify_image_targets", "log_job_cpu", "navigate", "navigate_image", "navigate_observations",
           "observations_from_centroids", "observer_velocity", "plan_fixes", "positions_at_emission",
           "read_centroid_table", "read_status", "run_centroid_chunk", "run_chunk", "run_frame", "star_attitude",
           "star_observations", "status_row", "status_table", "target_observations"]
