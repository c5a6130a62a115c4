"""One short check of an accelerator machine: CUDA correctness, update speed, and pixel rendering.

    MUJOCO_GL=egl python benchmarks/device_check.py --device cuda [--out device_check.txt]

1. Symmetry on the device: GISD agents (Equivariant SAC and PE-SAC, fp32 and bf16 updates) trained a few
   steps on the device keep φ_F equivariant and the reward invariant (≤ 1e-5), and Equivariant SAC's
   policy and critic symmetric.
2. The same update on the CPU and on the device, from the same weights and batch: the losses agree to
   float32 rounding (TF32 is off).
3. The update step's time on the device for METRA, GISD Equivariant SAC and GISD PE-SAC, fp32 and bf16,
   against the CPU's in the same run.
4. Pixel Quadruped rendered with the machine's GL (EGL on a GPU): the mirror check of `gisd check-symmetry`.

Every part prints its figures and PASS/FAIL; the exit code is 1 if any part failed. `--device cpu` runs the
same checks on the CPU (part 2 then compares the CPU with itself). The whole loop's speed on the device
against the naive loop: `python benchmarks/bench_training_loop.py --device cuda`.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import traceback
from pathlib import Path

import torch

from gisd.agents.methods import build_agent
from gisd.agents.symmetry import agent_symmetry_errors
from gisd.envs.ant import ant_symmetry
from gisd.groups import FourierSpace
from gisd.training.config import preset

LINES: list[str] = []


def say(text: str = "") -> None:
    print(text, flush=True)
    LINES.append(text)


def agent_on(device: str, policy: str, algo: str = "gisd", precision: str = "fp32", hidden=(256, 256), seed: int = 0):
    torch.manual_seed(seed)
    name = "ant-metra" if algo == "metra" else "ant-gisd"
    cfg = preset(name).override(policy=policy, precision=precision, hidden=hidden)
    return build_agent(cfg, (29,), 8, ant_symmetry() if algo == "gisd" else None, torch.device(device))


def batch_on(device: str, n: int = 256, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    b = {
        "obs": torch.randn(n, 29, generator=g),
        "next_obs": torch.randn(n, 29, generator=g),
        "action": torch.rand(n, 8, generator=g) * 2 - 1,
        "skill": torch.nn.functional.normalize(torch.randn(n, 2, generator=g), dim=-1),
    }
    return {k: v.to(device) for k, v in b.items()}


def symmetry_errors(agent, device: str) -> dict[str, float]:
    sym = ant_symmetry()
    return agent_symmetry_errors(
        agent, sym, FourierSpace.from_spec(sym.group, "rot1").representation, batch_on(device, 64, seed=99)
    )


def check_symmetry_on_device(device: str) -> bool:
    say(f"1. symmetry after 5 updates on {device}")
    ok = True
    for policy in ("equivariant", "partial"):
        for precision in ("fp32", "bf16"):
            agent = agent_on(device, policy, precision=precision)
            for i in range(5):
                agent.update(batch_on(device, seed=i))
            e = symmetry_errors(agent, device)
            good = (
                e["phi"] < 1e-5
                and e["reward"] < 1e-5
                and (policy != "equivariant" or (e["log_prob"] < 1e-4 and e["critic"] < 1e-4))
            )
            ok &= good
            say(
                f"   {policy:11s} {precision}: φ {e['phi']:.1e}, reward {e['reward']:.1e}, log π {e['log_prob']:.1e}, "
                f"Q {e['critic']:.1e}   {'PASS' if good else 'FAIL'}"
            )
    return ok


def check_cpu_agreement(device: str) -> bool:
    say(f"2. the CPU and {device}, same weights and batch: network outputs, and the (noise-free) φ step")
    ok = True
    for policy, algo in (("plain", "metra"), ("equivariant", "gisd"), ("partial", "gisd")):
        outs = []
        for where in ("cpu", device):
            agent = agent_on(where, policy, algo)
            b = batch_on(where)
            with torch.no_grad():
                fwd = {
                    "phi": agent.phi(b["obs"]),
                    "actor mean": agent.actor(b["obs"], b["skill"])[0],
                    "Q": agent.critic1(b["obs"], b["skill"], b["action"]),
                }
            logged = agent.update(b)
            fwd.update({k: logged[k] for k in ("loss/phi", "loss/dual", "phi_step", "reward")})
            outs.append({k: v.detach().double().cpu() for k, v in fwd.items()})
        worst = {
            k: float((outs[0][k] - outs[1][k]).abs().max() / outs[0][k].abs().max().clamp_min(1e-3)) for k in outs[0]
        }
        good = max(worst.values()) < 1e-4
        ok &= good
        say(
            f"   {algo}/{policy}: largest relative difference {max(worst.values()):.1e} ({max(worst, key=worst.get)})"
            f"   {'PASS' if good else 'FAIL'}"
        )
    return ok


def time_update(agent, device: str, n: int = 20) -> float:
    b = batch_on(device)
    for _ in range(3):
        agent.update(b)
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for _ in range(n):
        agent.update(b)
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return (time.perf_counter() - t0) / n


def check_speed(device: str) -> bool:
    say(f"3. update step at width 1024, batch 256: {device} against the CPU")
    for precision in ("fp32", "bf16"):
        base = None
        for policy, algo in (("plain", "metra"), ("equivariant", "gisd"), ("partial", "gisd")):
            t_dev = time_update(agent_on(device, policy, algo, precision, hidden=(1024, 1024)), device)
            t_cpu = time_update(agent_on("cpu", policy, algo, precision, hidden=(1024, 1024)), "cpu", n=3)
            base = base or t_dev
            say(
                f"   {algo:5s} {policy:11s} {precision}: {t_dev * 1e3:7.2f} ms on {device} ({t_dev / base:4.2f}x METRA), "
                f"{t_cpu * 1e3:7.1f} ms on the CPU ({t_cpu / t_dev:5.1f}x)"
            )
    return True


def check_rendering() -> bool:
    from gisd.envs.checker import check_symmetry

    say(f"4. pixel Quadruped, MUJOCO_GL={os.environ.get('MUJOCO_GL', '(unset)')}")
    t0 = time.perf_counter()
    report = check_symmetry("quadruped", samples=8, reset_samples=50)
    say(
        f"   mirror check: {'PASS' if report.ok else 'FAIL ' + ', '.join(report.failing_elements())} "
        f"({time.perf_counter() - t0:.1f} s)"
    )
    return report.ok


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    p.add_argument("--out", type=Path, help="also write the report here")
    p.add_argument("--skip", nargs="*", default=[], choices=["symmetry", "agreement", "speed", "rendering"])
    args = p.parse_args()
    torch.backends.cuda.matmul.allow_tf32 = False
    torch.backends.cudnn.allow_tf32 = False
    where = torch.cuda.get_device_name(torch.device(args.device)) if args.device.startswith("cuda") else "CPU"
    say(f"torch {torch.__version__}, device {args.device} ({where})")
    parts = {
        "symmetry": lambda: check_symmetry_on_device(args.device),
        "agreement": lambda: check_cpu_agreement(args.device),
        "speed": lambda: check_speed(args.device),
        "rendering": check_rendering,
    }
    ok = True
    for name, run in parts.items():
        if name in args.skip:
            continue
        try:
            ok &= bool(run())
        except Exception:
            say(f"   {name}: FAIL with an exception\n" + traceback.format_exc())
            ok = False
    say("ALL PASS" if ok else "SOME CHECKS FAILED")
    if args.out:
        args.out.write_text("\n".join(LINES) + "\n")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
