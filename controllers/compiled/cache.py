"""numba's disk cache of the kernels, checked before the first kernel runs (METHODS.md 4.6).

numba checks a cached kernel against its own source file only, but a kernel carries the
code of what it calls from the other files (``frames`` of geometry.py inside
apf_kernel's ``velocities``): an edit there would leave it stale. A hash of every
source of this package, kept beside the cache (``kernels.sha256`` in :data:`FOLDER`),
decides; :func:`drop_stale_cache` deletes the cached kernels when it changed.

Importing this module (or any other) does nothing. :func:`check_cache` is the explicit
step, once per process: every way to a kernel goes through it first, since no kernel
runs without what these hand out, and each calls it before it does:
``geometry.tube_tables`` and ``walls.wall_tables`` (the tables every tube kernel
reads: the compiled controllers build them, the runner's compiled frames and wall
distances read them), ``native.DAQP.load`` (the solver's entry point) and
``native.clock_reads`` (the clock alone). ``warm_up`` (``python -m controllers.compiled``,
the bench's background warm-up) calls it as its first step.
"""

from __future__ import annotations

import hashlib
import os
import threading
from pathlib import Path

SOURCES = Path(__file__).parent  # the package whose *.py the hash covers
FOLDER = SOURCES / "__pycache__"  # numba's cache beside the sources (cache=True)
STAMP = "kernels.sha256"  # the hash of the sources the cached kernels were made from

_lock = threading.Lock()
_checked: set[Path] = set()  # folders this process has checked


def sources_digest() -> str:
    """sha256 of every source of this package (names and contents, in name order)."""
    digest = hashlib.sha256()
    for source in sorted(SOURCES.glob("*.py")):
        digest.update(source.name.encode() + b"\0" + source.read_bytes())
    return digest.hexdigest()


def drop_stale_cache(folder: Path = FOLDER) -> bool:
    """Delete numba's cached kernels in ``folder`` if any kernel source changed since they
    were made (the stamp beside them differs from :func:`sources_digest`), and write the
    new stamp; True if it did."""
    digest = sources_digest()
    stamp = folder / STAMP
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    try:
        for cached in [*folder.glob("*.nbi"), *folder.glob("*.nbc")]:
            cached.unlink(missing_ok=True)
        folder.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:  # a read-only install: numba then caches elsewhere or not at all
        return False
    return True


def check_cache() -> bool:
    """The step before the first kernel load: :func:`drop_stale_cache` on :data:`FOLDER`,
    once per process (later calls return False at once); True if it dropped kernels.

    A cache under ``NUMBA_CACHE_DIR`` is the user's to manage: it is left alone.
    """
    folder = FOLDER
    if folder in _checked:
        return False
    with _lock:
        if folder in _checked:
            return False
        dropped = False if os.environ.get("NUMBA_CACHE_DIR") else drop_stale_cache(folder)
        _checked.add(folder)
    return dropped


def checked() -> bool:
    """Whether this process has run :func:`check_cache` (on the current :data:`FOLDER`)."""
    return FOLDER in _checked
