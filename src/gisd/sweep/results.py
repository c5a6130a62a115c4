"""What a sweep knows of a run from its folder: whether it is new, unfinished or finished (`run_state`), the
marker a finished run leaves (`done.json`), and a run's outcome (`RunResult`) as one line."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path

from gisd.errors import UserError
from gisd.sweep.plan import RunSpec

DONE = "done.json"
"""Written atomically in a run folder when the run has reached its `steps`."""
LOG = "train.log"
"""A run's own stdout and stderr (warnings, the traceback of a failure), appended at every attempt."""

Report = Callable[[str], None]
"""Where a sweep sends its progress, one line at a time (`print` by default)."""


@dataclass
class RunResult:
    name: str
    status: str
    """`done` (trained to the end now), `finished` (finished before: untouched), `failed`, or `stopped`
    (by a signal, or never started; it resumes when the sweep runs again)."""
    error: str = ""
    env_steps: int = 0
    coverage: float | None = None
    seconds: float = 0.0


def run_state(spec: RunSpec) -> str:
    """`new`, `unfinished` or `finished`; UserError for a folder that must not be trained into."""
    from gisd.training.config import Config
    from gisd.training.trainer import RESUMABLE_CHANGES

    folder = Path(spec.folder)
    if not (folder / "config.json").exists():
        return "new"
    saved = Config.load(folder / "config.json").to_dict()
    diff = sorted(k for k, v in spec.config.items() if k not in RESUMABLE_CHANGES and saved.get(k) != v)
    if diff:
        shown = ", ".join(f"{k}: {saved.get(k)!r} there, {spec.config[k]!r} here" for k in diff[:4])
        raise UserError(f"{folder} holds a run made with another config ({shown}); choose another --out")
    steps = spec.config["steps"]
    if _marked_steps(folder) >= steps or _checkpointed_steps(folder) >= steps:
        return "finished"
    logged = _metrics_rows(folder)
    if logged and not _checkpoint_epochs(folder) and int(logged[-1]["epoch"]) >= spec.config["checkpoint_every"]:
        raise UserError(
            f"{folder}: metrics.csv logs {len(logged)} epochs but no checkpoint is left to resume from, "
            "and starting again would drop them; move the folder away to train it anew"
        )
    return "unfinished"


def _marked_steps(folder: Path) -> int:
    try:
        return int(json.loads((folder / DONE).read_text())["env_steps"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


def _checkpoint_epochs(folder: Path) -> list[int]:
    epochs = []
    for p in folder.glob("ckpt_*.pt"):
        with suppress(ValueError):
            epochs.append(int(p.stem.split("_", 1)[1]))
    return sorted(epochs)


def _checkpointed_steps(folder: Path) -> int:
    """env_steps at the newest checkpoint, from its metrics row (rows are written before the checkpoint)."""
    epochs = _checkpoint_epochs(folder)
    if not epochs:
        return 0
    return next((int(r["env_steps"]) for r in _metrics_rows(folder) if int(r["epoch"]) == epochs[-1]), 0)


def _metrics_rows(folder: Path) -> list[dict]:
    from gisd.runs.metrics import MetricsLog

    path = folder / "metrics.csv"
    return MetricsLog(path).read() if path.exists() else []


def _final_coverage(folder: Path) -> float | None:
    values = [r["coverage"] for r in _metrics_rows(folder) if r.get("coverage") not in (None, "")]
    return float(values[-1]) if values else None


def summary(spec: RunSpec, status: str, t0: float) -> RunResult:
    """The result of a run that reached its end (`done` now or `finished` before), from its folder."""
    folder = Path(spec.folder)
    try:
        marker = json.loads((folder / DONE).read_text())
    except (OSError, ValueError):
        marker = {"env_steps": _checkpointed_steps(folder), "coverage": _final_coverage(folder)}
    return RunResult(
        spec.name,
        status,
        env_steps=int(marker.get("env_steps", 0)),
        coverage=marker.get("coverage"),
        seconds=time.monotonic() - t0,
    )


def mark_done(folder: Path, run) -> None:
    """Write `done.json` for a run (a seed's `gisd.runs.loop.SeedRecord`) taken to its `steps`."""
    from gisd.runs.checkpoint import atomic_write_text

    marker = {
        "env_steps": run.env_steps,
        "epoch": run.epoch,
        "steps": run.cfg.steps,
        "coverage": _final_coverage(folder),
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    atomic_write_text(folder / DONE, json.dumps(marker, indent=2) + "\n")
    print(f"finished {folder.name}: {run.env_steps:,} env steps, coverage {marker['coverage']}", flush=True)


def finished_folders(specs: list[RunSpec], results: list[RunResult]) -> list[Path]:
    """The folders of the runs that reached their end, in the order of `specs`."""
    ok = {r.name for r in results if r.status in ("done", "finished")}
    return [Path(s.folder) for s in specs if s.name in ok]


def one_line(exc: BaseException) -> str:
    """An error as the sweep reports it: the message's first line, after the exception's type unless it is a
    UserError."""
    cause = getattr(exc, "cause", None)  # a Ray task error wraps the worker's exception
    if isinstance(cause, BaseException) and cause is not exc:
        exc = cause
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    text = lines[0] if lines else ""
    return text if isinstance(exc, UserError) else f"{type(exc).__name__}: {text}".rstrip(": ")


def result_line(r: RunResult) -> str:
    """A run's outcome as the sweep prints it."""
    if r.status in ("done", "finished"):
        cov = f", coverage {r.coverage:g} cells" if r.coverage is not None else ""
        when = f" in {r.seconds:.0f} s" if r.status == "done" else " before"
        return f"  {r.status:<8} {r.name}: {r.env_steps:,} env steps{cov}{when}"
    return f"  {r.status:<8} {r.name}: {r.error}"
