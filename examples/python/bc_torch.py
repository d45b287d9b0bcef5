"""Behaviour cloning in PyTorch on the testbed's scripted demonstrations, evaluated in the
vector environment.

    pip install ./python torch
    dpl demos --task drawer --out data/drawer            # or let this script record them
    python examples/python/bc_torch.py --data data/drawer --task drawer

The policy sees what the DPL models see — the 64×64 task image, measured joints, last
command, torques — and predicts the next command (7 joint targets and the gripper width),
trained with an MSE loss on the demonstrations at the model rate (10 Hz). A small CNN and
an MLP, no recurrence: a baseline to put beside `dpl eval`'s models. It prints the success
rate over the evaluation episodes (placements drawn from the seeds, as `reset(seed=...)`
draws them).
"""

import argparse
import json
import pathlib

import gymnasium as gym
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


@torch.no_grad()
def evaluate(model, task, episodes, num_envs, seed):
    envs = gym.make_vec(dpl_testbed.ENV_IDS[task], num_envs=num_envs,
                        vectorization_mode="vector_entry_point")
    obs, _ = envs.reset(seed=seed)
    done, successes = 0, 0
    while done < episodes:
        images = torch.tensor(obs["image"]).permute(0, 3, 1, 2).float() / 255
        state = torch.tensor(np.concatenate([obs["joints"], obs["commands"], obs["torques"]], 1))
        obs, _, terminated, truncated, info = envs.step(model(images, state).numpy())
        for k in np.flatnonzero(terminated | truncated):
            if done < episodes:
                done += 1
                successes += bool(info["success"][k])
    envs.close()
    return successes, done


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="drawer", choices=list(dpl_testbed.ENV_IDS))
    p.add_argument("--data", help="a `dpl demos` dataset (default: record --demos in memory)")
    p.add_argument("--demos", type=int, default=24)
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--episodes", type=int, default=36)
    p.add_argument("--envs", type=int, default=8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-seed", type=int, default=1000)
    args = p.parse_args()
    images, state, targets = load(args.data, args.task, args.demos, args.seed)
    print(f"{len(targets)} training steps")
    model = train(images, state, targets, args.epochs, args.seed).eval()
    successes, episodes = evaluate(model, args.task, args.episodes, args.envs, args.eval_seed)
    print(f"success: {successes} of {episodes} ({100 * successes / episodes:.0f} %)")


if __name__ == "__main__":
    main()
