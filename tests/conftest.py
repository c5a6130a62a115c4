"""Test-wide settings: property tests draw the same examples on every CI run (set CI=1), so a result
there is reproducible; locally they keep exploring new examples."""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, database=None)
if os.environ.get("CI"):
    settings.load_profile("ci")
