"""What others install and cite: the version kept in one place, the licence the package declares, a citation of
the software and both papers, and scripts that say how to set up rather than stop in a traceback. The wheel
itself is built, installed outside the checkout and run by scripts/check-package.sh, in the test command."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest

import gisd

tomllib = pytest.importorskip("tomllib")  # Python 3.11's; the package itself runs on 3.10

ROOT = Path(__file__).resolve().parents[1]


def pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_the_version_is_kept_in_gisd_init_only():
    project = pyproject()["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert pyproject()["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "gisd.__version__"}
    assert not re.search(r"^version:", (ROOT / "CITATION.cff").read_text(), re.M)
    releases = re.findall(r"^## (\d+\.\d+\.\d+)", (ROOT / "CHANGELOG.md").read_text(), re.M)
    assert releases[0] == gisd.__version__  # the newest release in the changelog is the package's version


def test_the_license_file_is_the_declared_licence():
    project = pyproject()["project"]
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License\n")


def test_the_citation_cites_the_software_and_the_gisd_and_metra_papers():
    cff = (ROOT / "CITATION.cff").read_text()
    assert "type: software" in cff and "cff-version: 1.2.0" in cff
    assert "arXiv:2601.14000" in cff and "Group-Invariant Unsupervised Skill Discovery" in cff
    assert "METRA: Scalable Unsupervised RL with Metric-Aware Abstraction" in cff
    assert all(name in cff for name in ("Seohong", "Rybkin", "Levine", "Junwoo", "Jongeun"))


def test_the_package_data_is_declared_for_the_wheel():
    data = pyproject()["tool"]["setuptools"]["package-data"]
    shipped = {p.relative_to(ROOT / "src" / "gisd" / "envs").as_posix() for p in (ROOT / "src/gisd/envs").rglob("*")}
    assert any(Path(f).match(pattern) for pattern in data["gisd.envs"] for f in shipped if f.endswith(".npz"))


def test_a_script_without_the_venv_says_how_to_set_up_and_exits_2(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH")}
    done = subprocess.run(
        ["bash", str(ROOT / "scripts" / "reproduce.sh")],
        env={**env, "VENV": str(tmp_path / "none")},
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [
        f"reproduce.sh: no virtual environment at {tmp_path / 'none'}; set it up first: bash scripts/setup.sh"
    ]
