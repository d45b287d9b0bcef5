"""Steps per second through Python against the Rust loop, on the same episodes.

    python -m dpl_testbed.bench [--task drawer] [--envs 8] [--steps 30] [--repeats 3] [--json]

The scripted demonstrator's actions of N episodes are recorded first (not timed); then the
same episodes are replayed from the same seeds twice, timed: through ``DplVectorEnv.step``
from Python (actions in, numpy observations and info dicts out) and by the extension's own
loop in Rust (``run_actions``: the same ``VecEnv::step`` calls with no Python between
them). The ratio is what the Python interface costs. Build the package optimised (``pip
install ./python``) before taking numbers: a test-profile build measures the wrong thing.
"""

import argparse
import json
import os
import platform
import time

import numpy as np

from .policies import scripted_policy
from .vector import DplVectorEnv


def record(env, task, seed, steps):
    """The scripted actions of the episodes ``reset(seed)`` starts, ``steps`` control periods
    each (fewer when an episode ends earlier)."""
    _, infos = env.reset(seed=seed)
    policies = []
    for k in range(env.num_envs):
        p = scripted_policy(task)
        p.reset(env.info_of(infos, k))
        policies.append(p)
    actions = []
    for _ in range(steps):
        a = np.stack([p.act() for p in policies])
        actions.append(a)
        _, _, terminated, truncated, _ = env.step(a)
        if np.any(terminated | truncated):
            break
    return np.stack(actions)


def python_loop(env, seed, actions):
    env.reset(seed=seed)
    start = time.perf_counter()
    for a in actions:
        env.step(a)
    return time.perf_counter() - start


def rust_loop(env, seed, actions):
    env.reset(seed=seed)
    steps, seconds = env._core.run_actions(np.ascontiguousarray(actions, "<f4").tobytes())
    assert steps == len(actions), (steps, len(actions))
    return seconds


def main():
    p = argparse.ArgumentParser(description="Python vs Rust steps per second")
    p.add_argument("--task", default="drawer")
    p.add_argument("--envs", type=int, default=8)
    p.add_argument("--steps", type=int, default=30)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--image-size", type=int, default=64)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    env = DplVectorEnv(args.task, num_envs=args.envs, image_size=args.image_size,
                       threads=args.threads)
    actions = record(env, args.task, args.seed, args.steps)
    py, rs = [], []
    for _ in range(args.repeats):
        py.append(python_loop(env, args.seed, actions))
        rs.append(rust_loop(env, args.seed, actions))
    env_steps = len(actions) * args.envs
    out = {
        "task": args.task,
        "envs": args.envs,
        "steps": len(actions),
        "image_size": args.image_size,
        "threads": args.threads or os.cpu_count(),
        "python_env_steps_per_s": env_steps / min(py),
        "rust_env_steps_per_s": env_steps / min(rs),
        "python_over_rust": min(py) / min(rs),
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{args.task}: {args.envs} envs × {len(actions)} steps, {args.image_size} px")
        print(f"  through Python: {out['python_env_steps_per_s']:.0f} env steps/s")
        print(f"  Rust loop:      {out['rust_env_steps_per_s']:.0f} env steps/s")
        print(f"  Python / Rust time: {out['python_over_rust']:.3f}")


if __name__ == "__main__":
    main()
