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


def write_zip(path: Path, members: dict[str, bytes]) -> None:
    """A reproducible zip: members sorted, fixed timestamps, mode 0644 inside the archive."""
    import zipfile

    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name in sorted(members):
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, members[name])


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# ------------------------------------------------------------------ reading FMU archives


class FmuArchiveError(ValueError):
    """An FMU file that cannot be read, is not a zip archive, or is damaged. ``str(e)`` is one
    line naming the file (and the damaged member), ``e.problem`` the same without the file."""

    def __init__(self, message: str, problem: str | None = None):
        super().__init__(message)
        self.problem = problem or message


REBUILD_HINT = "rebuild with `cosim build`"


def _damaged(path, what: str) -> FmuArchiveError:
    return FmuArchiveError(f"damaged FMU {path}: {what}; {REBUILD_HINT}",
                           f"damaged FMU: {what}; {REBUILD_HINT}")


def _about(path, problem: str) -> FmuArchiveError:
    return FmuArchiveError(f"{path}: {problem}", problem)


def _readable(path) -> None:
    try:
        with open(path, "rb") as f:
            f.read(1)
    except PermissionError:
        raise _about(path, "permission denied (the file is not readable by this user; check "
                           "its mode with `ls -l`)") from None
    except IsADirectoryError:
        raise _about(path, "is a folder, not an FMU file") from None
    except FileNotFoundError:
        raise _about(path, "no such file") from None


def _open_zip(path):
    import zipfile

    _readable(path)
    if not zipfile.is_zipfile(path):
        raise _about(path, "not an FMU: the file is not a zip archive")
    try:
        return zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError) as e:
        raise _damaged(path, str(e)) from None


def _member_error(path, zf, info, sink) -> None:
    """Read one member (CRC checked by zipfile), passing its blocks to ``sink``; a damaged
    member becomes an :class:`FmuArchiveError` naming it."""
    import zipfile
    import zlib

    try:
        with zf.open(info) as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                sink(block)
    except zipfile.BadZipFile as e:
        what = "CRC error" if "CRC" in str(e) else str(e)
        raise _damaged(path, f"{what} in {info.filename}") from None
    except (zlib.error, EOFError, ValueError, NotImplementedError) as e:
        raise _damaged(path, f"{info.filename} cannot be decompressed ({e})") from None


def check_fmu_archive(path) -> None:
    """Raise :class:`FmuArchiveError` unless ``path`` is a readable zip whose members all
    decompress with the right CRC-32 (about 25 ms for the largest project FMU)."""
    with _open_zip(path) as zf:
        for info in zf.infolist():
            _member_error(path, zf, info, lambda _b: None)


def extract_fmu(path, prefix: str = "sip-cosim-fmu-", dir: str | None = None) -> str:
    """Unpack ``path`` into a new temporary folder and return it (the caller removes it). On
    any failure (a damaged member, a full disk, Ctrl-C) the folder is removed before the
    error propagates: no partial binary is left in the temporary folder."""
    import shutil

    root = Path(tempfile.mkdtemp(prefix=prefix, dir=dir))
    try:
        with _open_zip(path) as zf:
            for info in zf.infolist():
                target = (root / info.filename).resolve()
                if root.resolve() not in target.parents and target != root.resolve():
                    raise _damaged(path, f"member {info.filename} points outside the archive")
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                with open(target, "wb") as out:
                    _member_error(path, zf, info, out.write)
    except BaseException:
        shutil.rmtree(root, ignore_errors=True)
        raise
    return str(root)
