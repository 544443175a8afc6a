"""Training the CenterNet detector on 8-bit B-scan images: one loop for simulation pretraining
and real fine-tuning (CleanRL-style: every hyperparameter in one config, the ``[detector]``
section :class:`pipelines.config.DetectorConfig`, with a run's steps, learning rate and seed in
:class:`DetectorRun`; the loop readable top to bottom).

A *source* yields training examples (uint8 image (256, W), boxes (N, 4) pixels, classes
(N,)) from an ``rng``: :class:`SimSource` renders a simulated wall line anew every time
(:mod:`.render`), :class:`ImageSource` draws a real labelled image. Each example is rescaled
in width, cropped to ``crop_width`` columns and photometrically augmented (:mod:`.augment`),
then encoded as CenterNet targets (:mod:`.targets`). Losses: CenterNet's penalty-reduced
focal loss on the centre heatmap (alpha 2, beta 4, normalised by the number of objects), L1
on log box size and on the centre offset at the centre cells. Adam with a cosine learning
rate; every ``eval_every`` steps the model is scored on the validation images (mAP@0.5,
:mod:`.metrics`) and the best state kept.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import torch
from torch.nn import functional as F

from pipelines.config import DetectorConfig

from .augment import photometric, random_crop, rescale_width
from .metrics import average_precision
from .layout import STRIDE, STRIDE_MAX, normalise_image
from .network import CenterNet
from .render import RenderRanges, render_record
from .targets import decode, encode_targets

__all__ = ["DetectorRun", "SimSource", "ImageSource", "train_detector", "predict",
           "pad_to_stride"]


@dataclass(frozen=True)
class DetectorRun:
    """One run of the training loop: the ``[detector]`` section's hyperparameters and this run's
    optimiser ``steps``, ``learning_rate`` (Adam, cosine to 2 % of it) and ``seed`` (the stage
    takes them from the section's pretrain / finetune fields). No defaults: every value comes
    from the section."""

    detector: DetectorConfig
    steps: int
    learning_rate: float
    seed: int


class ImageSource:
    """Real labelled images: each draw picks one uniformly. ``images``: objects with
    ``image``, ``boxes``, ``classes`` (e.g. :class:`pipelines.detector.pgpr.PgprImage`)."""

    def __init__(self, images: Sequence):
        if not images:
            raise ValueError("an image source needs at least one image")
        self.images = list(images)

    def draw(self, rng: np.random.Generator):
        im = self.images[int(rng.integers(len(self.images)))]
        return im.image, np.asarray(im.boxes, dtype=np.float64), np.asarray(im.classes)


class SimSource:
    """Simulated lines, rendered with fresh randomisation at every draw. ``records``: dicts
    with ``traces`` (n_traces, n_samples), ``spacing`` (m), ``dt`` (s), ``boxes_m`` (N, 4) as
    (x0, t0, x1, t1) and ``classes`` (N,)."""

    def __init__(self, records: Sequence[dict], ranges: RenderRanges = RenderRanges(), max_columns: int | None = 480):
        if not records:
            raise ValueError("a simulation source needs at least one record")
        self.records, self.ranges, self.max_columns = list(records), ranges, max_columns

    def draw(self, rng: np.random.Generator):
        r = self.records[int(rng.integers(len(self.records)))]
        return render_record(r["traces"], r["spacing"], r["dt"], r["boxes_m"], r["classes"], rng, self.ranges,
                             self.max_columns)


def pad_to_stride(image: np.ndarray, fill: int | None = None) -> np.ndarray:
    """Pad an image (rows, columns) at the bottom and right to multiples of STRIDE_MAX."""
    h, w = image.shape
    H, W = -(-h // STRIDE_MAX) * STRIDE_MAX, -(-w // STRIDE_MAX) * STRIDE_MAX
    if (H, W) == (h, w):
        return image
    out = np.full((H, W), np.median(image) if fill is None else fill, dtype=image.dtype)
    out[:h, :w] = image
    return out


def _example(source, cfg: DetectorConfig, rng: np.random.Generator, n_classes: int):
    img, boxes, classes = source.draw(rng)
    img, boxes = rescale_width(img, boxes, rng.uniform(*cfg.width_scale))
    img, boxes, classes = random_crop(img, boxes, classes, cfg.crop_width, rng)
    img, boxes = photometric(img, boxes, rng)
    img = pad_to_stride(img)
    t = encode_targets(boxes, classes, n_classes, img.shape[0] // STRIDE, img.shape[1] // STRIDE)
    return normalise_image(img), t


def _batch(source, cfg, rng, n_classes):
    xs, ts = zip(*[_example(source, cfg, rng, n_classes) for _ in range(cfg.batch_size)])
    x = torch.from_numpy(np.stack(xs)[:, None])
    t = {k: torch.from_numpy(np.stack([d[k] for d in ts])) for k in ts[0]}
    return x, t


def _focal(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    pos = target.eq(1).float()
    neg = 1.0 - pos
    pos_loss = torch.log(p) * (1 - p) ** 2 * pos
    neg_loss = torch.log(1 - p) * p ** 2 * (1 - target) ** 4 * neg
    n = pos.sum().clamp(min=1.0)
    return -(pos_loss.sum() + neg_loss.sum()) / n


def _loss(out: dict, t: dict, cfg: DetectorConfig) -> tuple[torch.Tensor, dict]:
    heat = _focal(out["heatmap"], t["heatmap"])
    m = t["mask"].unsqueeze(1).float()
    n = m.sum().clamp(min=1.0)
    size = (F.l1_loss(out["size"], t["size"], reduction="none") * m).sum() / n
    off = (F.l1_loss(out["offset"], t["offset"], reduction="none") * m).sum() / n
    total = heat + cfg.size_weight * size + cfg.offset_weight * off
    return total, {"heatmap": float(heat.detach()), "size": float(size.detach()), "offset": float(off.detach())}


@torch.no_grad()
def predict(model: CenterNet, image: np.ndarray, score_threshold: float = 0.05):
    """Boxes (N, 4) pixels, classes (N,), scores (N,) of one uint8 image (any width), torch."""
    model.eval()
    padded = pad_to_stride(image)
    out = model(torch.from_numpy(normalise_image(padded))[None, None])
    return decode(out["heatmap"][0].numpy(), out["size"][0].numpy(), out["offset"][0].numpy(),
                  score_threshold, image_shape=image.shape)


def evaluate_map(model: CenterNet, images: Sequence, n_classes: int = 2) -> float | None:
    """mAP@0.5 of ``model`` on labelled images (objects with image, boxes, classes)."""
    preds = [predict(model, im.image, 0.01) for im in images]
    truths = [(im.boxes, im.classes) for im in images]
    return average_precision(preds, truths, n_classes, 0.5)["mean"]


def train_detector(source, run: DetectorRun, val_images: Sequence = (), model: CenterNet | None = None,
                   n_classes: int = 2, log: Callable[[str], None] | None = None) -> tuple[CenterNet, list[dict]]:
    """Train ``model`` (a new CenterNet when None) on ``source`` (module doc). Returns the
    state with the best validation mAP@0.5 (the last one without validation images) and the
    history (one dict per evaluation: step, seconds, losses, val_map50)."""
    cfg = run.detector
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(run.seed)
    rng = np.random.default_rng(run.seed)
    model = model if model is not None else CenterNet(n_classes)
    opt = torch.optim.Adam(model.parameters(), lr=run.learning_rate, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: 0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * min(s, run.steps) / max(run.steps, 1))))
    history, best, best_map = [], copy.deepcopy(model.state_dict()), -1.0
    t0 = time.perf_counter()
    running: dict[str, float] = {}
    for step in range(1, run.steps + 1):
        model.train()
        x, t = _batch(source, cfg, rng, n_classes)
        loss, parts = _loss(model(x), t, cfg)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        for k, v in parts.items():
            running[k] = 0.9 * running.get(k, v) + 0.1 * v
        out_of_time = cfg.max_seconds and time.perf_counter() - t0 > cfg.max_seconds
        if step % cfg.eval_every == 0 or step == run.steps or out_of_time:
            val = evaluate_map(model, val_images, n_classes) if val_images else None
            rec = {"step": step, "seconds": round(time.perf_counter() - t0, 1), **{k: round(v, 4) for k, v in running.items()},
                   "val_map50": val}
            history.append(rec)
            if log:
                log(f"step {step:5d}  {rec['seconds']:7.1f} s  heatmap {running['heatmap']:.3f}  size "
                    f"{running['size']:.3f}  offset {running['offset']:.3f}  val mAP@0.5 "
                    f"{'-' if val is None else f'{val:.3f}'}")
            score = val if val is not None else step
            if score >= best_map:
                best_map, best = score, copy.deepcopy(model.state_dict())
        if out_of_time:
            break
    model.load_state_dict(best)
    return model, history
