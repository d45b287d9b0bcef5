"""The vector environment: N worlds of one task stepped in Rust, in parallel, their
cameras rendered as the tiles of one pass."""

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core
from ._arrays import action_bytes, episode_seed, frame, placement, trial_reset, unpack
from .envs import action_space, check_options, check_render_mode, check_task, observation_space


class DplVectorEnv(VectorEnv):
    """``num_envs`` environments of one task (``gymnasium.make_vec(id, num_envs,
    vectorization_mode="vector_entry_point")``).

    One ``step`` applies the N actions and steps the N worlds on a rayon pool of
    ``threads`` (all cores by default) with the GIL released. Autoreset is gymnasium's
    default, NEXT_STEP: the step after an episode ends resets that environment (its action
    is ignored, its reward 0, its flags False). ``reset(seed=s)`` seeds environment k with
    ``s + k`` (or with ``seed[k]`` given a list), so environment k's episodes are those of
    a ``DplEnv`` reset with the same seed, whatever ``num_envs`` and ``threads`` are.
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 10,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        task="drawer",
        num_envs=1,
        image_size=64,
        render_mode=None,
        threads=None,
        interpolation="cubic",
        gripper_input="predicted",
        gripper_widths=None,
        blend_in=0,
        hold=0,
    ):
        check_task(task)
        check_render_mode(render_mode, self.metadata)
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.task = task
        self.num_envs = int(num_envs)
        self.image_size = int(image_size)
        self.render_mode = render_mode
        self._core = _core.VecEnv(
            task,
            self.num_envs,
            self.image_size,
            interpolation,
            gripper_input,
            gripper_widths,
            threads=threads,
            blend_in=int(blend_in),
            hold=int(hold),
        )
        self.single_observation_space = observation_space(self.image_size)
        self.single_action_space = action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs = None
        self._autoreset = np.zeros(self.num_envs, bool)

    def _seeds(self, seed):
        if seed is None or isinstance(seed, (int, np.integer)):
            return [None if seed is None else int(seed) + k for k in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"{len(seeds)} seeds for {self.num_envs} environments")
        return seeds

    def _placements(self, options):
        p = (options or {}).get("placement")
        if isinstance(p, (list, tuple)) and len(p) == self.num_envs and (
            p and (p[0] is None or isinstance(p[0], (dict, list, tuple)))
        ):
            return [placement(x) for x in p]
        return [placement(p)] * self.num_envs

    def _trials(self, options):
        trials = list((options or {})["trial"])
        if len(trials) != self.num_envs:
            raise ValueError(f"{len(trials)} trials for {self.num_envs} environments")
        return [trial_reset(t) for t in trials]

    def reset(self, *, seed=None, options=None):
        """Resets every environment; ``options={"placement": p}`` places every
        environment's props at ``p``, or environment k's at ``p[k]`` given a list of N;
        ``options={"trial": [t0, …]}`` starts environment k on trial ``t[k]`` of
        ``dpl_testbed.protocol_trials(...)`` (its later episodes are seeded as usual)."""
        check_options(options)
        seeds = self._seeds(seed)
        super().reset(seed=seed if isinstance(seed, (int, np.integer)) else None)
        self._rngs = [seeding.np_random(s)[0] for s in seeds]
        if "trial" in (options or {}):
            resets = self._trials(options)
        else:
            where = self._placements(options)
            resets = [(episode_seed(r), w) for r, w in zip(self._rngs, where)]
        out = self._core.step(bytes(32 * self.num_envs), resets)
        obs, _, _, _, infos = unpack(out, self.num_envs, self.image_size)
        self._autoreset[:] = False
        return obs, self._vector_infos(infos)

    def step(self, actions):
        if self._rngs is None:
            raise RuntimeError("step() before reset(): call reset() first")
        data = action_bytes(actions, self.num_envs)
        resets = [
            (episode_seed(self._rngs[k]), None) if self._autoreset[k] else None
            for k in range(self.num_envs)
        ]
        out = self._core.step(data, resets)
        obs, rewards, terminated, truncated, infos = unpack(out, self.num_envs, self.image_size)
        rewards[self._autoreset] = 0.0
        self._autoreset = terminated | truncated
        return obs, rewards, terminated, truncated, self._vector_infos(infos)

    @staticmethod
    def info_of(infos, k):
        """Environment ``k``'s info dict out of a step's or reset's vector infos (what a
        policy's ``reset(info)`` takes)."""
        return {
            key: ({p: value[p][k] for p in value if not p.startswith("_")}
                  if isinstance(value, dict) else value[k])
            for key, value in infos.items()
            if not key.startswith("_") and infos[f"_{key}"][k]
        }

    def _vector_infos(self, infos):
        out = {}
        for k, info in enumerate(infos):
            out = self._add_info(out, info, k)
        return out

    def render(self):
        """Each environment's task and bird's-eye views side by side (``rgb_array``)."""
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: make the env with render_mode='rgb_array'")
            return None
        if self._rngs is None:
            raise RuntimeError("render() before reset(): call reset() first")
        return tuple(frame(self._core, k) for k in range(self.num_envs))
