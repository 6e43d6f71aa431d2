"""A file written whole or not at all: a temporary file beside it, then a rename.

Every writer of the package's outputs (run directories, worlds from ``import-map`` and
``import-svg``, sweep manifests, study tables, the editor's saves, ``report --sorted-csv``)
goes through :func:`write_text`, so that an interrupted or failed write leaves the old file
(or none), never half of a new one. The temporary file is named ``.NAME.XXXXXXXX.tmp``,
which ``cli.main.user_path`` maps back to ``NAME`` in an error message.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def write_text(path: Path, text: str, make_folders: bool = False) -> None:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` through a temporary file in the
    same folder, flushed to disk before the rename; with ``make_folders`` the missing
    folders of its path are made first (``mkdir -p``). Should the write fail, neither the
    temporary file nor a folder made for it is left; the error propagates."""
    made: list[Path] = []  # the missing folders, outermost first
    if make_folders:
        for folder in path.parents:
            if folder.exists():
                break
            made.insert(0, folder)
    tmp: str | None = None
    try:
        for folder in made:
            folder.mkdir(exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp",
                                   dir=path.parent or ".")
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0o022)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it 0600; give it an ordinary file's mode
        os.replace(tmp, path)
    except BaseException:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        for folder in reversed(made):
            try:
                folder.rmdir()  # only if still empty
            except OSError:
                break
        raise
