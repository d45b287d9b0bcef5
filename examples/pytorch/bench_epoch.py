"""PyTorch's side of `dpl bench epoch`: whole training epochs of an eipl-style SARNN trainer
on a testbed dataset.

eipl (the Ogata lab's library, whose SARNN is the paper's model (i)) is not on PyPI, so
this is our own PyTorch trainer written from eipl's published defaults, not eipl's code:

- SARNN: two routes of Conv 3->16->32->K (3x3, valid, LeakyReLU 0.3), a spatial softmax
  (temperature 1e-4) to K points in [0, 1]^2, one LSTM cell over [points, joints], Linear +
  LeakyReLU heads for joints and points, Gaussian heatmaps (0.1) at the predicted points
  times the feature maps, ConvTranspose K->32->16->3 (LeakyReLU after each); Xavier
  weights, orthogonal recurrent weights, zero biases.
- The trainer: full BPTT over whole (padded) sequences, loss 0.1 MSE(image t+1) +
  MSE(joints t+1) + w MSE(predicted points, points encoded at t+1) with w ramped 0 -> 0.1
  over the first 1000 steps; Adam (lr 1e-3, eps 1e-7); 5 sequences per batch, shuffled;
  inputs augmented, targets clean (images: brightness 0.4, contrast and saturation
  0.6-1.4, Gaussian noise 0.02, random erasing; joints: Gaussian noise 0.1 of the range);
  each epoch ends with the test loss (the validation split, no augmentation) and a
  checkpoint write when it improved, as eipl's tutorials do.

It reads a `dpl demos` directory in eipl's tutorial layout (train/, validation/ as test,
joint_bounds.npy), joints normalised to [0.1, 0.9]. `--points` and `--hidden` default to
eipl's tutorial sizes (5 points, LSTM 50); `--points 8 --hidden 120` is the size of the
testbed's model (i) (Table I), which also predicts commands and torques.

    dpl demos --task drawer --num 24 --image-size 64 --out data/drawer64
    python examples/pytorch/bench_epoch.py --data data/drawer64 [--epochs 3] [--json]

Not part of the tests: it needs `pip install torch numpy`. Results and the machine are in
docs/performance.md, beside `dpl bench epoch --data data/drawer64 --model i`.
"""

import argparse
import json
import os
import pathlib
import sys
import tempfile
import time

import numpy as np
import torch
from torch import nn

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from machine import machine  # noqa: E402  (examples/machine.py)


def load(data, split, bounds):
    """Images [N, T, 3, S, S] in [0, 1] and joints [N, T, 8] in [0.1, 0.9]."""
    root = pathlib.Path(data) / split
    images = torch.from_numpy(np.load(root / "images.npy")).permute(0, 1, 4, 2, 3)
    joints = torch.from_numpy(np.load(root / "joints.npy"))
    lo, hi = torch.from_numpy(bounds[0]), torch.from_numpy(bounds[1])
    joints = 0.1 + 0.8 * (joints - lo) / (hi - lo).clamp_min(1e-6)
    return images.float() / 255.0, joints.float()


class SpatialSoftmax(nn.Module):
    """Feature maps [B, K, H, W] -> expected (x, y) per map in [0, 1], [B, K, 2]."""

    def __init__(self, size, temperature=1e-4):
        super().__init__()
        grid = torch.linspace(0.0, 1.0, size)
        ys, xs = torch.meshgrid(grid, grid, indexing="ij")
        self.register_buffer("xs", xs.reshape(-1))
        self.register_buffer("ys", ys.reshape(-1))
        self.temperature = temperature

    def forward(self, maps):
        b, k, _, _ = maps.shape
        p = torch.softmax(maps.reshape(b, k, -1) / self.temperature, dim=-1)
        return torch.stack([(p * self.xs).sum(-1), (p * self.ys).sum(-1)], dim=-1)


def heatmaps(points, size, width=0.1):
    """Points [B, K, 2] in [0, 1] -> Gaussian maps [B, K, S, S]."""
    grid = torch.linspace(0.0, 1.0, size, device=points.device)
    dx = (grid.view(1, 1, 1, -1) - points[..., 0].view(*points.shape[:2], 1, 1)) ** 2
    dy = (grid.view(1, 1, -1, 1) - points[..., 1].view(*points.shape[:2], 1, 1)) ** 2
    return torch.exp(-(dx + dy) / width)


def route(k):
    act = nn.LeakyReLU(0.3)
    return nn.Sequential(nn.Conv2d(3, 16, 3), act, nn.Conv2d(16, 32, 3), act,
                         nn.Conv2d(32, k, 3), act)


class Sarnn(nn.Module):
    """One step: image [B, 3, S, S], joints [B, J], state -> next image, next joints,
    encoded points [B, 2K], predicted points [B, 2K], state."""

    def __init__(self, size, k, hidden, joints=8):
        super().__init__()
        act = nn.LeakyReLU(0.3)
        self.k, self.map_size = k, size - 6
        self.points, self.features = route(k), route(k)
        self.softmax = SpatialSoftmax(self.map_size)
        self.cell = nn.LSTMCell(2 * k + joints, hidden)
        self.joint_head = nn.Sequential(nn.Linear(hidden, joints), act)
        self.point_head = nn.Sequential(nn.Linear(hidden, 2 * k), act)
        self.decoder = nn.Sequential(
            nn.ConvTranspose2d(k, 32, 3), act, nn.ConvTranspose2d(32, 16, 3), act,
            nn.ConvTranspose2d(16, 3, 3), act)
        for m in self.modules():
            if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d, nn.Linear)):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)
        nn.init.xavier_uniform_(self.cell.weight_ih)
        nn.init.orthogonal_(self.cell.weight_hh)
        nn.init.zeros_(self.cell.bias_ih)
        nn.init.zeros_(self.cell.bias_hh)

    def forward(self, image, joints, state=None):
        points = self.softmax(self.points(image)).reshape(image.shape[0], -1)
        features = self.features(image)
        h, c = self.cell(torch.cat([points, joints], dim=-1), state)
        next_points = self.point_head(h)
        maps = heatmaps(next_points.reshape(-1, self.k, 2), self.map_size)
        return self.decoder(maps * features), self.joint_head(h), points, next_points, (h, c)


def augment(images, joints, gen):
    """eipl's input augmentation: images [B, T, 3, S, S], joints [B, T, J]."""
    b, t = images.shape[:2]
    shape = (b, t, 1, 1, 1)
    x = images * (1 + (torch.rand(shape, generator=gen) - 0.5) * 0.8)
    mean = x.mean(dim=(2, 3, 4), keepdim=True)
    x = (x - mean) * (0.6 + 0.8 * torch.rand(shape, generator=gen)) + mean
    gray = x.mean(dim=2, keepdim=True)
    x = (x - gray) * (0.6 + 0.8 * torch.rand(shape, generator=gen)) + gray
    x = x + 0.02 * torch.randn(x.shape, generator=gen)
    s = images.shape[-1]
    for i in range(b):  # one erased rectangle per sequence, eipl's RandomErasing(p=0.5)
        if torch.rand(1, generator=gen).item() < 0.5:
            h, w = (int(v) for v in torch.randint(4, s // 3, (2,), generator=gen))
            y0, x0 = (int(v) for v in torch.randint(0, s - max(h, w), (2,), generator=gen))
            x[i, :, :, y0:y0 + h, x0:x0 + w] = torch.rand(1, generator=gen).item()
    j = joints + 0.1 * 0.8 * torch.randn(joints.shape, generator=gen)
    return x.clamp(0, 1), j


def sequence_loss(model, x_img, x_joint, y_img, y_joint, w):
    """Full BPTT over [B, T, ...]: the weighted t -> t+1 losses."""
    state, outs = None, []
    for t in range(x_img.shape[1] - 1):
        y_i, y_j, enc, dec, state = model(x_img[:, t], x_joint[:, t], state)
        outs.append((y_i, y_j, enc, dec))
    y_i, y_j, enc, dec = (torch.stack(v, dim=1) for v in zip(*outs))
    mse = nn.functional.mse_loss
    return (0.1 * mse(y_i, y_img[:, 1:]) + mse(y_j, y_joint[:, 1:])
            + w * mse(enc[:, 1:], dec[:, :-1]))


def epoch(model, opt, train, test, batch, gen, step, checkpoint, best):
    """One epoch: shuffled batches, then the test loss and a checkpoint if it improved."""
    start = time.perf_counter()
    images, joints = train
    model.train()
    for idx in torch.randperm(images.shape[0], generator=gen).split(batch):
        x_img, x_joint = augment(images[idx], joints[idx], gen)
        w = 0.1 * min(1.0, step / 1000)
        loss = sequence_loss(model, x_img, x_joint, images[idx], joints[idx], w)
        opt.zero_grad()
        loss.backward()
        opt.step()
        step += 1
    trained = time.perf_counter()
    model.eval()
    with torch.no_grad():
        test_loss = float(sequence_loss(model, *test, *test, 0.1))
    tested = time.perf_counter()
    if test_loss < best:
        best = test_loss
        torch.save(model.state_dict(), checkpoint)
    end = time.perf_counter()
    row = {"seconds": end - start, "train": trained - start, "test": tested - trained,
           "checkpoint": end - tested, "test_loss": test_loss}
    return row, step, best


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--batch", type=int, default=5)
    ap.add_argument("--points", type=int, default=5)
    ap.add_argument("--hidden", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    for f in ("joint_bounds.npy", "train/images.npy", "validation/joints.npy"):
        if not (pathlib.Path(a.data) / f).is_file():
            ap.error(f"{a.data} is not a `dpl demos` dataset: no {f}")
    if min(a.epochs, a.batch, a.points, a.hidden) < 1:
        ap.error("--epochs, --batch, --points and --hidden must be at least 1")
    torch.manual_seed(a.seed)
    gen = torch.Generator().manual_seed(a.seed)
    bounds = np.load(pathlib.Path(a.data) / "joint_bounds.npy")
    train, test = load(a.data, "train", bounds), load(a.data, "validation", bounds)
    size = train[0].shape[-1]
    model = Sarnn(size, a.points, a.hidden, train[1].shape[-1])
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, eps=1e-7)
    rows, step, best = [], 0, float("inf")
    with tempfile.TemporaryDirectory() as tmp:
        for e in range(a.epochs):
            row, step, best = epoch(model, opt, train, test, a.batch, gen, step,
                                    os.path.join(tmp, "SARNN.pth"), best)
            rows.append(row)
            if not a.json:
                print(f"epoch {e + 1}: {row['seconds']:.2f} s (train {row['train']:.2f}, "
                      f"test {row['test']:.2f}, checkpoint {row['checkpoint']:.3f}), "
                      f"test loss {row['test_loss']:.5f}")
    out = {"machine": machine(), "torch": torch.__version__, "torch_threads":
           torch.get_num_threads(), "sequences": list(train[0].shape[:2]),
           "test_sequences": list(test[0].shape[:2]), "image_size": size,
           "points": a.points, "hidden": a.hidden, "batch": a.batch, "epochs": rows}
    if a.json:
        print(json.dumps(out, indent=1))
    else:
        later = [r["seconds"] for r in rows[1:]] or [rows[0]["seconds"]]
        print(f"{out['machine']['cpu']}, {out['torch_threads']} threads, torch "
              f"{out['torch']}: {sum(later) / len(later):.2f} s per epoch after the first")


if __name__ == "__main__":
    main()
