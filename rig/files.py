"""Small files the campaign keeps beside its run files, written whole or not at all.

`write_whole(path, data)`: into `PATH.part` beside it, flushed to disk, then renamed over `path`,
so that a reader, a crash or a full disk never leaves a half-written `campaign.yaml`,
`manifest.json` or drive profile (the old one stays). A failure is an OSError that names the file
(a write's own error does not), and the part file is removed.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

__all__ = ["named", "write_whole"]


def write_whole(path: str | Path, data: bytes | str) -> None:
    """Write `data` (str: UTF-8) to `path` whole (module docstring); makes the parent folder."""
    path = Path(path)
    part = path.with_name(path.name + ".part")
    raw = data.encode() if isinstance(data, str) else data
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(part, "wb") as f:
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
        os.replace(part, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            part.unlink()
        raise named(path, exc) from exc


def named(path: str | Path, exc: OSError) -> OSError:
    """`exc` as an OSError whose message names `path` (a write's own error does not)."""
    return OSError(exc.errno, f"cannot write {path}: {exc.strerror or exc}")
