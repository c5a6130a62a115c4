"""Trackers: where a run's numbers go besides metrics.csv and TensorBoard (`gisd train --track wandb`).

    with tracking("wandb", run_folder, project="gisd"):
        trainer.run()         # every metrics row's scalars, at its env step, and each new skills.png

A `Tracker` is a backend behind three calls: `log_scalars(step, scalars)`, `log_media(step, name, path)` and
`finish`. The run is hooked in at one place, `gisd.runs.metrics.log_scalars`, which gives every metrics row
it writes to TensorBoard to `log_row` as well: the tracker opened for that run folder, if any, then logs the
row's scalars (the very ones TensorBoard gets) and, when one of the folder's figures (`FIGURES`) is new since
the last row, the figure as media. The run's config.json and provenance.json are the tracked run's config.

A resumed run continues the same tracked run: its id is kept in the run folder (`STATE_FILE`), with the last
env step logged. A resume redoes the epochs after its checkpoint; their rows, at env steps already logged,
are not logged again (on a CPU with a fixed seed they are the same numbers: `gisd.runs.loop`).
"""

from __future__ import annotations

import importlib
import json
from contextlib import contextmanager, suppress
from pathlib import Path

from gisd.errors import UserError
from gisd.runs.checkpoint import atomic_write_text

BACKENDS = ("wandb",)
"""What `--track` takes."""
STATE_FILE = "tracker.json"
"""In the run folder: the backend, the tracked run's id, project and entity, the last env step and figures logged."""
FIGURES = ("skills.png",)
"""The run folder's figures logged as media each time a run redraws them."""
DEFAULT_PROJECT = "gisd"


class Tracker:
    """A tracking backend: numbers and media at an env step, then `finish`."""

    def log_scalars(self, step: int, scalars: dict[str, float]) -> None:
        raise NotImplementedError

    def log_media(self, step: int, name: str, path: Path) -> None:
        """An image (.png) or a video (.mp4, .gif) file under `name`."""
        raise NotImplementedError

    def finish(self, failed: bool = False) -> None:
        raise NotImplementedError


class WandbTracker(Tracker):
    """Weights & Biases: one W&B run per run folder, its local files in RUN/wandb (WANDB_MODE=offline keeps
    them there for `wandb sync`)."""

    def __init__(self, out: Path, config: dict, project: str, entity: str | None, run_id: str | None, group=None):
        self.wandb = import_backend("wandb")
        try:
            self.run = self._init(out, config, project, entity, run_id, group)
        except self.wandb.errors.Error as exc:  # no API key, no network, a project one may not write to
            raise UserError(f"--track wandb: {' '.join(str(exc).split())} (WANDB_MODE=offline needs neither)") from None
        self.id = self.run.id

    def _init(self, out: Path, config: dict, project: str, entity: str | None, run_id: str | None, group):
        return self.wandb.init(
            project=project,
            entity=entity,
            id=run_id,
            resume="allow" if run_id else None,
            name=out.name,
            group=group,
            dir=str(out),
            config=config,
            reinit="create_new",  # the seeds of a seed batch are runs side by side in one process
        )

    def log_scalars(self, step: int, scalars: dict[str, float]) -> None:
        self.run.log(scalars, step=step)

    def log_media(self, step: int, name: str, path: Path) -> None:
        kind = self.wandb.Image if path.suffix == ".png" else self.wandb.Video
        self.run.log({name: kind(str(path))}, step=step)

    def finish(self, failed: bool = False) -> None:
        self.run.finish(exit_code=1 if failed else 0)


def import_backend(backend: str):
    """The backend's package; UserError naming the extra that installs it."""
    check_backend(backend)
    try:
        return importlib.import_module(backend)
    except ImportError:
        raise UserError(
            f"--track {backend} needs the {backend} package: pip install 'gisd[{backend}]' (the {backend} extra)"
        ) from None


def check_backend(backend: str) -> None:
    if backend not in BACKENDS:
        raise UserError(f"--track {backend!r}: unknown tracker; there are {', '.join(BACKENDS)}")


class FolderTracking:
    """A tracker bound to one run folder: the rows of `log_row` at env steps not yet logged, each new figure."""

    def __init__(self, backend: str, out: Path, project: str | None, entity: str | None, group: str | None):
        self.out = Path(out)
        state = self._read_state(backend)
        project = project or state.get("project") or DEFAULT_PROJECT
        entity = entity or state.get("entity")
        self.step, self.figures = int(state.get("step", -1)), dict(state.get("figures", {}))
        self.tracker = WandbTracker(self.out, run_config(self.out), project, entity, state.get("id"), group)
        self.state = {"backend": backend, "id": self.tracker.id, "project": project, "entity": entity}
        self._save()

    def _read_state(self, backend: str) -> dict:
        path = self.out / STATE_FILE
        if not path.exists():
            return {}
        try:
            state = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise UserError(f"cannot read {path}: {exc}") from None
        if state.get("backend") != backend:
            raise UserError(f"{path}: this run is tracked with {state.get('backend')}, not {backend}")
        return state

    def _save(self) -> None:
        text = json.dumps({**self.state, "step": self.step, "figures": self.figures}, indent=1) + "\n"
        atomic_write_text(self.out / STATE_FILE, text)

    def log_row(self, step: int, scalars: dict[str, float]) -> None:
        if step <= self.step:  # an epoch a resume redoes, logged before the stop
            return
        self.tracker.log_scalars(step, scalars)
        for name in FIGURES:
            path = self.out / name
            stamp = path.stat().st_mtime_ns if path.exists() else None
            if stamp is not None and stamp != self.figures.get(name):
                self.tracker.log_media(step, path.stem, path)
                self.figures[name] = stamp
        self.step = step
        self._save()

    def log_media(self, name: str, path: Path) -> None:
        """A file made after the run (`gisd eval --render`'s video), at the last env step the run logged."""
        self.tracker.log_media(max(self.step, 0), name, Path(path))


_ACTIVE: dict[Path, FolderTracking] = {}
"""The trackers open in this process, by resolved run folder."""


def run_config(out: Path) -> dict:
    """The tracked run's config: the run folder's config.json and provenance.json."""
    config = {}
    for name in ("config", "provenance"):
        path = out / f"{name}.json"
        if path.exists():
            config[name] = json.loads(path.read_text())
    return config


@contextmanager
def tracking(backend: str | None, out, project: str | None = None, entity: str | None = None, group=None):
    """Track the run in folder `out` with `backend` (None: nothing) while the block runs; finished on the way
    out, marked failed when the block raises."""
    if backend is None:
        yield None
        return
    run = FolderTracking(backend, Path(out), project, entity, group)
    key = Path(out).resolve()
    _ACTIVE[key] = run
    try:
        yield run
    except BaseException:
        with suppress(Exception):  # the run's own error is the one to report
            run.tracker.finish(failed=True)
        raise
    else:
        run.tracker.finish()
    finally:
        _ACTIVE.pop(key, None)


def log_row(out: Path, step: int, scalars: dict[str, float]) -> None:
    """The hook (`gisd.runs.metrics.log_scalars`): a row's scalars to the tracker of its run folder, if one is open."""
    if _ACTIVE:
        run = _ACTIVE.get(Path(out).resolve())
        if run is not None:
            run.log_row(step, scalars)
