"""The gymnasium environment of one task: ``dpl/Picking-v0``, ``dpl/Drawer-v0``,
``dpl/Door-v0``."""

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _core
from ._arrays import action_bytes, episode_seed, frame, placement, trial_reset, unpack

#: The registered environment id of each task.
ENV_IDS = {"picking": "dpl/Picking-v0", "drawer": "dpl/Drawer-v0", "door": "dpl/Door-v0",
           "insertion": "dpl/Insertion-v0"}

#: The keys ``reset(options=...)`` understands.
RESET_OPTIONS = {"placement", "trial"}


def observation_space(image_size):
    """The observation of one environment: the task camera's image (when ``image_size`` >
    0), the measured joints, last command and torques, 8 float32 each (rad and m, N·m
    and N: the datasets' units), and the wrist force/torque sensor's wrench, 6 float32
    (fx fy fz N, tx ty tz N·m in the hand frame)."""
    d = {}
    if image_size > 0:
        d["image"] = spaces.Box(0, 255, (image_size, image_size, 3), np.uint8)
    for key in ("joints", "commands", "torques"):
        d[key] = spaces.Box(-np.inf, np.inf, (8,), np.float32)
    d["wrench"] = spaces.Box(-np.inf, np.inf, (6,), np.float32)
    return spaces.Dict(d)


def action_space():
    """Seven joint targets within the Panda's limits (rad) and the gripper width (m)."""
    low, high = _core.action_bounds()
    return spaces.Box(np.array(low, np.float32), np.array(high, np.float32), dtype=np.float32)


def check_task(task):
    if task not in _core.task_names():
        raise ValueError(f"unknown task {task!r}: choose one of {_core.task_names()}")


def check_render_mode(render_mode, metadata):
    if render_mode is not None and render_mode not in metadata["render_modes"]:
        raise ValueError(
            f"render_mode {render_mode!r}: choose None or one of {metadata['render_modes']}"
        )


def check_options(options):
    unknown = set(options or {}) - RESET_OPTIONS
    if unknown:
        raise ValueError(
            f"unknown reset options {sorted(unknown)}: known are {sorted(RESET_OPTIONS)}"
        )
    if RESET_OPTIONS <= set(options or {}):
        raise ValueError("reset options: a trial has its own placement; give one of the two")


class DplEnv(gym.Env):
    """One task of the testbed at the model's 10 Hz.

    Each ``step`` applies an action (seven joint targets and the gripper width, raw units)
    through the closed loop ``dpl eval`` uses (cubic interpolation of the joint targets,
    the gripper's hysteresis) and runs the physics for one control period (0.1 s). The
    reward is the task's progress after the step as a fraction of its goal (0 … 1, 1 at
    success; ``info["progress"]`` in the task's unit); ``terminated`` at success (or a
    physics blow-up), ``truncated`` at the task's time limit. ``reset(seed=s)`` gives the
    same episode bit for bit; ``options={"placement": (dx, dy)}`` places the props (default:
    drawn uniformly in the task's placement square from the seed).

    ``options={"trial": t}``, ``t`` one of ``dpl_testbed.protocol_trials(...)``, starts that
    trial of the evaluation protocol: its scene, placement and jerk window (a success
    before the window's end drives on to it, as ``dpl eval``'s trials do; the episode then
    terminates with the success standing). Made with ``blend_in=5`` (the profiles' value)
    the episode is the one ``dpl eval`` runs for the same actions (``dpl_testbed.evaluate``
    does all of it).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        task="drawer",
        image_size=64,
        render_mode=None,
        interpolation="cubic",
        gripper_input="predicted",
        gripper_widths=None,
        blend_in=0,
        hold=0,
    ):
        check_task(task)
        check_render_mode(render_mode, self.metadata)
        self.task = task
        self.image_size = int(image_size)
        self.render_mode = render_mode
        self._core = _core.VecEnv(
            task, 1, self.image_size, interpolation, gripper_input, gripper_widths,
            threads=1, blend_in=int(blend_in), hold=int(hold),
        )
        self.observation_space = observation_space(self.image_size)
        self.action_space = action_space()
        self._ended = None

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        check_options(options)
        options = options or {}
        if "trial" in options:
            start = trial_reset(options["trial"])
        else:
            start = (episode_seed(self.np_random), placement(options.get("placement")))
        out = self._core.step(bytes(32), [start])
        obs, _, _, _, infos = unpack(out, 1, self.image_size)
        self._ended = False
        return {k: v[0] for k, v in obs.items()}, infos[0]

    def step(self, action):
        if self._ended is None:
            raise RuntimeError("step() before reset(): call reset() first")
        if self._ended:
            raise RuntimeError(
                "the episode has ended (terminated or truncated): call reset() before step()"
            )
        out = self._core.step(action_bytes(action, None), [None])
        obs, rewards, terminated, truncated, infos = unpack(out, 1, self.image_size)
        self._ended = bool(terminated[0] or truncated[0])
        return (
            {k: v[0] for k, v in obs.items()},
            float(rewards[0]),
            bool(terminated[0]),
            bool(truncated[0]),
            infos[0],
        )

    def render(self):
        """The task camera and the bird's-eye camera side by side (``rgb_array``)."""
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: make the env with render_mode='rgb_array'")
            return None
        if self._ended is None:
            raise RuntimeError("render() before reset(): call reset() first")
        return frame(self._core, 0)


def register_envs():
    """Registers ``dpl/<Task>-v0`` with gymnasium (done on import of ``dpl_testbed``)."""
    for task, env_id in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="dpl_testbed.envs:DplEnv",
                vector_entry_point="dpl_testbed.vector:DplVectorEnv",
                kwargs={"task": task},
            )
