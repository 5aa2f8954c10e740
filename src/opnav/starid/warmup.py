"""The compiled star-ID loops: compiled once per installation, with a message while it happens.

numba compiles opnav.starid.kernels, opnav.starid.camera_fit, opnav.starid.frame_kernels and
opnav.wahba_core on first use and caches the machine code on disk
(``cache=True``: in each package's ``__pycache__``, or numba's user cache
directory when that is not writable; ``NUMBA_CACHE_DIR`` moves it). The first
star identification after an installation therefore compiles for a while
(measured: benchmarks/README.md). :func:`ensure_compiled`, called before every
solve and memoized per process, looks at the caches: when a loop has none for
this source it logs one WARNING saying so, compiles all of them on a tiny
problem, and logs the time it took. Processes that start together (``snakemake
-j2`` running two star-ID jobs on a fresh installation) take turns through a
file lock beside the cache, so the second loads what the first compiled
instead of compiling the same code at the same time. ``opnav starid-db build``
calls it too, so that an installation can compile at set-up time.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import logging
import time
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)


def _dispatchers() -> list:
    from opnav.starid import camera_fit, frame_kernels, kernels
    # the loops the solver calls from Python (frame_kernels.usable_centroids, pinhole_directions and trial_vectors
    # compile into kernels.centroid_inputs and kernels.search_levels: no cache of their own)
    return [kernels.search_levels, kernels.centroid_inputs, camera_fit.verify_model, frame_kernels.band_cone,
            frame_kernels.edge_fov, frame_kernels.radial_moments]


def missing_caches() -> list[str]:
    """Names of the compiled loops with no on-disk cache for their current source (empty: all cached)."""
    missing = []
    for dispatcher in _dispatchers():
        try:
            index = dispatcher._cache._cache_file._load_index()  # numba internals: {} when absent or stale
        except Exception:  # noqa: BLE001 - a numba without this layout: assume it must compile
            index = {}
        if not index:
            missing.append(dispatcher.py_func.__qualname__)
    return missing


@functools.lru_cache(maxsize=1)
def ensure_compiled() -> float:
    """Compile (or load) every star-ID loop once per process; returns the seconds it took (module docstring)."""
    started = time.perf_counter()
    if not missing_caches():
        return 0.0
    with _compile_lock():
        missing = missing_caches()  # another process may have compiled them while this one waited
        if missing:
            log.warning("compiling opnav's star-identification loops for this installation (%s): once, up to a "
                        "minute; later runs load them from the cache", ", ".join(missing))
            _exercise()
    elapsed = time.perf_counter() - started
    if missing:
        log.warning("star-identification loops compiled in %.0f s", elapsed)
    return elapsed


@contextlib.contextmanager
def _compile_lock():
    """An exclusive lock on ``opnav-starid.lock`` in the loops' cache directory (none where it cannot be made)."""
    from opnav.starid import kernels

    try:
        directory = Path(kernels.search_levels._cache._cache_path)  # numba internals: where the cache goes
        directory.mkdir(parents=True, exist_ok=True)
        handle = open(directory / "opnav-starid.lock", "a")
    except (AttributeError, OSError):
        yield
        return
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            log.warning("waiting for another process compiling opnav's star-identification loops")
            fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _exercise() -> None:
    """Run the solver's loops once on a tiny synthetic sky (60 stars), with the argument types of a real solve
    (the solver's own functions, not :func:`opnav.starid.identify_centroids`, which calls this)."""
    from opnav.attitude import attitude_from_radec_roll
    from opnav.camera import PinholeCamera
    from opnav.catalog import StarCatalog
    from opnav.errors import NoSolutionError
    from opnav.starid.database import DatabaseOptions, build_database
    from opnav.starid.inputs import prepare_centroids
    from opnav.starid.lost_in_space import solve_lost_in_space
    from opnav.starid.options import StarIdOptions
    from opnav.starid.verify import camera_prior

    rng = np.random.default_rng(0)
    n = 60
    catalog = StarCatalog("warm-up", np.array([f"S{i}" for i in range(n)], dtype=object), rng.uniform(0.0, 8.0, n),
                          rng.uniform(-4.0, 4.0, n), np.zeros(n), np.zeros(n), rng.uniform(1.0, 6.0, n),
                          np.full(n, 2000.0))
    database = build_database(catalog, DatabaseOptions(3.0, 4.0, 7.0, ratio_bins=10))
    camera = PinholeCamera.from_fov(400, 400, 3.5)
    matrix = attitude_from_radec_roll(4.0, 0.0, 10.0)
    v = catalog.directions_icrf(2000.0) @ matrix.T
    x, y = camera.uvw_to_pixel(v[v[:, 0] > 0.99])
    inside = camera.in_frame(x, y)
    options = StarIdOptions()
    prepared = prepare_centroids(x[inside], y[inside], camera, options)
    try:
        solve_lost_in_space(prepared, camera, [database], catalog, 2000.0, options,
                            camera_prior(camera, options), "warm-up")
    except NoSolutionError:
        pass
