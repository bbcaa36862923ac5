#!/usr/bin/env python3
"""PyTorch reference of `b4c bench train`: one full-batch F-RNN-EL epoch on
the `all` fold 1 training sequences, timed, so the speed ratio is measured
here rather than quoted.

The model, loss and optimiser are those of anticipator/src/model/net.rs and
anticipator/src/train/mod.rs:
- an LSTM (64 units) on the face dimensions (all but the last 4); its state
  and the 4 outside dimensions go through a tanh layer of 64 units, then a
  softmax over the 6 outputs (padding output first);
- exponential loss: sum over real steps of exp(-(T-1-t)) * cross-entropy,
  divided by the number of sequences;
- full-batch Adam (0.9, 0.999, 1e-8), learning rate 5e-3, global
  gradient-norm clip at 5.

The folds are left-padded and b4c keeps a zero state on padding steps. Here
each sequence is shifted to start at step 0 (right padding) instead: the
LSTM is causal, so its outputs on the real steps are the same as with a
zero state before them, and the trailing padding steps have loss weight 0.
That lets `--impl fused` use nn.LSTM, torch's fastest path (one fused
kernel over the sequence); `--impl cell` steps an LSTMCell with the mask,
as b4c does. Both print one JSON line like `b4c bench train`.

Run through `make bench-torch` (which makes .venv-torch from the pinned
requirements-torch.txt), or `.venv-torch/bin/python scripts/torch_epoch.py`.
"""

import argparse
import json
import os
import pickle
import statistics
import sys
import time

import numpy as np
import torch
from torch import nn

HIDDEN = 64
FUSION = 64
OUTSIDE_DIMS = 4


def load_fold(path):
    """The train pickle's features [T, N, D] and labels [T, N] (0: padding)."""
    with open(path, "rb") as f:
        d = pickle.load(f, encoding="latin1")
    return np.asarray(d["features"], dtype=np.float32), np.asarray(d["labels"], dtype=np.int64)


def right_aligned(features, labels):
    """[N, T, D] inputs with each sequence's real steps first, the [N, T]
    loss weights (exp(-(steps after it)) / N on real steps, 0 elsewhere)
    and each sequence's target output."""
    t_len, n, _ = features.shape
    xs = np.zeros((n, t_len, features.shape[2]), dtype=np.float32)
    weights = np.zeros((n, t_len), dtype=np.float32)
    targets = np.zeros(n, dtype=np.int64)
    for i in range(n):
        real = np.nonzero(labels[:, i])[0]
        if len(real) == 0:
            sys.exit(f"sequence {i} has no real step")
        first = real[0]
        length = t_len - first
        xs[i, :length] = features[first:, i]
        for k in range(length):
            weights[i, k] = np.exp(-(length - 1 - k)) / n
        targets[i] = labels[-1, i]
    return xs, weights, targets


class FRnn(nn.Module):
    def __init__(self, dims, outputs, fused):
        super().__init__()
        self.face = dims - OUTSIDE_DIMS
        self.fused = fused
        if fused:
            self.lstm = nn.LSTM(self.face, HIDDEN, batch_first=True)
        else:
            self.cell = nn.LSTMCell(self.face, HIDDEN)
        self.fusion = nn.Linear(HIDDEN + OUTSIDE_DIMS, FUSION)
        self.out = nn.Linear(FUSION, outputs)

    def forward(self, xs, mask):
        face, outside = xs[..., : self.face], xs[..., self.face :]
        if self.fused:
            h, _ = self.lstm(face)
        else:
            n, t_len, _ = xs.shape
            h_t = xs.new_zeros(n, HIDDEN)
            c_t = xs.new_zeros(n, HIDDEN)
            hs = []
            for t in range(t_len):
                h_t, c_t = self.cell(face[:, t], (h_t, c_t))
                m = mask[:, t : t + 1]
                h_t, c_t = h_t * m, c_t * m
                hs.append(h_t)
            h = torch.stack(hs, dim=1)
        e = torch.tanh(self.fusion(torch.cat([h, outside], dim=-1)))
        return self.out(e)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--folds", default=os.path.join(os.environ.get("B4C_DATA", "/work/shared/data/brain4cars"), "folds"))
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--impl", choices=["fused", "cell"], default="fused")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    if a.epochs < 2:
        sys.exit("--epochs must be at least 2 (the first is reported apart)")
    torch.set_num_threads(a.threads)
    torch.set_num_interop_threads(1)
    torch.manual_seed(a.seed)
    fold = os.path.join(a.folds, "all", "fold_1")
    train = [f for f in os.listdir(fold) if f.startswith("train_data_")]
    if len(train) != 1:
        sys.exit(f"{fold}: expected one train_data_*.pik, found {train}")
    features, labels = load_fold(os.path.join(fold, train[0]))
    xs_np, w_np, y_np = right_aligned(features, labels)
    xs, weights, targets = torch.from_numpy(xs_np), torch.from_numpy(w_np), torch.from_numpy(y_np)
    mask = (weights > 0).float()
    n, t_len, dims = xs.shape
    outputs = int(labels.max()) + 1
    model = FRnn(dims, outputs, a.impl == "fused")
    opt = torch.optim.Adam(model.parameters(), lr=5e-3, betas=(0.9, 0.999), eps=1e-8)
    y_rep = targets[:, None].expand(n, t_len).reshape(-1)
    times_ms = []
    loss_v = float("nan")
    cpu_start = time.process_time()
    for _ in range(a.epochs):
        t0 = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        logits = model(xs, mask)
        ce = nn.functional.cross_entropy(logits.reshape(n * t_len, outputs), y_rep, reduction="none")
        loss = (ce * weights.reshape(-1)).sum()
        loss.backward()
        nn.utils.clip_grad_norm_(model.parameters(), 5.0)
        opt.step()
        loss_v = loss.item()
        times_ms.append((time.perf_counter() - t0) * 1e3)
    # CPU time (all threads) per epoch, as b4c prints it: it does not grow
    # when other work shares the cores, wall time does.
    cpu_ms = (time.process_time() - cpu_start) * 1e3
    steady = times_ms[1:]
    print(json.dumps({
        "bench": "train-torch",
        "impl": a.impl,
        "torch": torch.__version__,
        "model": "f-rnn-el",
        "setting": "all",
        "fold": 1,
        "sequences": n,
        "steps": t_len,
        "epochs": a.epochs,
        "threads": torch.get_num_threads(),
        "epoch_ms_median": statistics.median(steady),
        "epoch_ms_min": min(steady),
        "epoch_ms_first": times_ms[0],
        "cpu_ms_per_epoch": cpu_ms / a.epochs,
        "last_loss": loss_v,
        "load_average_1m": os.getloadavg()[0],
    }))


if __name__ == "__main__":
    main()
