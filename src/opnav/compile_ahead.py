"""The star-ID loops compiled in a second process while this one compiles detection (a fresh installation).

numba compiles opnav's loops on first use and caches the machine code on disk
(``cache=True``; opnav.starid.warmup). On a fresh installation the first frame
through the chain therefore compiles the detection loops (opnav.image: about 23 s
of CPU) and then the star-ID loops (about 24 s), one after the other in one
process (benchmarks/README.md, "first star ID after a fresh installation").
:func:`compile_star_id_ahead`, called before a frame that will go on to star ID is
detected, starts the star-ID compilation in a second Python process when its cache
is missing, so that on a machine with two cores both compile at once. The
process's star ID then finds the cache: opnav.starid.warmup's file lock makes it
wait while the second process is still compiling, and it loads what that process
wrote (or, if the second process could not start or failed, compiles as before).
The second process logs opnav.starid.warmup's messages to this process's stderr; this process waits for
it before exiting (normally it has finished by then: star ID waited for it), so that no process outlives
the command and its CPU time counts as the command's. ``OPNAV_COMPILE_AHEAD=0`` in the environment turns
this off (one process compiles everything in turn: the comparison of benchmarks/bench_first_starid.py).
"""

from __future__ import annotations

import atexit
import logging
import os
import subprocess
import sys

log = logging.getLogger(__name__)

_COMPILE = "from opnav.starid.warmup import ensure_compiled; ensure_compiled()"


def compile_star_id_ahead() -> subprocess.Popen | None:
    """Start compiling the star-ID loops in a second process if their cache is missing; the process, or None
    (cache present, or the process could not be started: star ID then compiles in this one)."""
    if os.environ.get("OPNAV_COMPILE_AHEAD", "1").strip() == "0":
        return None
    from opnav.starid.warmup import missing_caches

    missing = missing_caches()
    if not missing:
        return None
    try:
        child = subprocess.Popen([sys.executable, "-c", _COMPILE], stdin=subprocess.DEVNULL,
                                 stdout=subprocess.DEVNULL)
    except OSError as error:
        log.warning("could not start a second process to compile the star-identification loops (%s); they are "
                    "compiled when star ID first runs", error)
        return None
    log.warning("compiling opnav's star-identification loops (%s) in a second process (pid %d) while detection "
                "compiles: once per installation", ", ".join(missing), child.pid)
    atexit.register(_finish, child)
    return child


def _finish(child: subprocess.Popen) -> None:
    """Wait for the compiling process at exit (it writes the cache every later run loads)."""
    if child.poll() is None:
        log.warning("waiting for the star-identification loops to finish compiling (pid %d)", child.pid)
        child.wait()
