"""dpl-testbed from Python.

Gymnasium environments of the testbed's tasks (``dpl/Picking-v0``, ``dpl/Drawer-v0``,
``dpl/Door-v0``, ``dpl/Insertion-v0``, registered on import), a vector environment whose worlds step in Rust,
the built-in policies (the scripted demonstrator, a trained ``dpl`` run) and the scripted
demonstrations as numpy arrays.

>>> import gymnasium as gym, dpl_testbed
>>> env = gym.make("dpl/Drawer-v0")
>>> obs, info = env.reset(seed=0)
>>> sorted(obs)
['commands', 'image', 'joints', 'torques']
"""

from ._core import DplError, task_names
from .data import demos
from .envs import ENV_IDS, DplEnv, register_envs
from .policies import (
    ScriptedPolicy,
    TrainedPolicy,
    VectorTrainedPolicy,
    load_policy,
    scripted_policy,
)
from .vector import DplVectorEnv

register_envs()

__all__ = [
    "DplEnv",
    "DplError",
    "DplVectorEnv",
    "ENV_IDS",
    "ScriptedPolicy",
    "TrainedPolicy",
    "VectorTrainedPolicy",
    "demos",
    "load_policy",
    "register_envs",
    "scripted_policy",
    "task_names",
]
