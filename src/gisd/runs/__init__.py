"""What every run folder needs, whichever loop writes it: for now, the exclusive lock on the folder."""

from gisd.runs.lock import RunLock, hold

__all__ = ["RunLock", "hold"]
