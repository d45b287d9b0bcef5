"""Behaviour cloning in PyTorch on the testbed's scripted demonstrations, evaluated in the
vector environment.

    pip install ./python torch
    dpl demos --task drawer --out data/drawer            # or let this script record them
    python examples/python/bc_torch.py --data data/drawer --task drawer
    python examples/python/bc_torch.py --task drawer --against results/results.json

The policy sees what the DPL models see — the 64×64 task image, measured joints, last
command, torques — and predicts the next command (7 joint targets and the gripper width),
trained with an MSE loss on the demonstrations at the model rate (10 Hz). A small CNN and
an MLP, no recurrence: a baseline to put beside `dpl eval`'s models. It is scored by
`dpl_testbed.evaluate` on the evaluation protocol's test trials (those of training seed
`--training-seed`: the placements, scenes and jerk windows behind `dpl reproduce`'s
Tables II-III, with the profiles' blend-in), and prints its successes with their 95 %
Wilson interval and its RMS jerk; with `--against results.json` (a `dpl reproduce`
output) also each model's cell of that training seed on the same trials, and Fisher's
exact test of this policy against it.
"""

import argparse
import json
import pathlib

import numpy as np
import torch
from torch import nn

import dpl_testbed


def load(data, task, n, seed):
    """Inputs and targets of every model-rate step of the training split."""
    if data:
        root = pathlib.Path(data) / "train"
        split = {k: np.load(root / f"{k}.npy") for k in ("images", "joints", "commands", "torques")}
        split["manifest"] = json.loads((root / "manifest.json").read_text())
    else:
        split = dpl_testbed.demos(task, n=n, seed=seed)["train"]
    xs, ys = [], []
    for i, length in enumerate(split["manifest"]["lengths"]):
        for t in range(length - 1):
            xs.append((split["images"][i, t], split["joints"][i, t], split["commands"][i, t],
                       split["torques"][i, t]))
            ys.append(split["commands"][i, t + 1])
    images = torch.tensor(np.stack([x[0] for x in xs])).permute(0, 3, 1, 2).float() / 255
    state = torch.tensor(np.stack([np.concatenate(x[1:]) for x in xs]))
    return images, state, torch.tensor(np.stack(ys))


class Policy(nn.Module):
    def __init__(self, state_mean, state_std, out_mean, out_std):
        super().__init__()
        self.cnn = nn.Sequential(
            nn.Conv2d(3, 16, 5, stride=2, padding=2), nn.ReLU(),
            nn.Conv2d(16, 32, 5, stride=2, padding=2), nn.ReLU(),
            nn.Conv2d(32, 32, 3, stride=2, padding=1), nn.ReLU(),
            nn.AdaptiveAvgPool2d(4), nn.Flatten(),
        )
        self.head = nn.Sequential(nn.Linear(32 * 16 + 24, 256), nn.ReLU(), nn.Linear(256, 8))
        for name, v in (("sm", state_mean), ("ss", state_std), ("om", out_mean), ("os", out_std)):
            self.register_buffer(name, v)

    def forward(self, images, state):
        z = torch.cat([self.cnn(images), (state - self.sm) / self.ss], dim=1)
        return self.head(z) * self.os + self.om


def train(images, state, targets, epochs, seed):
    torch.manual_seed(seed)
    std = lambda x: x.std(0).clamp_min(1e-3)
    model = Policy(state.mean(0), std(state), targets.mean(0), std(targets))
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    for epoch in range(epochs):
        perm = torch.randperm(len(targets))
        total = 0.0
        for b in perm.split(64):
            loss = (((model(images[b], state[b]) - targets[b]) / model.os) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(b)
        print(f"epoch {epoch + 1}: loss {total / len(targets):.4f}")
    return model


class VectorPolicy:
    """The network as a vector policy for `dpl_testbed.evaluate`: batched observations
    in, `[num_envs, 8]` actions out; no recurrent state to reset."""

    def __init__(self, model, num_envs):
        self.model, self.num_envs = model, num_envs

    def reset(self, mask=None):
        pass

    @torch.no_grad()
    def __call__(self, obs):
        images = torch.tensor(obs["image"]).permute(0, 3, 1, 2).float() / 255
        state = torch.tensor(np.concatenate([obs["joints"], obs["commands"], obs["torques"]], 1))
        return self.model(images, state).numpy()


def report(result, task, training_seed, against):
    """The policy's cell, and beside it the models' cells of `against` on the same trials."""
    lo, hi = result["wilson"]
    s, n = result["successes"], result["n"]
    print(f"{task}, test trials of training seed {training_seed}: {s} of {n} "
          f"({100 * s / n:.1f} %, 95 % {100 * lo:.0f}-{100 * hi:.0f} %), "
          f"RMS jerk {result['rms_jerk']:.1f} m/s³")
    if not against:
        return
    cells = json.loads(pathlib.Path(against).read_text())["cells"]
    for c in cells:
        if c["task"] != task or len(c["successes"]) <= training_seed:
            continue
        theirs, m = c["successes"][training_seed], c["trials"][training_seed]
        p = dpl_testbed.fisher_exact(s, n, theirs, m)
        print(f"  model ({c['model']}): {theirs} of {m}, RMS jerk "
              f"{c['rms_jerk'][training_seed]:.1f} m/s³; Fisher's exact test p = {p:.2g}")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="drawer", choices=list(dpl_testbed.ENV_IDS))
    p.add_argument("--data", help="a `dpl demos` dataset (default: record --demos in memory)")
    p.add_argument("--demos", type=int, default=24)
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--trials", type=int, default=36)
    p.add_argument("--envs", type=int, default=8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--training-seed", type=int, default=0,
                   help="whose test trials to score on (the protocol's 20000 + k)")
    p.add_argument("--against", help="a `dpl reproduce` results.json to compare with")
    args = p.parse_args()
    images, state, targets = load(args.data, args.task, args.demos, args.seed)
    print(f"{len(targets)} training steps")
    model = train(images, state, targets, args.epochs, args.seed).eval()
    result = dpl_testbed.evaluate(VectorPolicy(model, args.envs), args.task, n=args.trials,
                                  training_seed=args.training_seed)
    report(result, args.task, args.training_seed, args.against)


if __name__ == "__main__":
    main()
