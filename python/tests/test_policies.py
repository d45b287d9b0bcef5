"""The built-in policies and datasets from Python: a smoke-trained `dpl` run driving the
environment, `demos()` equal to `dpl demos`' files, and bad input."""

import gymnasium as gym
import numpy as np
import pytest

import dpl_testbed
from conftest import run


def test_a_trained_run_drives_the_environment(smoke_run):
    policy = dpl_testbed.load_policy(smoke_run)
    assert (policy.task, policy.variant, policy.image_size) == ("picking", "i", 16)
    env = gym.make("dpl/Picking-v0", image_size=policy.image_size,
                   gripper_widths=policy.gripper_widths)
    results = []
    for seed in (0, 0, 1):
        obs, info = env.reset(seed=seed)
        policy.reset(info)
        actions = []
        while True:
            action = policy(obs)
            assert action.shape == (8,) and action.dtype == np.float32
            assert np.all(np.isfinite(action))
            actions.append(action)
            obs, reward, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        assert 0.0 <= reward <= 1.0 and "episode" in info
        results.append((np.stack(actions), info["episode"]))
    # The same seed: the same episode (the policy's state was reset).
    assert np.array_equal(results[0][0], results[1][0]) and results[0][1] == results[1][1]
    assert not np.array_equal(results[0][0][:5], results[2][0][:5])


def test_a_run_of_another_task_or_image_size_is_refused(smoke_run, tmp_path):
    with pytest.raises(dpl_testbed.DplError, match="trained on task `picking`, not `door`"):
        dpl_testbed.load_policy(smoke_run, task="door")
    policy = dpl_testbed.load_policy(smoke_run)
    env = gym.make("dpl/Door-v0", image_size=16)
    _, info = env.reset(seed=0)
    with pytest.raises(ValueError, match="task 'picking', the environment is task 'door'"):
        policy.reset(info)
    env = gym.make("dpl/Picking-v0", image_size=32)
    obs, info = env.reset(seed=0)
    policy.reset(info)
    with pytest.raises(ValueError, match="image_size=16"):
        policy(obs)
    with pytest.raises(FileNotFoundError):
        dpl_testbed.load_policy(tmp_path / "missing")
    with pytest.raises(dpl_testbed.DplError, match="holds no checkpoint"):
        dpl_testbed.load_policy(tmp_path)
    (tmp_path / "model.ckpt").write_bytes(b"not a checkpoint")
    with pytest.raises(dpl_testbed.DplError):
        dpl_testbed.load_policy(tmp_path)


def test_demos_are_the_arrays_dpl_demos_writes(picking_data):
    data = dpl_testbed.demos("picking", n=6, seed=3, image_size=16)
    assert data["manifest"]["task"] == "picking" and data["manifest"]["seed"] == 3
    for split in ("train", "validation"):
        d = data[split]
        assert d["images"].dtype == np.uint8 and d["images"].shape[2:] == (16, 16, 3)
        for key in ("images", "joints", "commands", "torques", "wrench", "tcp", "props",
                    "joints_50hz", "commands_50hz", "torques_50hz", "wrench_50hz"):
            on_disk = np.load(picking_data / split / f"{key}.npy")
            assert on_disk.dtype == d[key].dtype and np.array_equal(on_disk, d[key]), (split, key)
        import json
        manifest = json.loads((picking_data / split / "manifest.json").read_text())
        assert manifest == d["manifest"]


def test_bad_input_raises_python_exceptions():
    env = gym.make("dpl/Drawer-v0", image_size=0)
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step(np.zeros(8, np.float32))
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(7,\)"):
        env.step(np.zeros(7, np.float32))
    with pytest.raises(TypeError, match="dtype int64"):
        env.step(np.zeros(8, np.int64))
    with pytest.raises(TypeError, match="dtype"):
        env.step(np.array(["a"] * 8))
    nan = obs["commands"].copy()
    nan[2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        env.step(nan)
    # A refused action leaves the episode where it was.
    obs2, *_ = env.step(obs["commands"])
    assert np.isfinite(obs2["joints"]).all()
    with pytest.raises(gym.error.Error):
        gym.make("dpl/Nope-v0")
    with pytest.raises(ValueError, match="unknown task 'nope'"):
        dpl_testbed.DplEnv(task="nope")
    with pytest.raises(dpl_testbed.DplError, match="unknown task"):
        dpl_testbed.scripted_policy("nope")
    with pytest.raises(ValueError, match="render_mode"):
        dpl_testbed.DplEnv(render_mode="human")
    with pytest.raises(dpl_testbed.DplError, match="image size"):
        dpl_testbed.DplEnv(image_size=4096)
    with pytest.raises(dpl_testbed.DplError, match="interpolation"):
        dpl_testbed.DplEnv(interpolation="quintic")
    with pytest.raises(dpl_testbed.DplError, match="gripper widths"):
        dpl_testbed.DplEnv(gripper_widths=(0.08, 0.0))
    policy = dpl_testbed.scripted_policy("drawer")
    with pytest.raises(dpl_testbed.DplError, match="reset"):
        policy.act()
    with pytest.raises(ValueError, match="info"):
        policy.reset(None)
    with pytest.raises(dpl_testbed.DplError, match="must be > 0"):
        dpl_testbed.demos("drawer", n=0)


def test_an_insertion_run_acts_on_the_wrench(dpl_bin, tmp_path_factory):
    """A run on insertion takes the wrist wrench as its other modality m (the task's
    default): its action moves with the observed wrench and not with the torques."""
    root = tmp_path_factory.mktemp("insertion")
    data, out = root / "data", root / "run"
    run(dpl_bin, "demos", "--task", "insertion", "--num", "4", "--image-size", "16",
        "--seed", "3", "--out", str(data))
    run(dpl_bin, "train", "--data", str(data), "--model", "iii", "--out", str(out),
        "--epochs", "1", "--set", "train.batch_size=2")
    policy = dpl_testbed.load_policy(out, task="insertion")
    assert (policy.task, policy.modality) == ("insertion", "wrench")
    env = gym.make("dpl/Insertion-v0", image_size=policy.image_size,
                   gripper_widths=policy.gripper_widths)
    obs, info = env.reset(seed=0)

    def second_action(observation):
        # (iii)'s wrench cell reaches the command cell through the union one step later.
        policy.reset(info)
        policy(observation)
        return policy(observation)

    base = second_action(obs)
    torques = dict(obs, torques=obs["torques"] + np.float32(5.0))
    assert np.array_equal(second_action(torques), base)
    pushed = dict(obs, wrench=obs["wrench"] + np.array([0, 0, 8, 0, 0, 0], np.float32))
    assert not np.array_equal(second_action(pushed), base)


def test_a_vector_policy_acts_as_one_policy_per_environment(smoke_run):
    """A run loaded for a vector env of 3 answers [3, 8] actions, environment k's bit for
    bit those of a single policy in a single env of the same seed (its model stepped in a
    batch with the others'); resetting by mask restarts only those environments."""
    n, steps = 3, 8
    policy = dpl_testbed.load_policy(smoke_run, num_envs=n)
    assert isinstance(policy, dpl_testbed.VectorTrainedPolicy) and policy.num_envs == n
    envs = gym.make_vec("dpl/Picking-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        image_size=policy.image_size, gripper_widths=policy.gripper_widths)
    obs, info = envs.reset(seed=70)
    policy.reset(info)
    batched = []
    for _ in range(steps):
        actions = policy(obs)
        assert actions.shape == (n, 8) and actions.dtype == np.float32
        batched.append(actions)
        obs, _, terminated, truncated, _ = envs.step(actions)
        assert not (terminated | truncated).any()
    for k in range(n):
        single = dpl_testbed.load_policy(smoke_run)
        env = gym.make("dpl/Picking-v0", image_size=policy.image_size,
                       gripper_widths=policy.gripper_widths)
        o, i = env.reset(seed=70 + k)
        single.reset(i)
        for t in range(steps):
            a = single(o)
            assert np.array_equal(a, batched[t][k]), (k, t)
            o = env.step(a)[0]
    # Restarting environment 1 alone: its next action is an episode's first again.
    obs, info = envs.reset(seed=70)
    policy.reset()
    first = policy(obs)
    policy(obs)
    policy.reset(mask=np.array([False, True, False]))
    again = policy(obs)
    assert np.array_equal(again[1], first[1])
    assert not np.array_equal(again[0], first[0])
    with pytest.raises(ValueError, match=r"expected \(3, 8\)"):
        policy({**obs, "joints": obs["joints"][:2]})
    with pytest.raises(ValueError, match="mask"):
        policy.reset(mask=[True])
    with pytest.raises(ValueError, match="num_envs"):
        dpl_testbed.load_policy(smoke_run, num_envs=0)
