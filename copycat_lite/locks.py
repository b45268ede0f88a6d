"""One process at a time on a training run or a demonstration set: an OS file lock beside it.

:func:`hold` takes a :class:`filelock.FileLock` (``flock`` on Unix) without waiting. The kernel
releases it when the holding process ends, however it ends (Ctrl-C, SIGKILL, a crash), so a killed
sweep or collection never leaves a lock for anyone to clear by hand, and no pid has to be checked.

While it holds the lock, the holder writes who it is (pid, host, since when) into the lock file,
so that a process that finds the lock held can say who holds it (:class:`LockHeld`). The file stays
in place after release (filelock keeps one inode for everyone who opens it); its contents then name
the last holder and mean nothing: only the kernel's lock says whether the file is held.
"""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

from filelock import FileLock, Timeout

from .records import now_iso


class LockHeld(Exception):
    """The lock is held by another process; ``holder`` is what that process wrote about itself."""

    def __init__(self, path: Path, holder: dict):
        self.path, self.holder = Path(path), holder
        super().__init__(f"{path} is held by {describe_holder(holder)}")


def describe_holder(holder: dict) -> str:
    """``process 123 on host, since 2026-12-18T03:00:00`` (what is known of it)."""
    where = f" on {holder['host']}" if holder.get("host") else ""
    since = f", since {holder['since']}" if holder.get("since") else ""
    return f"process {holder.get('pid', '?')}{where}{since}"


def _write_holder(fd: int) -> None:
    me = json.dumps({"pid": os.getpid(), "host": platform.node(), "since": now_iso()}).encode()
    os.ftruncate(fd, 0)
    os.pwrite(fd, me, 0)


def read_holder(path: Path) -> dict:
    """What the lock file says of its (last) holder; ``{}`` when it says nothing readable."""
    try:
        holder = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return {}
    return holder if isinstance(holder, dict) else {}


def hold(path: Path) -> FileLock:
    """Take the lock at ``path`` now, or raise :class:`LockHeld` naming its holder. Release with ``.release()``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(path, on_acquired=_write_holder)
    try:
        lock.acquire(blocking=False)
    except Timeout:
        raise LockHeld(path, read_holder(path)) from None
    return lock


__all__ = ["LockHeld", "describe_holder", "hold", "read_holder"]
