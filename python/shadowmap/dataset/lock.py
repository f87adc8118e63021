"""One builder per store: an OS lock (``flock``) on ``DIR/build.lock``.

The kernel drops a flock when its holder dies, kill -9 included, so a resume
never has to judge whether a recorded builder is still alive; the PID written
into the file only makes the "busy" message useful.
"""

from __future__ import annotations

import fcntl
import os
import re
import shutil
from pathlib import Path

LOCK = "build.lock"


class Busy(Exception):
    """The lock at ``path`` is held (by ``pid`` when it could be read)."""

    def __init__(self, path: Path, pid: int | None):
        super().__init__(f"{path} is locked by PID {pid}")
        self.path, self.pid = path, pid


def _try_flock(fd: int) -> bool:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


def acquire(root: Path) -> int:
    """Lock ``root/build.lock`` (created if absent) and record our PID; returns the fd."""
    path = Path(root) / LOCK
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    if not _try_flock(fd):
        try:
            pid: int | None = int(os.pread(fd, 32, 0).decode().strip())
        except (OSError, ValueError):
            pid = None  # the holder has not written it yet
        os.close(fd)
        raise Busy(path, pid)
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's process
    return True


def remove_stale_creations(root: Path) -> list[Path]:
    """Delete the ``.NAME.creating-PID`` folders of stores whose creation was
    killed (see ``PairStore.create``): only when that PID is dead here *and*
    the folder's lock is free (a creator on another host still holds it)."""
    root = Path(root)
    pattern = re.compile(rf"\.{re.escape(root.name)}\.creating-(\d+)")
    try:
        entries = list(root.parent.iterdir())
    except OSError:
        return []
    removed = []
    for path in entries:
        m = pattern.fullmatch(path.name)
        if m is None or path.is_symlink() or not path.is_dir():
            continue
        pid = int(m.group(1))
        if pid == os.getpid() or _alive(pid):
            continue
        try:
            fd = os.open(path / LOCK, os.O_RDWR)
        except FileNotFoundError:
            fd = -1  # killed before it took its lock
        except OSError:
            continue
        try:
            if fd < 0 or _try_flock(fd):
                shutil.rmtree(path)
                removed.append(path)
        except OSError:
            pass
        finally:
            if fd >= 0:
                os.close(fd)
    return removed
