"""The vector environment: gymnasium's make_vec, NEXT_STEP autoreset, and each
environment's episodes independent of the batch and of the thread count."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import dpl_testbed


def make(n, threads=None, image_size=16):
    return gym.make_vec(
        "dpl/Drawer-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        image_size=image_size,
        threads=threads,
    )


def test_a_vector_env_of_8_matches_8_single_envs_on_any_thread_count():
    steps = 6
    actions = np.random.default_rng(0).uniform(size=(steps, 8, 8)).astype(np.float32)
    low, high = dpl_testbed.envs.action_space().low, dpl_testbed.envs.action_space().high
    actions = low + actions * (high - low)
    runs = []
    for threads in (1, 2):
        env = make(8, threads)
        assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        assert env.single_action_space.shape == (8,) and env.action_space.shape == (8, 8)
        obs, info = env.reset(seed=40)
        assert obs["image"].shape == (8, 16, 16, 3) and len(set(info["seed"])) == 8
        seen = [obs]
        for t in range(steps):
            obs, rewards, terminated, truncated, info = env.step(actions[t])
            assert rewards.shape == (8,) and terminated.dtype == bool
            seen.append(obs)
        runs.append(seen)
        env.close()
    for a, b in zip(*runs):
        assert all(np.array_equal(a[k], b[k]) for k in a)
    for k in (0, 5):
        single = gym.make("dpl/Drawer-v0", image_size=16)
        obs, _ = single.reset(seed=40 + k)
        alone = [obs]
        for t in range(steps):
            alone.append(single.step(actions[t][k])[0])
        for x, batch in zip(alone, runs[0]):
            assert all(np.array_equal(x[key], batch[key][k]) for key in x), k


def test_autoreset_is_next_step_and_episodes_run_under_scripted_policies():
    n = 3
    env = make(n, image_size=0)
    policies = [dpl_testbed.scripted_policy("drawer") for _ in range(n)]
    obs, info = env.reset(seed=0)

    def reset_policy(k, info):
        policies[k].reset(env.unwrapped.info_of(info, k))

    for k in range(n):
        reset_policy(k, info)
    ended = np.zeros(n, bool)
    autoreset = np.zeros(n, bool)
    for _ in range(200):
        actions = np.stack([p.act() for p in policies])
        obs, rewards, terminated, truncated, info = env.step(actions)
        assert not np.any(terminated[autoreset] | truncated[autoreset])
        assert np.all(rewards[autoreset] == 0.0)
        for k in np.flatnonzero(autoreset):
            assert info["time"][k] == 0.0
            reset_policy(k, info)
        assert np.all(info["success"][terminated]), info
        ended |= terminated
        autoreset = terminated | truncated
        if ended.all():
            break
    assert ended.all(), "every scripted episode succeeds within 20 s"


def test_vector_env_bad_input():
    env = make(2, image_size=0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((2, 8), np.float32))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"\(2, 8\)"):
        env.step(np.zeros((3, 8), np.float32))
    bad = np.zeros((2, 8), np.float32)
    bad[1, 3] = np.nan
    with pytest.raises(ValueError, match="finite"):
        env.step(bad)
    with pytest.raises(ValueError, match="seeds"):
        env.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="num_envs"):
        dpl_testbed.DplVectorEnv("drawer", num_envs=0)


def test_the_benchmark_replays_the_same_episodes_in_python_and_in_rust():
    from dpl_testbed import bench

    env = dpl_testbed.DplVectorEnv("picking", num_envs=2, image_size=16)
    actions = bench.record(env, "picking", 3, 8)
    assert actions.shape == (8, 2, 8)
    env.reset(seed=3)
    for a in actions:
        python_obs = env.step(a)[0]
    env.reset(seed=3)
    steps, seconds = env._core.run_actions(np.ascontiguousarray(actions, "<f4").tobytes())
    assert steps == 8 and seconds > 0
    # The Rust loop left the worlds where the Python loop did: one more step agrees.
    after_rust = env.step(actions[-1])[0]
    env.reset(seed=3)
    for a in actions:
        env.step(a)
    after_python = env.step(actions[-1])[0]
    assert all(np.array_equal(after_rust[k], after_python[k]) for k in after_rust)
    assert python_obs.keys() == after_rust.keys()
    with pytest.raises(dpl_testbed.DplError, match="float32 actions"):
        env._core.run_actions(b"123")
