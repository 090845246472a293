"""Writing output files safely: never a half-written file under the final name.

``atomic_output(path)`` yields a temporary path in the destination folder; when the
block ends normally the temporary file is renamed over ``path`` (atomic on one file
system), otherwise it is removed. The file gets the permissions an ordinary
``open(path, "w")`` would give (``tempfile.mkstemp`` makes them owner-only).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_output(path, *, suffix: str = ".tmp") -> Iterator[Path]:
    """Context manager yielding a temporary path to write; renamed to ``path`` on success.

    Raises OSError (from the file system) when the folder is missing or not writable.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
