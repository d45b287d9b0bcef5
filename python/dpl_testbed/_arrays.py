"""Checking what crosses into Rust and unpacking what comes back."""

import math

import numpy as np


def action_bytes(actions, n):
    """The actions of ``n`` environments as float32 bytes, after checking them: a real
    floating-point array of shape (8,) for one environment or (n, 8), all finite."""
    a = np.asarray(actions)
    if a.dtype.kind != "f":
        raise TypeError(
            f"actions must be a floating-point array (float32), not dtype {a.dtype}"
        )
    want = (8,) if n is None else (n, 8)
    if a.shape != want:
        raise ValueError(
            f"action shape {a.shape}, expected {want}: seven joint targets (rad) and the "
            "gripper width (m)"
        )
    if not np.all(np.isfinite(a)):
        raise ValueError(f"actions must be finite, got {a.tolist()}")
    return np.ascontiguousarray(a, dtype="<f4").tobytes()


def placement(p):
    """A placement option as (dx, dy, yaw): None, a dict with dx, dy (and yaw), or a
    sequence (dx, dy[, yaw]); offsets in metres from the task's placement square's centre."""
    if p is None:
        return None
    if isinstance(p, dict):
        unknown = set(p) - {"dx", "dy", "yaw"}
        if unknown or not {"dx", "dy"} <= set(p):
            raise ValueError(
                f"a placement dict has keys dx, dy and optionally yaw, got {sorted(p)}"
            )
        values = (p["dx"], p["dy"], p.get("yaw", 0.0))
    else:
        values = tuple(p)
        if len(values) == 2:
            values = (*values, 0.0)
        if len(values) != 3:
            raise ValueError(f"a placement is (dx, dy) or (dx, dy, yaw), got {p!r}")
    try:
        values = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ValueError(f"placement values must be numbers, got {p!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"placement values must be finite, got {p!r}")
    if abs(values[0]) > 0.25 or abs(values[1]) > 0.25:
        raise ValueError(
            f"placement offset ({values[0]}, {values[1]}) m is over 0.25 m from the centre"
        )
    return values


def trial_reset(t):
    """A trial of ``protocol_trials()`` as the core's reset tuple (index, seed, placement,
    jerk window), after checking it."""
    if not isinstance(t, dict) or set(t) != {"index", "seed", "placement", "jerk_window"}:
        raise ValueError(
            "a trial is a dict of protocol_trials(): index, seed, placement, jerk_window"
        )
    p = t["placement"]
    if not isinstance(p, dict) or not {"dx", "dy"} <= set(p) <= {"dx", "dy", "yaw"}:
        raise ValueError(f"a trial's placement is {{dx, dy, yaw}}, got {p!r}")
    window = float(t["jerk_window"])
    if not (math.isfinite(window) and window >= 0.0):
        raise ValueError(f"a trial's jerk_window is a duration in s, got {t['jerk_window']!r}")
    placement = (float(p["dx"]), float(p["dy"]), float(p.get("yaw", 0.0)))
    return (int(t["index"]), int(t["seed"]), placement, window)


def unpack(out, n, image_size):
    """A core step's bytes as numpy arrays: (observations dict of [n, ...] arrays,
    rewards, terminated, truncated, infos list)."""
    images, joints, commands, torques, wrench, rewards, terminated, truncated, infos = out
    obs = {}
    if image_size > 0:
        s = image_size
        obs["image"] = np.frombuffer(images, np.uint8).reshape(n, s, s, 3).copy()
    for key, data in (("joints", joints), ("commands", commands), ("torques", torques)):
        obs[key] = np.frombuffer(data, "<f4").reshape(n, 8).astype(np.float32)
    obs["wrench"] = np.frombuffer(wrench, "<f4").reshape(n, 6).astype(np.float32)
    return (
        obs,
        np.asarray(rewards, np.float64),
        np.asarray(terminated, bool),
        np.asarray(truncated, bool),
        infos,
    )


def frame(core, k):
    """Environment ``k``'s render (task camera | bird's-eye view) as a uint8 [H, W, 3]
    array."""
    data, h, w = core.render(k)
    return np.frombuffer(data, np.uint8).reshape(h, w, 3).copy()


def episode_seed(rng):
    """The seed of an episode's scene, drawn from a numpy generator."""
    return int(rng.integers(0, 2**63, dtype=np.int64))


__all__ = ["action_bytes", "placement", "trial_reset", "unpack", "frame", "episode_seed"]
