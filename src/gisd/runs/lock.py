"""An exclusive lock on a run folder, held by every command that writes into it.

Two processes writing one run folder (two `gisd train` on one --out, two `--resume`s of it, a cluster
that restarts a job while the old one still lives) would each append every epoch's metrics row. The lock
is an advisory `flock` on `<folder>/.lock`: the kernel drops it when its holder exits, however it exits
(a SIGKILLed holder leaves no stale lock). The holder writes its pid and command line into the file, so
a refused process can name it.

Within one process the lock is re-entrant: a sweep worker holds it around the run, and the trainer it
starts takes it again without blocking itself.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from gisd.errors import UserError

LOCK = ".lock"

_held: dict[str, list] = {}  # resolved folder -> [open file, hold count]


class RunLock:
    """A hold on `folder`'s lock: `release()` (or leaving the `with` block) gives it up."""

    def __init__(self, folder: Path, created: bool = False):
        self.folder = Path(folder)
        self.created = created
        """Whether taking the lock created the folder."""
        self._key = str(self.folder.resolve())
        self._released = False

    def release(self, abandon: bool = False) -> None:
        """Give the lock up; `abandon` (a command refused before writing anything) also removes a folder that
        taking the lock created and that holds nothing else, so a refusal leaves no trace."""
        if self._released:
            return
        self._released = True
        entry = _held.get(self._key)
        if entry is None:
            return
        entry[1] -= 1
        if entry[1] == 0:
            del _held[self._key]
            entry[0].close()  # closing the descriptor drops the flock
            if abandon and self.created and [p.name for p in self.folder.iterdir()] == [LOCK]:
                (self.folder / LOCK).unlink(missing_ok=True)
                self.folder.rmdir()

    def __enter__(self) -> "RunLock":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def hold(folder: Path, what: str = "run") -> RunLock:
    """Take `folder`'s lock (creating the folder), or raise UserError naming the process that holds it."""
    import fcntl

    folder = Path(folder)
    created = not folder.exists()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot write to {folder}: {exc.strerror or exc}") from None
    key = str(folder.resolve())
    if key in _held:
        _held[key][1] += 1
        return RunLock(folder, created)
    try:
        f = open(folder / LOCK, "a+")
    except OSError as exc:
        raise UserError(f"cannot write to {folder}: {exc.strerror or exc}") from None
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.seek(0)
        holder = f.read().strip() or "another process"
        f.close()
        if created:
            (folder / LOCK).unlink(missing_ok=True)
            folder.rmdir()
        raise UserError(
            f"{folder} is in use by {holder}; wait for it to end (or stop it) before writing to this {what} folder"
        ) from None
    f.seek(0)
    f.truncate()
    f.write(
        f"process {os.getpid()} ({' '.join(os.path.basename(a) if i == 0 else a for i, a in enumerate(sys.argv))[:200]})\n"
    )
    f.flush()
    _held[key] = [f, 1]
    return RunLock(folder, created)
