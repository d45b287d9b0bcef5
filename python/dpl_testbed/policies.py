"""The built-in policies, acting on the environments' observations: the scripted
demonstrator and a trained ``dpl`` run."""

import os

import numpy as np

from . import _core


def _check_info(info, task, what):
    if not isinstance(info, dict) or "task" not in info:
        raise ValueError(f"reset({what}) takes the info dict an environment's reset() returned")
    if info["task"] != task:
        raise ValueError(
            f"this policy is for task {task!r}, the environment is task {info['task']!r}"
        )


def _f32(obs, key, width=8):
    a = np.asarray(obs[key])
    if a.shape != (width,):
        raise ValueError(f"observation {key!r} has shape {a.shape}, expected ({width},)")
    return np.ascontiguousarray(a, dtype="<f4").tobytes()


class ScriptedPolicy:
    """The scripted demonstrator through the closed loop: ``reset(info)`` scripts the
    demonstration of the episode's placement and seed, ``act(obs)`` answers with its
    commands sampled at the model rate (``dpl eval``'s 10 Hz replay)."""

    def __init__(self, task):
        self._core = _core.ScriptedPolicy(task)
        self.task = task

    def reset(self, info):
        _check_info(info, self.task, "info")
        p = info["placement"]
        self._core.reset(int(info["seed"]), (p["dx"], p["dy"], p["yaw"]))

    def act(self, observation=None):
        return np.asarray(self._core.act(), np.float32)

    __call__ = act


class TrainedPolicy:
    """A trained ``dpl`` run (its ``selected.ckpt`` when ``dpl select`` chose one, else
    ``model.ckpt``): the model observes each observation and answers with the next action.
    Make its environment with ``image_size=policy.image_size`` (and, to reproduce ``dpl
    eval`` bit for bit, ``gripper_widths=policy.gripper_widths``). ``policy.modality`` says
    what it takes as its other modality m: ``"torques"``, ``"wrench"`` or
    ``"torques+wrench"`` (read from the observation's ``torques`` and ``wrench``)."""

    def __init__(self, run_dir, task=None):
        path = os.fspath(run_dir)
        if not os.path.exists(path):
            raise FileNotFoundError(f"no run directory or checkpoint at {path}")
        self._core = _core.TrainedPolicy(path, task)
        self.task = self._core.task
        self.image_size = self._core.image_size
        self.gripper_widths = self._core.gripper_widths
        self.variant = self._core.variant
        self.modality = self._core.modality

    def reset(self, info=None):
        if info is not None:
            _check_info(info, self.task, "info")
        self._core.reset()

    def act(self, observation):
        image = np.asarray(observation.get("image", np.zeros((0,), np.uint8)))
        s = self.image_size
        if image.shape != (s, s, 3) or image.dtype != np.uint8:
            raise ValueError(
                f"the model looks at uint8 images of shape ({s}, {s}, 3), the observation's "
                f"is {image.dtype} {image.shape}: make the environment with image_size={s}"
            )
        out = self._core.act(
            np.ascontiguousarray(image).tobytes(),
            _f32(observation, "joints"),
            _f32(observation, "commands"),
            _f32(observation, "torques"),
            _f32(observation, "wrench", 6),
        )
        return np.asarray(out, np.float32)

    __call__ = act


def scripted_policy(task):
    """The scripted demonstrator of ``task`` as a policy."""
    return ScriptedPolicy(task)


def load_policy(run_dir, task=None):
    """A trained ``dpl`` run as a policy (refused when ``task`` is given and the run was
    trained on another)."""
    return TrainedPolicy(run_dir, task)
