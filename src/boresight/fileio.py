"""Writing files atomically: a temporary file beside the target, then a rename.

A reader never sees half a file, and a failed write leaves the old file (or
none) in place.  The new file gets the permissions an ordinary ``open`` would
give it (0666 less the umask), not the 0600 of ``tempfile.mkstemp``.
"""

import contextlib
import os
import tempfile
from pathlib import Path

from boresight.errors import InputError


def writable_path(path) -> Path:
    """``path`` as a file Boresight may write, checked before any work is done on it.

    Its folder must exist (an output's folder is never made silently, so that a
    mistyped path is not taken for a new one) and ``path`` must not be a folder.

    >>> writable_path("/no/such/folder/out.png")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    boresight.errors.InputError: /no/such/folder/out.png: the folder ... does not exist; ...
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise InputError(f"{path}: the folder {directory} does not exist; create it first")
    if path.is_dir():
        raise InputError(f"{path}: is a folder; give the path of a file to write")
    return path


@contextlib.contextmanager
def atomic_path(path, suffix: str | None = None):
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    ``path`` is checked by :func:`writable_path` first.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "out.txt"
    >>> with atomic_path(target) as temporary:
    ...     _ = pathlib.Path(temporary).write_text("done")
    >>> target.read_text()
    'done'
    """
    path = writable_path(path)
    directory = path.parent if str(path.parent) else Path(".")
    fd, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix,
                                     dir=directory)
    os.close(fd)
    try:
        yield temporary
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)
