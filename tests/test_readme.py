"""The README's worked example of a user's own environment runs, and the checker accepts it."""

import re
from pathlib import Path

import gymnasium as gym

from gisd.envs.checker import check_symmetry

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_example_environment_passes_the_symmetry_checker():
    block = re.search(r"```python\n(.*?)```", README.read_text(), re.S).group(1)
    namespace: dict = {}
    if "me/Puck-v0" in gym.registry:
        del gym.registry["me/Puck-v0"]
    exec(compile(block, "README.md", "exec"), namespace)
    env = gym.make("me/Puck-v0")
    report = check_symmetry(env, samples=16, reset_samples=200)
    assert report.ok, report.format()
