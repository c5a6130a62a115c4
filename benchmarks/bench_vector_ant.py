"""Ant env steps per second: the vectorised Ant against bare MuJoCo physics on the same cores.

One env step is FRAME_SKIP = 5 calls of mj_step. Rows, for each batch size N:
    bare, 1 thread      a loop of mujoco.mj_step(model, data, nstep=5) over N MjData, controls copied from
                        a table drawn in advance, 200-step episodes from Ant's reset distribution
    bare, T threads     the same loop split over T threads (the calling thread takes the first share)
    vector              make_vector("ant", N).step(actions) with fresh uniform random actions each step,
                        including the action checks, the controls and the (N, 29) observation extraction
    rollout             mujoco.rollout.Rollout(nthread=T), one call of 5 physics steps per env step, with
                        the state carried in an (N, nstate) array (for comparison only: it cannot carry
                        the solver's warm start between calls, so it drifts from AntEnv after ~20 steps)
The ratio is vector / bare, where bare is the better of the two bare rows. Every variant is timed in
short slices, interleaved round by round, and each keeps its best slice, so load from other processes
hits all of them alike.

    python benchmarks/bench_vector_ant.py [--sizes 1 8 16] [--threads T] [--rounds 7] [--slice 0.3]
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np
from mujoco import rollout

from gisd.envs.ant import EPISODE_STEPS, FRAME_SKIP, ant_reset, load_ant_model
from gisd.envs.vector import make_vector, usable_cores


def bare_stepper(model, n: int, threads: int, rng: np.random.Generator):
    """A function doing one env step of n MjData on `threads` threads, and a closer.

    Like the vector env, it runs 200-step episodes from Ant's reset distribution (so both simulate the
    same contacts), with controls read from a table drawn beforehand.
    """
    data = [mujoco.MjData(model) for _ in range(n)]
    qpos, qvel = ant_reset(model, rng, n)
    controls = rng.uniform(-1.0, 1.0, (EPISODE_STEPS, n, model.nu))
    t = EPISODE_STEPS
    threads = min(threads, n)
    bounds = [n * k // threads for k in range(threads + 1)]
    shares = [range(bounds[k], bounds[k + 1]) for k in range(threads)]

    def advance(share):
        for i in share:
            d = data[i]
            d.ctrl[:] = controls[t, i]
            mujoco.mj_step(model, d, nstep=FRAME_SKIP)

    def restart():
        nonlocal t
        if t == EPISODE_STEPS:
            for d, p, v in zip(data, qpos, qvel):
                d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = p, v, 0.0
                mujoco.mj_forward(model, d)
            t = 0

    pool = ThreadPoolExecutor(threads - 1) if threads > 1 else None

    def step():
        nonlocal t
        restart()
        pending = [pool.submit(advance, s) for s in shares[1:]]
        advance(shares[0])
        for p in pending:
            p.result()
        t += 1

    return step, (pool.shutdown if pool is not None else (lambda: None))


def vector_stepper(n: int, threads: int, rng: np.random.Generator):
    venv = make_vector("ant", n, seed=0, threads=threads)
    low, high = venv.single_action_space.low, venv.single_action_space.high

    def step():
        if venv.elapsed_steps is None or venv.elapsed_steps == venv.max_episode_steps:
            venv.reset()
        venv.step(rng.uniform(low, high, size=(n, *low.shape)))

    return step, venv.close


def rollout_stepper(model, n: int, threads: int, rng: np.random.Generator):
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    d = mujoco.MjData(model)
    qpos, qvel = ant_reset(model, rng, n)
    initial = []
    for p, v in zip(qpos, qvel):
        d.qpos[:], d.qvel[:] = p, v
        s = np.empty(mujoco.mj_stateSize(model, spec))
        mujoco.mj_getState(model, d, s, spec)
        initial.append(s)
    initial = np.stack(initial)
    state, t = initial, EPISODE_STEPS
    out = np.empty((n, FRAME_SKIP, initial.shape[1]))
    sensors = np.empty((n, FRAME_SKIP, model.nsensordata))
    runner = rollout.Rollout(nthread=threads if threads > 1 else 0)
    data = [mujoco.MjData(model) for _ in range(max(threads, 1))]
    models = [model] * n

    def step():
        nonlocal state, t
        if t == EPISODE_STEPS:
            state, t = initial, 0
        control = np.repeat(rng.uniform(-1.0, 1.0, (n, 1, model.nu)), FRAME_SKIP, axis=1)
        runner.rollout(models, data, state, control, nstep=FRAME_SKIP, skip_checks=True, state=out, sensordata=sensors)
        state, t = out[:, -1].copy(), t + 1

    return step, runner.close


def best_rates(steppers: dict, n: int, rounds: int, slice_s: float) -> dict[str, float]:
    """Env steps per second of each stepper: the best of `rounds` interleaved slices of ~slice_s seconds."""
    best = dict.fromkeys(steppers, 0.0)
    for step in steppers.values():
        step()  # warm up
    for _ in range(rounds):
        for name, step in steppers.items():
            calls, start = 0, time.perf_counter()
            while (elapsed := time.perf_counter() - start) < slice_s:
                step()
                calls += 1
            best[name] = max(best[name], calls * n / elapsed)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 8, 16])
    parser.add_argument("--threads", type=int, default=usable_cores())
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--slice", type=float, default=0.3, help="seconds per timing slice")
    args = parser.parse_args()

    model = load_ant_model()
    rng = np.random.default_rng(0)
    T = args.threads
    print(
        f"Ant, frame_skip {FRAME_SKIP}, {usable_cores()} usable cores, T = {T} threads, "
        f"MuJoCo {mujoco.__version__}; env steps/s, best of {args.rounds} interleaved slices of {args.slice} s"
    )
    header = f"{'N':>3} {'bare 1 thr':>11} {f'bare {T} thr':>11} {'vector':>9} {'rollout':>9} {'vector/bare':>12} {'rollout/bare':>13}"
    print(header)
    for n in args.sizes:
        built = {
            "bare1": bare_stepper(model, n, 1, rng),
            "bareT": bare_stepper(model, n, T, rng),
            "vector": vector_stepper(n, T, rng),
            "rollout": rollout_stepper(model, n, T, rng),
        }
        rates = best_rates({k: s for k, (s, _) in built.items()}, n, args.rounds, args.slice)
        for _, close in built.values():
            close()
        bare = max(rates["bare1"], rates["bareT"])
        print(
            f"{n:>3} {rates['bare1']:>11.0f} {rates['bareT']:>11.0f} {rates['vector']:>9.0f} {rates['rollout']:>9.0f} "
            f"{rates['vector'] / bare:>12.2f} {rates['rollout'] / bare:>13.2f}"
        )


if __name__ == "__main__":
    main()
