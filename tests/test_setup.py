"""The README's set-up works as it says on a machine with only Python: its first two commands are the ones the
scripts run, and `scripts/setup.sh` makes a virtual environment of its own, installs gisd into it and runs
`gisd` from it, also where the system's Python refuses pip installs outside a venv (PEP 668)."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SETUP_COMMAND = "bash scripts/setup.sh && .venv/bin/gisd train"
TEST_COMMAND = "bash scripts/test.sh"
SYSTEM_PYTHON = Path("/usr/bin/python3")
"""A distribution's Python, where there is one: Debian's and Ubuntu's refuse pip installs outside a venv."""


def readme_code_lines() -> list[str]:
    """The README's indented code lines, in order."""
    return [line.strip() for line in README.read_text().splitlines() if line.startswith("    ")]


def clean_env(**extra: str) -> dict[str, str]:
    """This process's environment without what would point the set-up at another Python or venv."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHON", "VENV", "VIRTUAL_ENV", "PYTHONPATH")}
    return {**env, **extra}


def test_the_readme_starts_with_the_setup_and_the_test_command():
    assert readme_code_lines()[:2] == [SETUP_COMMAND, TEST_COMMAND]
    assert TEST_COMMAND in (ROOT / ".ci" / "run").read_text()  # CI runs the README's test command
    test_sh = (ROOT / "scripts" / "test.sh").read_text()
    assert "bash scripts/setup.sh test,ray" in test_sh  # which sets up the same .venv, with the test extras
    assert all(f'"$python" -m {tool}' in test_sh for tool in ("ruff format --check", "ruff check", "pytest"))
    assert '"torch==2.13.0" -e "$spec"' in (ROOT / "scripts" / "setup.sh").read_text()
    assert ".venv/" in (ROOT / ".gitignore").read_text().splitlines()


def test_without_ensurepip_the_setup_names_the_package_to_install_and_exits_2(tmp_path):
    """Debian's Python without python3.X-venv: not root or no apt-get, so the script says what to run."""
    fake = tmp_path / "python3"
    fake.write_text(
        "#!/bin/sh\n"
        'case "$*" in\n'
        '  *"import ensurepip"*) exit 1 ;;\n'
        "  *version_info*) echo python3.12-venv ;;\n"
        '  *) echo "unexpected: $*" >&2; exit 3 ;;\n'
        "esac\n"
    )
    fake.chmod(0o755)
    bin_dir = tmp_path / "bin"  # a PATH with no apt-get on it
    bin_dir.mkdir()
    for tool in ("dirname", "id"):
        (bin_dir / tool).symlink_to(shutil.which(tool))
    done = subprocess.run(
        ["/bin/bash", str(ROOT / "scripts" / "setup.sh")],
        env=clean_env(PATH=str(bin_dir), PYTHON=str(fake), VENV=str(tmp_path / "venv")),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2, done.stdout + done.stderr
    assert "  sudo apt-get install python3.12-venv\n" in done.stderr
    assert not (tmp_path / "venv").exists()


def test_a_folder_that_is_not_a_venv_is_left_alone(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    done = subprocess.run(
        ["bash", str(ROOT / "scripts" / "setup.sh")],
        env=clean_env(VENV=str(tmp_path / "mine")),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2 and "is not a virtual environment" in done.stderr
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep"


def setup_python() -> str:
    """The system's own Python where it is a PEP 668 one that can make venvs (the case the set-up is for), else
    the `python3` a user would get."""
    if not SYSTEM_PYTHON.exists():
        return "python3"
    stdlib = subprocess.run(
        [str(SYSTEM_PYTHON), "-c", "import ensurepip, sysconfig; print(sysconfig.get_path('stdlib'))"],
        capture_output=True,
        text=True,
    ).stdout.strip()  # empty where it has no ensurepip
    return str(SYSTEM_PYTHON) if stdlib and (Path(stdlib) / "EXTERNALLY-MANAGED").is_file() else "python3"


@pytest.mark.slow
def test_the_readme_setup_makes_a_venv_installs_gisd_and_runs_it(tmp_path):
    checkout = tmp_path / "gisd"
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", ".venv")
    for name in ("src", "scripts"):
        shutil.copytree(ROOT / name, checkout / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, checkout / name)
    python = setup_python()
    if python == str(SYSTEM_PYTHON):  # the premise: this Python's pip refuses to install outside a venv
        refused = subprocess.run(
            [python, "-m", "pip", "install", "--no-index", "six"], capture_output=True, text=True, timeout=120
        )
        assert refused.returncode != 0 and "externally-managed-environment" in refused.stderr

    setup, train = SETUP_COMMAND.split(" && ")
    done = subprocess.run(
        setup, shell=True, cwd=checkout, env=clean_env(PYTHON=python), capture_output=True, text=True, timeout=1200
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]

    venv = checkout / ".venv"
    assert (venv / "pyvenv.cfg").is_file()
    found = subprocess.run(
        [str(venv / "bin" / "python"), "-c", "import gisd, sys; print(gisd.__file__); print(sys.prefix)"],
        capture_output=True,
        text=True,
        timeout=120,
        env=clean_env(),
    )
    assert found.returncode == 0, found.stderr
    module, prefix = found.stdout.split()
    assert Path(module).is_relative_to(checkout / "src") and Path(prefix) == venv  # editable, in its own venv
    helped = subprocess.run(
        f"{train} --help", shell=True, cwd=checkout, capture_output=True, text=True, timeout=120, env=clean_env()
    )
    assert helped.returncode == 0 and "--preset" in helped.stdout, helped.stderr
    assert subprocess.run([str(venv / "bin" / "gisd"), "--help"], capture_output=True, timeout=120).returncode == 0
