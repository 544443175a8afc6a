"""Training loop of the material classifier (paper Table II: Adam lr 1e-3, batch 64), CleanRL-style:
one readable function, every hyperparameter visible in :class:`pipelines.config.ClassifierConfig`.

- loss: cross-entropy on the logits; optimiser: Adam(lr = ``learning_rate``);
- minibatches of ``batch_size`` crops, reshuffled each epoch by a seeded numpy generator;
- augmentation (``augment``): each training crop is mirrored left-right with probability 1/2
  (the survey run in the other direction: traces are the columns) and shifted by up to
  ``shift_pixels`` pixels on each axis, the uncovered border filled with 0.5 (= no signal in
  the grayscale mapping of :func:`pipelines.classifier.crops.to_grayscale` and in the
  "amplitude" plane); every plane of a several-plane crop moves together;
- early stopping on validation accuracy (ties broken by the lower validation loss): training
  stops after ``patience`` epochs without improvement, and the best epoch's weights are
  returned. Without a validation set the training accuracy is monitored instead;
- seeded (``torch.manual_seed(seed)``, ``numpy.random.default_rng(seed)``), CPU, with
  ``threads`` torch threads during training.
"""

from __future__ import annotations

import contextlib
import copy
import time
from typing import Callable

import numpy as np
import torch
from torch import nn

from pipelines.config import ClassifierConfig

from .model import MaterialCNN


def augment_batch(x: np.ndarray, rng: np.random.Generator, shift_pixels: int) -> np.ndarray:
    """Random left-right flip (p = 1/2) and shift (uniform in [-shift_pixels, shift_pixels]
    on each axis, border filled with 0.5) of each crop in x (B, H, W) or (B, C, H, W) (all
    planes of a crop move together). Returns a new array."""
    b, h, w = x.shape[0], x.shape[-2], x.shape[-1]
    out = np.full_like(x, 0.5)
    flip = rng.random(b) < 0.5
    shifts = rng.integers(-shift_pixels, shift_pixels + 1, size=(b, 2)) if shift_pixels > 0 else np.zeros((b, 2), int)
    for i in range(b):
        img = x[i, ..., ::-1] if flip[i] else x[i]
        dy, dx = int(shifts[i, 0]), int(shifts[i, 1])
        ys, yd = (slice(0, h - dy), slice(dy, h)) if dy >= 0 else (slice(-dy, h), slice(0, h + dy))
        xs, xd = (slice(0, w - dx), slice(dx, w)) if dx >= 0 else (slice(-dx, w), slice(0, w + dx))
        out[i, ..., yd, xd] = img[..., ys, xs]
    return out


def as_batch(x: np.ndarray) -> torch.Tensor:
    """float32 tensor (B, C, H, W) of crops (B, H, W) (one plane) or (B, C, H, W)."""
    t = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))
    return t.unsqueeze(1) if t.dim() == 3 else t


@torch.no_grad()
def evaluate(model: nn.Module, x: np.ndarray, y: np.ndarray, batch_size: int = 256) -> tuple[float, float, np.ndarray]:
    """(mean cross-entropy, accuracy, probabilities (N, n_classes)) of ``model`` in eval mode on
    crops x (N, H, W) with labels y (N,). Empty input gives (nan, nan, an empty array)."""
    was = model.training
    model.eval()
    probs = []
    loss_sum = 0.0
    for lo in range(0, len(y), batch_size):
        xb = as_batch(x[lo:lo + batch_size])
        yb = torch.from_numpy(np.asarray(y[lo:lo + batch_size], dtype=np.int64))
        logits = model(xb)
        loss_sum += nn.functional.cross_entropy(logits, yb, reduction="sum").item()
        probs.append(torch.softmax(logits, dim=1).numpy())
    model.train(was)
    if not len(y):
        return float("nan"), float("nan"), np.zeros((0, getattr(model, "n_classes", 3)), np.float32)
    p = np.concatenate(probs)
    return loss_sum / len(y), float((p.argmax(1) == y).mean()), p


def train_classifier(
    train_x: np.ndarray,
    train_y: np.ndarray,
    val_x: np.ndarray,
    val_y: np.ndarray,
    cfg: ClassifierConfig = ClassifierConfig(),
    n_classes: int = 3,
    log: Callable[[str], None] | None = None,
) -> tuple[MaterialCNN, list[dict]]:
    """Train a :class:`MaterialCNN` on crops train_x (N, 64, 64) or (N, C, 64, 64) float32 in [0, 1], labels
    train_y (N,) int; select the epoch by accuracy on (val_x, val_y) (module doc).

    Returns (the model with the best epoch's weights, in eval mode; history: one dict per
    epoch with epoch, train_loss, train_acc (on the augmented batches, dropout on),
    val_loss, val_acc (nan without a validation set), seconds, improved (a new best epoch)).
    """
    # --- hyperparameters (all from cfg) ---
    epochs = cfg.epochs  # at most; early stopping usually ends training sooner
    batch_size = cfg.batch_size  # paper: 64
    learning_rate = cfg.learning_rate  # paper: 1e-3 (Adam)
    patience = cfg.patience  # epochs without a better validation accuracy before stopping
    augment = cfg.augment  # random left-right flip + shift of the training crops
    shift_pixels = cfg.shift_pixels  # largest shift, pixels per axis
    seed = cfg.seed

    if len(train_y) == 0:
        raise ValueError("no training crops")
    if epochs < 1 or batch_size < 1 or patience < 1:
        raise ValueError("epochs, batch_size and patience must be at least 1")
    with _torch_threads(cfg.threads):
        torch.manual_seed(seed)
        rng = np.random.default_rng(seed)
        return _loop(train_x, train_y, val_x, val_y, cfg, n_classes, log, epochs, batch_size, learning_rate,
                     patience, augment, shift_pixels, rng)


@contextlib.contextmanager
def _torch_threads(n: int):
    """Use n torch threads inside the block (n <= 0: leave torch's setting), then restore."""
    before = torch.get_num_threads()
    if n > 0:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _loop(train_x, train_y, val_x, val_y, cfg, n_classes, log, epochs, batch_size, learning_rate, patience,
          augment, shift_pixels, rng) -> tuple[MaterialCNN, list[dict]]:
    train_x = np.asarray(train_x, dtype=np.float32)
    train_y = np.asarray(train_y, dtype=np.int64)
    has_val = len(val_y) > 0

    model = MaterialCNN(n_classes=n_classes, dropout=cfg.dropout, hidden=cfg.hidden,
                        in_channels=1 if train_x.ndim == 3 else int(train_x.shape[1]))
    optimizer = torch.optim.Adam(model.parameters(), lr=learning_rate)
    loss_fn = nn.CrossEntropyLoss()

    history: list[dict] = []
    best_key: tuple[float, float] | None = None
    best_state = copy.deepcopy(model.state_dict())
    since_best = 0
    for epoch in range(1, epochs + 1):
        t0 = time.perf_counter()
        model.train()
        order = rng.permutation(len(train_y))
        loss_sum, correct = 0.0, 0
        for lo in range(0, len(order), batch_size):
            idx = order[lo:lo + batch_size]
            xb = train_x[idx]
            if augment:
                xb = augment_batch(xb, rng, shift_pixels)
            xt = as_batch(xb)
            yt = torch.from_numpy(train_y[idx])
            logits = model(xt)
            loss = loss_fn(logits, yt)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            loss_sum += loss.item() * len(idx)
            correct += int((logits.argmax(1) == yt).sum())
        train_loss, train_acc = loss_sum / len(train_y), correct / len(train_y)
        if has_val:
            val_loss, val_acc, _ = evaluate(model, val_x, val_y)
            key = (val_acc, -val_loss)
        else:
            val_loss, val_acc = float("nan"), float("nan")
            key = (train_acc, -train_loss)
        improved = best_key is None or key > best_key
        if improved:
            best_key, best_state, since_best = key, copy.deepcopy(model.state_dict()), 0
        else:
            since_best += 1
        row = {"epoch": epoch, "train_loss": train_loss, "train_acc": train_acc, "val_loss": val_loss,
               "val_acc": val_acc, "seconds": time.perf_counter() - t0, "improved": improved}
        history.append(row)
        if log is not None:
            log(f"epoch {epoch:3d}  train loss {train_loss:.4f} acc {train_acc:.3f}  "
                f"val loss {val_loss:.4f} acc {val_acc:.3f}{'  *' if improved else ''}")
        if since_best >= patience:
            if log is not None:
                log(f"early stop: no validation improvement for {patience} epochs")
            break
    model.load_state_dict(best_state)
    model.eval()
    return model, history


__all__ = ["as_batch", "augment_batch", "evaluate", "train_classifier"]
