"""Test-wide settings: property tests draw the same examples on every CI run (set CI=1), so a result
there is reproducible; locally they keep exploring new examples."""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, database=None)
if os.environ.get("CI"):
    settings.load_profile("ci")


import pytest  # noqa: E402


@pytest.fixture
def cli(capsys):
    """cli(args) -> (exit code, stdout, stderr) of `gisd ARGS` run in this process."""
    from gisd.cli import main

    def run(args: list[str]) -> tuple[int, str, str]:
        capsys.readouterr()
        try:
            rc = main(args)
        except SystemExit as exc:
            rc = exc.code
        out, err = capsys.readouterr()
        return rc, out, err

    return run
