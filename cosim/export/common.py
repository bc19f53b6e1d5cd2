"""What both exports share: their error, the mark of our own exports, atomic writes."""

from __future__ import annotations

import zipfile
from pathlib import Path

# generationTool of every file we export: an existing output is overwritten only if it
# carries this mark (an FMU's modelDescription.xml, an SSP's SystemStructure.ssd)
EXPORT_TOOL = "sip-cosim cosim export"


class ExportError(ValueError):
    """An export that cannot be done; the message says what and which input."""


def is_our_export(path: Path, member: str) -> bool:
    """Whether ``path`` is a zip whose ``member`` names :data:`EXPORT_TOOL` as generationTool."""
    from lxml import etree

    try:
        with zipfile.ZipFile(path) as zf:
            root = etree.fromstring(zf.read(member))
    except (OSError, KeyError, zipfile.BadZipFile, etree.XMLSyntaxError):
        return False
    return (root.get("generationTool") or "").startswith(EXPORT_TOOL)


def check_output(path: Path, member: str, what: str) -> Path:
    """The output path, after checking that writing it destroys nothing of anyone else's."""
    path = Path(path)
    if path.is_dir():
        raise ExportError(f"{path}: is a folder; expected the {what} file to write")
    if path.exists() and not is_our_export(path, member):
        raise ExportError(f"{path}: exists and is not an export of cosim (its {member} does not "
                          f"name {EXPORT_TOOL!r} as generationTool); remove it or choose "
                          "another path")
    if not path.parent.exists():
        raise ExportError(f"{path}: the folder {path.parent} does not exist")
    return path


def atomic_zip(path: Path, members: dict[str, bytes]) -> None:
    """Write the zip under a temporary name in the same folder, then rename it (the builder's
    own reproducible zip and atomic write, so exports get the normal file mode too)."""
    from fmu_build.files import atomic_write, write_zip

    atomic_write(path, lambda p: write_zip(p, members))
