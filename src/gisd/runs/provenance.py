"""What made a run: provenance.json in every run folder (skill training and downstream).

    {"git_commit": "4dc54a4…", "git_dirty": false, "python": "3.11.9", "torch": "2.13.0+cpu",
     "mujoco": "3.3.0", "numpy": "2.2.6", "gymnasium": "1.2.0", "platform": "Linux-6.1.0-x86_64-with-glibc2.36",
     "cpu": "AMD EPYC", "cpu_capability": "AVX2", "recorded_at": "2025-01-01T12:00:00+00:00",
     "torch_threads": 1, "config_threads": 1,
     "resumes": [{…the same fields…, "resumed_at": 16000}]}

The top level is written once, when the folder is created; every `--resume` appends an entry to
`resumes` with the env step it continued from, so a run continued on another machine, another torch or
another thread count says so. The commit is that of the checkout the installed `gisd` package was
imported from, and `git_dirty` whether that checkout had uncommitted changes (untracked files included);
both are "unknown" when the package does not sit in a git checkout or git cannot answer. Recording never
stops a run for want of git or a version; only a folder it cannot write is an error.

`cpu` is the processor's model name and `cpu_capability` the vector instruction set torch's CPU kernels
were chosen for (`torch.backends.cpu.get_cpu_capability()`: DEFAULT, AVX2, AVX512, ...). Two machines with
the same code and versions but another capability sum floats in another order, so their runs agree only
to rounding, and then drift apart.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

import torch

from gisd.errors import UserError
from gisd.runs.checkpoint import atomic_write_text

FILE = "provenance.json"
UNKNOWN = "unknown"
GIT_TIMEOUT_S = 5.0
PACKAGES = ("torch", "mujoco", "numpy", "gymnasium")


def _source_folder() -> Path:
    """The installed package's folder (gisd/, two levels above this module)."""
    return Path(__file__).resolve().parents[1]


def _git(*args: str) -> str | None:
    """git's stdout in the package's source folder, or None when git is missing, slow or fails."""
    try:
        done = subprocess.run(
            ["git", *args], cwd=_source_folder(), capture_output=True, text=True, timeout=GIT_TIMEOUT_S, check=False
        )
    except (OSError, subprocess.SubprocessError, ValueError):
        return None
    return done.stdout if done.returncode == 0 else None


def git_state() -> tuple[str, bool | str]:
    """(commit, dirty) of the checkout holding the package's source; "unknown" for what git cannot say.
    A package installed into a folder that some other repository happens to contain (a virtual
    environment inside a project) is not tracked there, so its commit is "unknown", not that project's."""
    if _git("ls-files", "--error-unmatch", "__init__.py") is None:
        return UNKNOWN, UNKNOWN
    commit = (_git("rev-parse", "HEAD") or "").strip() or UNKNOWN
    # no optional locks: a status refreshing the index would hold index.lock against a commit made meanwhile
    status = _git("--no-optional-locks", "status", "--porcelain")
    return commit, (UNKNOWN if status is None else bool(status.strip()))


def _version(name: str) -> str:
    """The imported module's own version when it is loaded (what the run actually uses), else the
    installed distribution's; "unknown" when neither can be found."""
    module = sys.modules.get(name)
    version = getattr(module, "__version__", None)
    if isinstance(version, str):
        return version
    try:
        return metadata.version(name)
    except (metadata.PackageNotFoundError, ValueError):
        return UNKNOWN


def cpu_model() -> str:
    """The processor's model name (Linux's /proc/cpuinfo, else the platform module's), "unknown" when neither says."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and value.strip():
                return value.strip()
    except (OSError, UnicodeDecodeError):
        pass
    return platform.processor() or UNKNOWN


def cpu_capability() -> str:
    """The instruction set torch picked its CPU kernels for, "unknown" where this torch cannot say."""
    try:
        return str(torch.backends.cpu.get_cpu_capability())
    except (AttributeError, RuntimeError):
        return UNKNOWN


def describe() -> dict:
    """The source, the software and the thread count this process trains with."""
    commit, dirty = git_state()
    return {
        "git_commit": commit,
        "git_dirty": dirty,
        "python": platform.python_version(),
        **{name: _version(name) for name in PACKAGES},
        "platform": platform.platform(),
        "cpu": cpu_model(),
        "cpu_capability": cpu_capability(),
        "recorded_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "torch_threads": torch.get_num_threads(),
    }


def read(folder) -> dict | None:
    """The folder's provenance.json, or None when it has none or it cannot be read as one."""
    try:
        data = json.loads((Path(folder) / FILE).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) else None


def record(folder, resumed_at: int | None = None, *, threads: int | None = None, extra: dict | None = None) -> dict:
    """Write what made the run into `folder`/provenance.json (atomically) and return the file's contents.

    :param resumed_at: None when the folder has just been created (the file is started afresh); else the
        env step a `--resume` continued from, appended to `resumes`.
    :param threads: the run config's thread setting (`threads`, or a downstream run's `torch_threads`),
        recorded beside torch's actual count because 0 means "torch's default", which varies by machine.
    :param extra: what else the run decided from the machine (a training run: the update precision and why).
    """
    path = Path(folder) / FILE
    entry = {**describe(), "config_threads": threads, **(extra or {})}
    if resumed_at is None:
        data = {**entry, "resumes": []}
    else:
        # a run created before provenance was recorded: what made its start is not known
        data = read(folder) or {**dict.fromkeys(entry, UNKNOWN), "resumes": []}
        if not isinstance(data.get("resumes"), list):
            data["resumes"] = []
        data["resumes"].append({**entry, "resumed_at": int(resumed_at)})
    try:
        atomic_write_text(path, json.dumps(data, indent=2) + "\n")
    except OSError as exc:
        raise UserError(f"cannot write {path}: {exc.strerror or exc}") from None
    return data
