"""The gymnasium environments: the checker, seeding, determinism, rendering and the
scripted demonstrator succeeding through the Python API."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dpl_testbed

TASKS = ["picking", "drawer", "door", "insertion"]


@pytest.mark.parametrize("task", TASKS)
def test_check_env_passes(task):
    env = gym.make(dpl_testbed.ENV_IDS[task], render_mode="rgb_array")
    check_env(env.unwrapped)
    obs, info = env.reset(seed=5)
    assert env.observation_space.contains(obs)
    assert obs["image"].shape == (64, 64, 3) and obs["image"].dtype == np.uint8
    for key in ("joints", "commands", "torques"):
        assert obs[key].shape == (8,) and obs[key].dtype == np.float32
    assert obs["wrench"].shape == (6,) and obs["wrench"].dtype == np.float32
    assert info["task"] == task and not info["success"] and info["time"] == 0.0
    frame = env.render()
    assert frame.shape == (192, 384, 3) and frame.std() > 0
    env.close()


def rollout(env, seed, steps, options=None):
    """Observations and rewards of `steps` seeded random actions from reset(seed)."""
    obs, info = env.reset(seed=seed, options=options)
    env.action_space.seed(seed)
    seen = [obs]
    rewards = []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        seen.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    return seen, rewards, info


def same(a, b):
    return len(a) == len(b) and all(
        x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x) for x, y in zip(a, b)
    )


def test_the_same_seed_gives_the_same_episode_bit_for_bit():
    env = gym.make("dpl/Drawer-v0", image_size=32)
    a, ra, ia = rollout(env, 11, 12)
    b, rb, ib = rollout(env, 11, 12)
    assert same(a, b) and ra == rb and ia == ib
    c, _, ic = rollout(env, 12, 12)
    assert ic["placement"] != ia["placement"] and not same(a, c)
    # A second environment, and the placement given explicitly.
    other = gym.make("dpl/Drawer-v0", image_size=32)
    d, rd, _ = rollout(other, 11, 12, options={"placement": ia["placement"]})
    assert same(a, d) and ra == rd


def test_placements_and_reset_options():
    env = gym.make("dpl/Picking-v0", image_size=0)
    obs, info = env.reset(seed=1, options={"placement": (0.02, -0.01)})
    assert "image" not in obs
    assert info["placement"] == {"dx": 0.02, "dy": -0.01, "yaw": 0.0}
    _, info = env.reset(seed=1, options={"placement": {"dx": 0.0, "dy": 0.03, "yaw": 0.1}})
    assert info["placement"]["yaw"] == 0.1
    for bad in [(0.0,), {"x": 1}, ("a", 0.0), (float("nan"), 0.0), (0.9, 0.0)]:
        with pytest.raises(ValueError, match="placement"):
            env.reset(seed=1, options={"placement": bad})
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(seed=1, options={"placemnet": (0.0, 0.0)})


@pytest.mark.parametrize("task", TASKS)
def test_the_scripted_policy_succeeds_through_the_python_api(task):
    env = gym.make(dpl_testbed.ENV_IDS[task], image_size=16)
    policy = dpl_testbed.scripted_policy(task)
    limit = env.unwrapped._core.time_limit
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        policy.reset(info)
        rewards = []
        while True:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            rewards.append(reward)
            if terminated or truncated:
                break
        assert terminated and not truncated and info["success"], (seed, info)
        assert info["failure"] is None and info["episode"]["success"]
        assert 0 < info["time"] < limit and rewards[-1] == 1.0
        assert all(0.0 <= r <= 1.0 for r in rewards) and rewards[0] < 1.0
        assert info["episode"]["model_steps"] == len(rewards)
        assert np.isfinite(info["episode"]["rms_jerk"])
        with pytest.raises(RuntimeError, match="call reset"):
            env.step(policy(obs))


def test_a_time_limit_truncates_with_a_failure_class():
    env = gym.make("dpl/Door-v0", image_size=0)
    obs, info = env.reset(seed=0)
    hold = obs["commands"].copy()
    steps = 0
    while True:
        obs, reward, terminated, truncated, info = env.step(hold)
        steps += 1
        if terminated or truncated:
            break
    assert truncated and not terminated and not info["success"]
    assert info["failure"] in {"missed-grasp", "timeout", "handle-miss"}, info
    assert info["time"] == pytest.approx(env.unwrapped._core.time_limit)
    assert steps == round(env.unwrapped._core.time_limit * 10)


def test_the_insertion_env_feels_the_push():
    """The wrist wrench in the observation: nothing before the peg touches (the hand's own
    weight is not in it; the peg's 30 g is), a push of newtons along the tool axis (fz)
    while the scripted demonstration inserts it, which succeeds."""
    env = gym.make("dpl/Insertion-v0", image_size=0)
    obs, info = env.reset(seed=3)
    assert abs(obs["wrench"][2]) < 0.5
    policy = dpl_testbed.scripted_policy("insertion")
    policy.reset(info)
    pushes, done = [], False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        pushes.append(float(obs["wrench"][2]))
        done = terminated or truncated
    assert info["success"], info
    assert 1.0 < max(pushes) < 30.0, max(pushes)
