"""Where an epoch's time goes: one Ant epoch as `gisd train` runs it, phase by phase, and the update step op by op.

    python benchmarks/bench_epoch_profile.py [--presets ant-metra ant-cpu-metra ant-cpu-gisd-paper] [--epochs 3]

For each preset (one torch thread, the preset's own settings otherwise) the script trains one epoch to fill
the buffer, then `--epochs` epochs with updates, one evaluation and one checkpoint, timing each part of the
loop (`gisd.runs.loop`): collection (the simulator's steps, the policy's inference, the rest), the updates
(sampling the replay buffer, the gradient steps), the evaluation, the checkpoint and the logging. Evaluation and
checkpoint are written as the preset pays them, amortised over its `eval_every` and `checkpoint_every`
epochs. Then torch's profiler splits `--profile-steps` gradient steps into matrix products (mm, addmm, bmm,
baddbmm: the work a step cannot avoid), the fused Adam kernel, and the other ops, the largest named.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import defaultdict
from contextlib import contextmanager

import torch
from torch.profiler import ProfilerActivity, profile

from gisd.training import rollouts
from gisd.training.config import preset
from gisd.training.trainer import Trainer

MATMUL_OPS = {"aten::mm", "aten::addmm", "aten::bmm", "aten::baddbmm"}


class Clock:
    """Seconds per (phase, part), where a part's time is counted inside the phase it was called from."""

    def __init__(self):
        self.seconds: dict[tuple[str, str], float] = defaultdict(float)
        self.calls: dict[tuple[str, str], int] = defaultdict(int)
        self.phase = "-"

    def wrap(self, owner, name: str, label: str, phase: bool = False) -> None:
        inner = getattr(owner, name)

        def timed(*args, **kwargs):
            outer = self.phase
            if phase:
                self.phase = label
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                key = (self.phase if not phase else label, "" if phase else label)
                self.seconds[key] += time.perf_counter() - t0
                self.calls[key] += 1
                self.phase = outer

        setattr(owner, name, timed)


@contextmanager
def trainer_for(name: str, epochs: int):
    base = preset(name)
    steps_per_epoch = base.num_envs * 200
    cfg = base.override(
        steps=(epochs + 1) * steps_per_epoch,
        learning_starts=steps_per_epoch,
        eval_every=epochs + 1,  # one evaluation and one checkpoint, at the last epoch
        checkpoint_every=epochs + 1,
        eval_at_start=False,
        threads=1,
        progress=False,
    )
    with tempfile.TemporaryDirectory() as tmp, Trainer(cfg, f"{tmp}/run") as t:
        yield t, base


def profile_epochs(name: str, epochs: int) -> tuple[dict, dict, dict]:
    clock = Clock()
    with trainer_for(name, epochs) as (t, base):
        t.collect(t.active())  # the first epoch: the buffer reaches learning_starts, no updates
        t.count_epoch(t.active())
        for phase in ("collect", "update", "evaluate", "log_rows", "checkpoint_if_due"):
            clock.wrap(t, phase, phase, phase=True)
        clock.wrap(t.env, "step", "simulator steps")
        clock.wrap(t.learner, "act", "policy inference")
        clock.wrap(t.learner, "update", "gradient steps")
        for r in t.records:
            clock.wrap(r.buffer, "sample", "replay sampling")
        plot_skills = rollouts.plot_skills
        clock.wrap(rollouts, "plot_skills", "skill plot")
        make_vector = rollouts.make_vector

        def evaluation_env(*args, **kwargs):  # the evaluation's own environments, made at its first call
            env = make_vector(*args, **kwargs)
            clock.wrap(env, "step", "simulator steps")
            return env

        rollouts.make_vector = evaluation_env
        t0 = time.perf_counter()
        try:
            t.run()
        finally:
            rollouts.make_vector, rollouts.plot_skills = make_vector, plot_skills
        wall = time.perf_counter() - t0
    return dict(clock.seconds), {"wall": wall, "epochs": epochs}, {"eval_every": base.eval_every,
                                                                  "checkpoint_every": base.checkpoint_every}  # fmt: skip


def profile_update(name: str, steps: int) -> dict[str, float]:
    """Milliseconds per gradient step by op group (self time): matmul, fused Adam, and the largest others."""
    with trainer_for(name, 1) as (t, _):
        t.collect(t.active())
        r = t.records[0]
        batches = [[r.buffer.sample(t.cfg.batch_size, r.rng)] for _ in range(steps + 1)]
        t.learner.update(batches[0])  # warm-up: allocations, the equivariant layers' assembled weights
        with profile(activities=[ProfilerActivity.CPU]) as prof:
            for b in batches[1:]:
                t.learner.update(b)
    groups: dict[str, float] = defaultdict(float)
    for e in prof.key_averages():
        us = e.self_cpu_time_total
        key = "matmul" if e.key in MATMUL_OPS else "fused Adam" if "fused_adam" in e.key else e.key
        groups[key] += us / 1e3 / steps
    return dict(groups)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--presets", nargs="+", default=["ant-metra", "ant-cpu-metra", "ant-cpu-gisd-paper"])
    p.add_argument("--epochs", type=int, default=3)
    p.add_argument("--profile-steps", type=int, default=10)
    args = p.parse_args()
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, {torch.backends.cpu.get_cpu_capability()}, 1 thread, "
          f"{time.strftime('%Y-%m-%d')}")  # fmt: skip
    for name in args.presets:
        seconds, run, every = profile_epochs(name, args.epochs)
        E = run["epochs"]
        per_epoch = {  # ms per epoch as the preset pays it
            "collection: simulator steps": seconds[("collect", "simulator steps")] / E,
            "collection: policy inference": seconds[("collect", "policy inference")] / E,
            "collection: the rest": (
                seconds[("collect", "")]
                - seconds[("collect", "simulator steps")]
                - seconds[("collect", "policy inference")]
            )
            / E,  # fmt: skip
            "updates: replay sampling": seconds[("update", "replay sampling")] / E,
            "updates: gradient steps": seconds[("update", "gradient steps")] / E,
            "updates: the rest": (
                seconds[("update", "")] - seconds[("update", "replay sampling")] - seconds[("update", "gradient steps")]
            )
            / E,  # fmt: skip
            **{
                f"evaluation (one per {every['eval_every']} epochs): {part}": s / every["eval_every"]
                for part, s in (
                    ("simulator steps", seconds[("evaluate", "simulator steps")]),
                    ("policy inference", seconds[("evaluate", "policy inference")]),
                    ("skill plot", seconds[("evaluate", "skill plot")]),
                    (
                        "the rest",
                        seconds[("evaluate", "")]
                        - sum(seconds[("evaluate", k)] for k in ("simulator steps", "policy inference", "skill plot")),
                    ),
                )
            },  # fmt: skip
            f"checkpoint (one per {every['checkpoint_every']} epochs)": seconds[("checkpoint_if_due", "")]
            / every["checkpoint_every"],
            "logging": seconds[("log_rows", "")] / E,
        }
        measured = sum(seconds[(ph, "")] for ph in ("collect", "update", "evaluate", "log_rows", "checkpoint_if_due"))
        per_epoch["the loop's own work"] = (run["wall"] - measured) / E
        total = sum(per_epoch.values())
        print(f"\n{name}: {E} epochs with updates; an epoch as the preset pays it: {total * 1e3:.0f} ms")
        print("| part | ms per epoch | share |")
        print("| --- | --- | --- |")
        for part, s in per_epoch.items():
            print(f"| {part} | {s * 1e3:.1f} | {s / total:.1%} |")
        ops = profile_update(name, args.profile_steps)
        step = sum(ops.values())
        print(f"\none gradient step of {name}, by op (self time, torch's profiler): {step:.1f} ms")
        print("| op | ms per step | share |")
        print("| --- | --- | --- |")
        named = ["matmul", "fused Adam"] + sorted((k for k in ops if k not in ("matmul", "fused Adam")), key=ops.get,
                                                  reverse=True)[:8]  # fmt: skip
        for k in named:
            print(f"| {k} | {ops.get(k, 0.0):.2f} | {ops.get(k, 0.0) / step:.1%} |")
        rest = step - sum(ops.get(k, 0.0) for k in named)
        print(f"| all other ops | {rest:.2f} | {rest / step:.1%} |", flush=True)


if __name__ == "__main__":
    main()
