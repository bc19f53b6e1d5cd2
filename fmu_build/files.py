"""Small file helpers of the builder (standard library only: the up-to-date check of
``cosim build`` imports this without CasADi or numpy)."""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path


def file_mode() -> int:
    """The mode of a newly created ordinary file: 0666 minus the umask (0644 for umask 022).
    ``mkstemp`` creates 0600 files and ``os.replace`` keeps that mode, which made every FMU
    unreadable to other users (issue 10)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write(path: Path, write) -> None:
    """``write(tmp)`` into a temporary sibling, give it the normal file mode, rename it to
    ``path``; on any failure the temporary file is removed and ``path`` is untouched."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
