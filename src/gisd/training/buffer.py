"""A preallocated replay buffer of whole skill episodes.

Skill-discovery episodes have a fixed length and never terminate, so the buffer stores episodes in
slots: observations (E, T+1, …), actions (E, T, A) and the episode's skill (E, D). The next observation
of step t is observation t+1 of the same slot, so nothing is stored twice. Pixel frame stacks keep only
their newest frame per step and are rebuilt at sampling time (the first frame repeated before the
episode's start, as the environment does at reset), which divides the memory of a pixel buffer by the
stack depth. All memory is taken at construction: a capacity that does not fit is refused up front.
The filled part is saved in checkpoints without a copy, so saving does not double the buffer's memory.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from gisd.errors import UserError


def available_memory_bytes() -> int | None:
    """Memory this process can still take: the machine's available memory, or less under a cgroup limit."""
    found = []
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    found.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    if not found:
        try:
            found.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            pass
    try:  # a container's limit (cgroup v2), which /proc/meminfo does not show; its idle page cache is reclaimable
        cgroup = Path("/sys/fs/cgroup")
        limit = (cgroup / "memory.max").read_text().strip()
        if limit != "max":
            stat = dict(line.split() for line in (cgroup / "memory.stat").read_text().splitlines())
            used = int((cgroup / "memory.current").read_text()) - int(stat.get("inactive_file", 0))
            found.append(int(limit) - used)
    except (OSError, ValueError):
        pass
    return min(found) if found else None


def check_memory(need: int, what: str, memory_limit: int | None = None) -> None:
    """UserError naming `what` when `need` bytes exceed 80 % of the memory available (or of `memory_limit`)."""
    limit = available_memory_bytes() if memory_limit is None else memory_limit
    if limit is not None and need > 0.8 * limit:
        raise UserError(
            f"{what} needs {need / 2**30:.1f} GiB but only {limit / 2**30:.1f} GiB of memory is available; "
            f"lower buffer_size"
        )


class EpisodeReplayBuffer:
    """:param capacity: transitions to hold (rounded down to whole episodes).
    :param episode_length: T, steps per episode.
    :param obs_shape, obs_dtype: one observation (a frame stack for pixels: (k·C, H, W), uint8).
    :param frame_stack: k > 1 stores only the newest C channels of each stacked observation.
    :param terminal_last_step: mark each episode's last step terminal (`done` = 1 at t = T − 1, METRA's
        paths); otherwise every step bootstraps.
    """

    def __init__(
        self,
        capacity: int,
        episode_length: int,
        obs_shape: tuple[int, ...],
        action_dim: int,
        skill_dim: int,
        obs_dtype=np.float32,
        frame_stack: int = 1,
        memory_limit: int | None = None,
        terminal_last_step: bool = False,
    ):
        self.T = episode_length
        self.terminal_last_step = terminal_last_step
        self.episodes = capacity // episode_length
        if self.episodes < 1:
            raise UserError(f"buffer capacity {capacity} holds no whole episode of {episode_length} steps")
        self.k = frame_stack
        self.obs_shape = tuple(obs_shape)
        if frame_stack > 1:
            if obs_shape[0] % frame_stack:
                raise UserError(f"a frame stack of {frame_stack} needs channels divisible by it, got shape {obs_shape}")
            stored = (obs_shape[0] // frame_stack, *obs_shape[1:])
        else:
            stored = self.obs_shape
        self.obs_dtype = np.dtype(obs_dtype)
        need = (
            self.episodes * (self.T + 1) * int(np.prod(stored)) * self.obs_dtype.itemsize
            + self.episodes * self.T * action_dim * 4
            + self.episodes * skill_dim * 4
        )
        self.nbytes = need
        check_memory(need, f"a replay buffer of {capacity:,} transitions", memory_limit)
        self.obs = np.zeros((self.episodes, self.T + 1, *stored), dtype=self.obs_dtype)
        self.actions = np.zeros((self.episodes, self.T, action_dim), dtype=np.float32)
        self.skills = np.zeros((self.episodes, skill_dim), dtype=np.float32)
        self.next_slot = 0
        self.filled = 0

    def __len__(self) -> int:
        return self.filled * self.T

    def add_episodes(self, obs: np.ndarray, actions: np.ndarray, skills: np.ndarray) -> None:
        """obs (N, T+1, *obs_shape), actions (N, T, A), skills (N, D): N whole episodes."""
        n = obs.shape[0]
        if obs.shape[1] != self.T + 1 or actions.shape[1] != self.T:
            raise ValueError(
                f"episodes must have {self.T + 1} observations and {self.T} actions, got {obs.shape[1]} and {actions.shape[1]}"
            )
        if self.k > 1:
            obs = obs[:, :, -self.obs.shape[2] :]
        slots = (self.next_slot + np.arange(n)) % self.episodes
        self.obs[slots] = obs
        self.actions[slots] = actions
        self.skills[slots] = skills
        self.next_slot = int((self.next_slot + n) % self.episodes)
        self.filled = min(self.episodes, self.filled + n)

    def _stacked(self, e: np.ndarray, t: np.ndarray) -> np.ndarray:
        if self.k == 1:
            return self.obs[e, t]
        frames = [self.obs[e, np.maximum(t - lag, 0)] for lag in range(self.k - 1, -1, -1)]
        return np.concatenate(frames, axis=1)

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        if self.filled == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        e = rng.integers(0, self.filled, size=batch_size)
        t = rng.integers(0, self.T, size=batch_size)
        return {
            "obs": self._stacked(e, t),
            "next_obs": self._stacked(e, t + 1),
            "action": self.actions[e, t],
            "skill": self.skills[e],
            "done": (t == self.T - 1).astype(np.float32)
            if self.terminal_last_step
            else np.zeros(batch_size, np.float32),
        }

    def state_dict(self) -> dict:
        """The filled slots as tensors viewing the buffer's own memory (a leading slice is contiguous, and
        torch saves only the viewed bytes)."""
        import torch

        n = self.filled
        return {
            "obs": torch.from_numpy(self.obs[:n]),
            "actions": torch.from_numpy(self.actions[:n]),
            "skills": torch.from_numpy(self.skills[:n]),
            "next_slot": self.next_slot,
            "filled": self.filled,
        }

    def load_state_dict(self, state: dict) -> None:
        n, next_slot = int(state["filled"]), int(state["next_slot"])
        if n > self.episodes:
            raise UserError(
                f"the saved replay buffer holds {n} episodes, more than this run's capacity {self.episodes}"
            )
        if not 0 <= next_slot < self.episodes:
            raise UserError(
                f"the saved replay buffer's next slot {next_slot} is outside this run's {self.episodes} slots"
            )
        for name, ours in (("obs", self.obs), ("actions", self.actions), ("skills", self.skills)):
            if tuple(state[name].shape) != (n, *ours.shape[1:]):
                raise UserError(
                    f"the saved replay buffer's {name} have shape {tuple(state[name].shape)}, "
                    f"this run's hold {(n, *ours.shape[1:])}"
                )
        self.obs[:n] = state["obs"].numpy()
        self.actions[:n] = state["actions"].numpy()
        self.skills[:n] = state["skills"].numpy()
        self.filled, self.next_slot = n, next_slot
