"""dpl-testbed from Python.

Gymnasium environments of the testbed's tasks (``dpl/Picking-v0``, ``dpl/Drawer-v0``,
``dpl/Door-v0``, ``dpl/Insertion-v0``, registered on import), a vector environment whose worlds step in Rust,
the built-in policies (the scripted demonstrator, a trained ``dpl`` run), the scripted
demonstrations as numpy arrays, and the evaluation protocol's trials with a scorer that
runs a policy of your own on them as ``dpl reproduce`` runs the paper's models.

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
from .protocol import evaluate, fisher_exact, placement_seed, protocol_trials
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
    "evaluate",
    "fisher_exact",
    "load_policy",
    "placement_seed",
    "protocol_trials",
    "register_envs",
    "scripted_policy",
    "task_names",
]
