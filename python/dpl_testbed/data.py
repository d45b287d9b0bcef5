"""Scripted demonstrations as numpy arrays, without touching disk."""

import json

import numpy as np

from . import _core


def demos(task, n=24, seed=0, image_size=64):
    """``n`` scripted demonstrations of ``task`` from ``seed``: the arrays ``dpl demos
    --task TASK --num N --seed SEED --image-size S`` writes, with the same values.

    Returns ``{"manifest": {...}, "train": {...}, "validation": {...}}``; each split holds
    its ``manifest`` and the arrays by file stem: ``images`` uint8 [N, T, S, S, 3] and
    ``joints``, ``commands``, ``torques`` float32 [N, T, 8], ``wrench`` [N, T, 6],
    ``tcp`` [N, T, 7], ``props`` at the model rate (padded with each sequence's last sample; ``manifest["lengths"]``),
    and the same at the sensor rate with the suffix ``_50hz``.
    """
    manifest, splits = _core.demos(task, int(n), int(seed), int(image_size))
    out = {"manifest": json.loads(manifest)}
    for name, split_manifest, arrays in splits:
        split = {"manifest": json.loads(split_manifest)}
        for key, dtype, shape, data in arrays:
            split[key] = np.frombuffer(data, dtype).reshape(shape).copy()
        out[name] = split
    return out
