"""The evaluation protocol from Python: its trials are `dpl eval`'s, a trained run scored
by `dpl_testbed.evaluate` gives `dpl eval`'s trials bit for bit (one environment or a
vector of them), the report's statistics, and bad input."""

import json

import gymnasium as gym
import numpy as np
import pytest

import dpl_testbed
from conftest import run

TRIALS = 3
KEYS = ("success", "progress", "duration", "jerk", "rms_jerk", "model_steps", "seed")


@pytest.fixture(scope="module")
def dpl_eval(dpl_bin, smoke_run, tmp_path_factory):
    """`dpl eval`'s report of the smoke run at the test placements of training seed 0,
    with the profiles' blend-in."""
    out = tmp_path_factory.mktemp("eval") / "report.json"
    run(dpl_bin, "eval", "--run", str(smoke_run), "--task", "picking", "--trials",
        str(TRIALS), "--seed", "20000", "--blend-in", "5", "--json", str(out))
    return json.loads(out.read_text())


def test_the_protocols_trials_are_dpl_evals(dpl_eval):
    assert dpl_testbed.placement_seed("test", 0) == 20000
    assert dpl_testbed.placement_seed("test", 2) == 20002
    assert dpl_testbed.placement_seed("selection", 1) == 501
    trials = dpl_testbed.protocol_trials("picking", n=TRIALS)
    assert [t["index"] for t in trials] == list(range(TRIALS))
    for t, e in zip(trials, dpl_eval["trials"]):
        assert t["seed"] == e["seed"]
        assert (t["placement"]["dx"], t["placement"]["dy"]) == tuple(e["offset"])
        # The window is the scripted demonstration's duration there: seconds, at the
        # sensors' 50 Hz.
        assert 2.0 < t["jerk_window"] < 10.0
        assert abs(t["jerk_window"] * 50 - round(t["jerk_window"] * 50)) < 1e-6
    # The first trials do not depend on how many are asked for.
    assert dpl_testbed.protocol_trials("picking", n=1) == trials[:1]


@pytest.mark.parametrize("num_envs", [None, 2, 5])
def test_a_run_scored_from_python_is_dpl_evals_trials(smoke_run, dpl_eval, num_envs):
    policy = dpl_testbed.load_policy(smoke_run, num_envs=num_envs)
    result = dpl_testbed.evaluate(policy, "picking", n=TRIALS)
    got = [{k: t[k] for k in KEYS} for t in result["trials"]]
    expected = [{k: t[k] for k in KEYS} for t in dpl_eval["trials"]]
    assert got == expected
    assert result["successes"] == dpl_eval["successes"]
    assert result["rms_jerk"] == pytest.approx(dpl_eval["rms_jerk"]["mean"], rel=1e-12)
    assert (result["n"], result["blend_in"], result["image_size"]) == (TRIALS, 5, 16)


def test_a_trial_reset_from_the_env_is_that_trial(smoke_run, dpl_eval):
    trial = dpl_testbed.protocol_trials("picking", n=1)[0]
    policy = dpl_testbed.load_policy(smoke_run)
    env = gym.make("dpl/Picking-v0", image_size=16, gripper_widths=policy.gripper_widths,
                   blend_in=5)
    obs, info = env.reset(seed=123, options={"trial": trial})
    assert info["seed"] == trial["seed"] and info["placement"] == trial["placement"]
    policy.reset(info)
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            break
    e = dpl_eval["trials"][0]
    assert {k: info["episode"][k] for k in KEYS if k != "seed"} == {
        k: e[k] for k in KEYS if k != "seed"
    }
    # A vector environment starts environment k on trial k.
    trials = dpl_testbed.protocol_trials("picking", n=2)
    envs = gym.make_vec("dpl/Picking-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        image_size=0, blend_in=5)
    _, infos = envs.reset(options={"trial": trials})
    assert [envs.info_of(infos, k)["seed"] for k in range(2)] == [t["seed"] for t in trials]
    with pytest.raises(ValueError, match="1 trials for 2 environments"):
        envs.reset(options={"trial": trials[:1]})


def test_the_scripted_demonstrator_scores_every_test_trial():
    result = dpl_testbed.evaluate(dpl_testbed.scripted_policy("drawer"), "drawer", n=2)
    assert result["successes"] == 2 and result["wilson"][1] == 1.0
    for t in result["trials"]:
        # A success drives on to the end of its window: the RMS jerk covers all of it.
        assert t["success"] and t["failure"] is None and np.isfinite(t["rms_jerk"])


def test_the_reports_statistics():
    # R: fisher.test(matrix(c(30, 6, 10, 26), 2))$p.value = 3.733531e-06
    assert dpl_testbed.fisher_exact(30, 36, 10, 36) == pytest.approx(3.733531e-06, rel=1e-6)
    lo, hi = dpl_testbed.protocol.summary(
        [{"success": i < 18, "rms_jerk": 1.0, "jerk": 1.0} for i in range(36)]
    )["wilson"]
    assert (round(lo, 3), round(hi, 3)) == (0.345, 0.655)


def test_bad_protocol_input_is_refused(smoke_run):
    with pytest.raises(ValueError, match="family 'training'"):
        dpl_testbed.placement_seed("training", 0)
    with pytest.raises(dpl_testbed.DplError, match="training seed 500"):
        dpl_testbed.placement_seed("test", 500)
    with pytest.raises(ValueError, match="n must be >= 1"):
        dpl_testbed.protocol_trials("picking", n=0)
    with pytest.raises(dpl_testbed.DplError):
        dpl_testbed.protocol_trials("drawr", n=1)
    with pytest.raises(dpl_testbed.DplError, match="successes"):
        dpl_testbed.fisher_exact(5, 4, 1, 4)
    trial = dpl_testbed.protocol_trials("picking", n=1)[0]
    env = gym.make("dpl/Picking-v0", image_size=0)
    with pytest.raises(ValueError, match="give one of the two"):
        env.reset(options={"trial": trial, "placement": (0.0, 0.0)})
    for bad, message in [
        ({**trial, "jerk_window": -1.0}, "jerk_window"),
        ({**trial, "jerk_window": float("nan")}, "jerk_window"),
        ({k: v for k, v in trial.items() if k != "seed"}, "a trial is a dict"),
        ({**trial, "placement": (0.0, 0.0)}, "placement"),
    ]:
        with pytest.raises(ValueError, match=message):
            env.reset(options={"trial": bad})
    with pytest.raises(dpl_testbed.DplError, match="time limit"):
        env.reset(options={"trial": {**trial, "jerk_window": 11.0}})   # picking's is 10 s
    policy = dpl_testbed.load_policy(smoke_run)
    with pytest.raises(ValueError, match="for task 'picking', not 'door'"):
        dpl_testbed.evaluate(policy, "door", trials=[trial])
    with pytest.raises(ValueError, match="no trials"):
        dpl_testbed.evaluate(policy, "picking", trials=[])
