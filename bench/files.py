"""Atomic file writes (METHODS.md section 6: "writes are atomic"), JSON/CSV helpers and
the content hash of a JSON-able object; a leaf: the closed loop and the tables both use it.

Every writer renders the whole file in memory, writes it to a temporary file in
the target's directory and moves it into place with ``os.replace``, so a reader
(or an interrupted run) sees either the old file or the new one, never a part.
Parent directories are created as needed. A new file gets the mode an ordinary
``open`` would give it (0o666 less the process umask), a replaced file keeps its mode.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import io
import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure


def _umask() -> int:
    """The process umask (read by setting it, then restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _mode_for(path: Path) -> int:
    """Permission bits for ``path``: those of the file it replaces, else 0o666 & ~umask
    (``mkstemp`` creates its temp file 0o600, whatever the umask)."""
    try:
        return path.stat().st_mode & 0o7777
    except OSError:
        return 0o666 & ~_umask()


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file + ``os.replace``); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, _mode_for(path))
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write UTF-8 ``text`` atomically."""
    return write_bytes(path, text.encode("utf-8"))


def to_jsonable(obj: Any) -> Any:
    """Plain-JSON form of ``obj``: numpy scalars and arrays to Python, NaN and inf to None.

    Strict JSON has no NaN; a metric that is undefined (for example the minimum pair
    distance of a single robot) is written as ``null``.
    """
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        value = float(obj)
        return value if math.isfinite(value) else None
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return obj


def dumps_json(obj: Any) -> str:
    """Deterministic JSON text: keys in insertion order, 2-space indent, trailing newline."""
    return json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n"


def content_hash(obj: Any) -> str:
    """Short SHA-256 of the canonical JSON of ``obj`` (sorted keys) [16 hex digits]."""
    text = json.dumps(to_jsonable(obj), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def write_json(path: str | os.PathLike[str], obj: Any) -> Path:
    """Write ``obj`` as JSON atomically (see :func:`to_jsonable` for the conversions)."""
    return write_text(path, dumps_json(obj))


def read_json(path: str | os.PathLike[str]) -> Any:
    """Read a JSON file."""
    return json.loads(Path(path).read_text(encoding="utf-8"))


def write_csv(path: str | os.PathLike[str], df: pd.DataFrame) -> Path:
    """Write a DataFrame as CSV (no index; floats round-trip exactly) atomically."""
    return write_text(path, df.to_csv(index=False, lineterminator="\n"))


def write_npz(path: str | os.PathLike[str], **arrays: Any) -> Path:
    """Write numpy arrays to a compressed ``.npz`` atomically."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return write_bytes(path, buf.getvalue())


def savefig(fig: Figure, path: str | os.PathLike[str], **kwargs: Any) -> Path:
    """Save a matplotlib figure atomically; the format follows the file suffix."""
    path = Path(path)
    buf = io.BytesIO()
    kwargs.setdefault("format", path.suffix.lstrip(".") or "png")
    fig.savefig(buf, **kwargs)
    return write_bytes(path, buf.getvalue())


def file_stamp() -> str:
    """The UTC time for a file name: ``20250131T120000Z``."""
    return _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%SZ")


def backup(path: str | os.PathLike[str]) -> Path:
    """Copy ``path`` to ``<name>.bak-<UTC time>`` beside it (a free name), atomically;
    returns the copy. What ``--force`` and repairs do before they change a file."""
    path = Path(path)
    target = path.with_name(f"{path.name}.bak-{file_stamp()}")
    n = 1
    while target.exists():
        target = path.with_name(f"{path.name}.bak-{file_stamp()}-{n}")
        n += 1
    return write_bytes(target, path.read_bytes())
