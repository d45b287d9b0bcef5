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


def _f32(obs, key, width=8, envs=None):
    a = np.asarray(obs[key])
    shape = (width,) if envs is None else (envs, width)
    if a.shape != shape:
        raise ValueError(f"observation {key!r} has shape {a.shape}, expected {shape}")
    return np.ascontiguousarray(a, dtype="<f4").tobytes()


def _image(obs, size, envs=None):
    image = np.asarray(obs.get("image", np.zeros((0,), np.uint8)))
    shape = (size, size, 3) if envs is None else (envs, size, size, 3)
    if image.shape != shape or image.dtype != np.uint8:
        raise ValueError(
            f"the model looks at uint8 images of shape {shape}, the observation's "
            f"is {image.dtype} {image.shape}: make the environment with image_size={size}"
        )
    return np.ascontiguousarray(image).tobytes()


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

    def __init__(self, run_dir, task=None, num_envs=1):
        path = os.fspath(run_dir)
        if not os.path.exists(path):
            raise FileNotFoundError(f"no run directory or checkpoint at {path}")
        self._core = _core.TrainedPolicy(path, task, int(num_envs))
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
        out = self._core.act(
            _image(observation, self.image_size),
            _f32(observation, "joints"),
            _f32(observation, "commands"),
            _f32(observation, "torques"),
            _f32(observation, "wrench", 6),
        )
        return np.asarray(out, np.float32)

    __call__ = act


class VectorTrainedPolicy(TrainedPolicy):
    """A trained ``dpl`` run for a ``DplVectorEnv`` of ``num_envs`` environments: ``act``
    takes the vector environment's batched observation and answers ``[num_envs, 8]``
    actions. The environments' models step together, one batch of the model per thread;
    environment k's actions are bit for bit those a :class:`TrainedPolicy` answers in a
    ``DplEnv`` with the same seed.

    With gymnasium's NEXT_STEP autoreset, an environment whose episode ended is reset by
    the step after; reset its policy state after that step::

        obs, info = envs.reset(seed=0)
        policy.reset()
        done = np.zeros(envs.num_envs, bool)
        while ...:
            obs, reward, terminated, truncated, info = envs.step(policy(obs))
            policy.reset(mask=done)  # these environments now start a new episode
            done = terminated | truncated
    """

    def __init__(self, run_dir, num_envs, task=None):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        super().__init__(run_dir, task, num_envs)
        self.num_envs = int(num_envs)

    def reset(self, info=None, mask=None):
        """Clears the recurrent state of the environments where ``mask`` is true (all
        when ``mask`` is None)."""
        if info is not None and "task" in info:
            tasks = {str(t) for t in np.asarray(info["task"]).ravel()}
            if tasks - {self.task}:
                raise ValueError(
                    f"this policy is for task {self.task!r}, the environments are {sorted(tasks)}"
                )
        if mask is None:
            self._core.reset()
            return
        mask = np.asarray(mask, bool)
        if mask.shape != (self.num_envs,):
            raise ValueError(f"mask has shape {mask.shape}, expected ({self.num_envs},)")
        for k in np.flatnonzero(mask):
            self._core.reset(int(k))

    def act(self, observation):
        n = self.num_envs
        out = self._core.act(
            _image(observation, self.image_size, n),
            _f32(observation, "joints", 8, n),
            _f32(observation, "commands", 8, n),
            _f32(observation, "torques", 8, n),
            _f32(observation, "wrench", 6, n),
        )
        return np.asarray(out, np.float32).reshape(n, 8)

    __call__ = act


def scripted_policy(task):
    """The scripted demonstrator of ``task`` as a policy."""
    return ScriptedPolicy(task)


def load_policy(run_dir, task=None, num_envs=None):
    """A trained ``dpl`` run as a policy (refused when ``task`` is given and the run was
    trained on another): for one environment, or with ``num_envs`` for a vector
    environment of that many (:class:`VectorTrainedPolicy`)."""
    if num_envs is None:
        return TrainedPolicy(run_dir, task)
    return VectorTrainedPolicy(run_dir, num_envs, task)
