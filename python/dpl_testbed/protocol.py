"""Scoring a policy on the evaluation protocol's trials, as ``dpl reproduce`` scores the
paper's models: the same placements, scenes and jerk windows, the same closed loop (the
profiles' blend-in included), and the report's statistics (docs/evaluation.md).

>>> import dpl_testbed
>>> trials = dpl_testbed.protocol_trials("drawer", n=2)   # the test family, training seed 0
>>> sorted(trials[0])
['index', 'jerk_window', 'placement', 'seed']
"""

import math

import numpy as np

from . import _core
from ._arrays import trial_reset, unpack

FAMILIES = ("development", "selection", "test")


def placement_seed(family="test", training_seed=0):
    """The placement seed of training seed ``training_seed`` in a family of the protocol:
    ``test`` (reported numbers only: 20000 + k), ``selection`` (checkpoint selection) or
    ``development`` (anything looked at while choosing settings)."""
    if family not in FAMILIES:
        raise ValueError(f"family {family!r}: one of {', '.join(FAMILIES)}")
    return _core.placement_seed(family, int(training_seed))


def protocol_trials(task, n=36, family="test", training_seed=0, threads=None):
    """The ``n`` trials ``dpl eval --trials n --seed placement_seed(family, training_seed)``
    runs on ``task`` — for the test family, the trials behind Tables II-IV of ``dpl
    reproduce``'s report for that training seed. Each is a dict: ``index``, ``seed`` (the
    scene's), ``placement`` {dx, dy, yaw} and ``jerk_window`` (s; the scripted
    demonstration's duration there, over which the RMS jerk is taken). Pass one to an
    environment's ``reset(options={"trial": t})``. Computing the windows runs the scripted
    demonstrator once per trial (on ``threads``, all cores by default)."""
    if int(n) < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    seed = placement_seed(family, training_seed)
    plan = _core.trial_plan(task, seed, int(n), threads)
    return [
        {
            "index": index,
            "seed": scene,
            "placement": {"dx": p[0], "dy": p[1], "yaw": p[2]},
            "jerk_window": window,
        }
        for index, scene, p, window in plan
    ]


def _record(trial, info):
    e = info["episode"]
    return {
        "index": trial["index"],
        "seed": trial["seed"],
        "dx": trial["placement"]["dx"],
        "dy": trial["placement"]["dy"],
        **{k: e[k] for k in ("success", "progress", "duration", "failure", "jerk", "rms_jerk")},
        "model_steps": e["model_steps"],
    }


def _run_single(core, policy, plan):
    """Each trial in turn in one environment: ``policy.reset(info)``, then one action per
    observation until the episode ends."""
    records = []
    for t in plan:
        obs, _, _, _, infos = unpack(core.step(bytes(32), [trial_reset(t)]), 1, core.image_size)
        policy.reset(infos[0])
        while True:
            action = np.asarray(policy({k: v[0] for k, v in obs.items()}), np.float32)
            out = core.step(np.ascontiguousarray(action, "<f4").tobytes(), [None])
            obs, _, terminated, truncated, infos = unpack(out, 1, core.image_size)
            if terminated[0] or truncated[0]:
                records.append(_record(t, infos[0]))
                break
    return records


def _run_vector(core, policy, plan):
    """The trials over ``policy.num_envs`` environments, each environment taking the next
    trial when its episode ends; ``policy.reset(mask=…)`` clears the environments that
    start one. Environments left without a trial repeat the first until the last ends
    (their episodes are not recorded)."""
    n = policy.num_envs
    queue = list(plan)
    running = [None] * n
    resets = []
    for k in range(n):
        running[k] = queue.pop(0) if queue else None
        resets.append(trial_reset(running[k] or plan[0]))
    records = []
    actions = bytes(32 * n)
    while len(records) < len(plan):
        obs, _, terminated, truncated, infos = unpack(
            core.step(actions, resets), n, core.image_size
        )
        started = np.array([r is not None for r in resets])
        if started.any():
            policy.reset(mask=started)
        resets = [None] * n
        for k in np.flatnonzero(terminated | truncated):
            if running[k] is not None:
                records.append(_record(running[k], infos[k]))
            running[k] = queue.pop(0) if queue else None
            resets[k] = trial_reset(running[k] or plan[0])
        actions = np.ascontiguousarray(np.asarray(policy(obs), np.float32), "<f4")
        if actions.shape != (n, 8):
            raise ValueError(f"the policy answered actions of shape {actions.shape}, not ({n}, 8)")
        actions = actions.tobytes()
    return sorted(records, key=lambda r: r["index"])


def evaluate(
    policy,
    task,
    n=36,
    family="test",
    training_seed=0,
    image_size=None,
    gripper_widths=None,
    blend_in=None,
    threads=None,
    trials=None,
):
    """Scores ``policy`` on ``task``'s protocol trials (:func:`protocol_trials`) through
    the closed loop ``dpl eval`` runs, with the profiles' blend-in (``blend_in``, default
    ``dpl reproduce``'s 5): a trained ``dpl`` run scored here gives ``dpl eval``'s trials
    bit for bit, so a policy of your own scored here is comparable, trial by trial, with
    the cells of ``dpl reproduce``'s report for the same task and training seed.

    ``policy`` is either a single-environment policy — ``policy.reset(info)`` at each
    trial, ``policy(obs)`` for each action, as :class:`ScriptedPolicy` and
    :class:`TrainedPolicy` — or a vector one with a ``num_envs`` attribute (as
    :class:`VectorTrainedPolicy`): ``policy(obs)`` takes the batched observation and
    answers ``[num_envs, 8]`` actions, ``policy.reset(mask=…)`` clears the environments
    that start a trial. ``image_size`` and ``gripper_widths`` default to the policy's
    attributes of those names (else 64 px and the gripper's full range); ``trials`` takes a
    list of :func:`protocol_trials` computed beforehand.

    Returns a dict: ``trials`` (one dict per trial, in order: index, seed, dx, dy,
    success, progress, duration, failure, jerk, rms_jerk, model_steps), ``successes``,
    ``n``, ``success_rate``, ``wilson`` (the 95 % interval), ``rms_jerk`` and ``jerk``
    (means over the trials with finite values) and the settings it ran with.
    """
    plan = trials if trials is not None else protocol_trials(task, n, family, training_seed, threads)
    if not plan:
        raise ValueError("no trials to run")
    for t in plan:
        trial_reset(t)
    if getattr(policy, "task", task) != task:
        raise ValueError(f"this policy is for task {policy.task!r}, not {task!r}")
    image_size = int(getattr(policy, "image_size", 64) if image_size is None else image_size)
    if gripper_widths is None:
        gripper_widths = getattr(policy, "gripper_widths", None)
    blend_in = _core.profile_blend_in() if blend_in is None else int(blend_in)
    vector = hasattr(policy, "num_envs")
    envs = int(policy.num_envs) if vector else 1
    core = _core.VecEnv(
        task, envs, image_size, "cubic", "predicted", gripper_widths, threads, blend_in, 0
    )
    records = _run_vector(core, policy, plan) if vector else _run_single(core, policy, plan)
    return summary(records, task=task, image_size=image_size, blend_in=blend_in)


def summary(records, **settings):
    """The cell of a list of trial records (what :func:`evaluate` returns)."""
    successes = sum(bool(r["success"]) for r in records)
    n = len(records)

    def mean(key):
        values = [r[key] for r in records if r[key] is not None and math.isfinite(r[key])]
        return float(np.mean(values)) if values else math.nan

    return {
        **settings,
        "trials": records,
        "successes": successes,
        "n": n,
        "success_rate": successes / n if n else math.nan,
        "wilson": _core.wilson_interval(successes, n),
        "rms_jerk": mean("rms_jerk"),
        "jerk": mean("jerk"),
    }


def fisher_exact(a, n, b, m):
    """The two-sided p of Fisher's exact test of ``a`` successes of ``n`` against ``b`` of
    ``m`` (what ``report.md`` prints for (iii) against the other models)."""
    return _core.fisher_exact(int(a), int(n), int(b), int(m))


__all__ = [
    "FAMILIES",
    "evaluate",
    "fisher_exact",
    "placement_seed",
    "protocol_trials",
    "summary",
]
