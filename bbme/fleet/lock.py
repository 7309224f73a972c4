"""One run at a time in a batch folder: two runs there would take the same units and replace each other's files."""

from __future__ import annotations

import os
from contextlib import contextmanager

from ..outputs import OutputError

__all__ = ["folder_lock"]


@contextmanager
def folder_lock(path):
    """Hold an exclusive lock on the file ``path`` while inside; OutputError at once if another run holds it.

    The lock (``flock``) goes with the process, so a run that is killed never
    leaves the folder locked.
    """
    try:
        import fcntl
    except ImportError:  # not on a POSIX system: no lock, as before
        yield
        return
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "another process"
            raise OutputError(f"{os.path.dirname(path) or '.'} is in use by another bbme batch (pid {holder}); "
                              f"wait for it to end or choose another --out-dir") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield
    finally:
        os.close(fd)
