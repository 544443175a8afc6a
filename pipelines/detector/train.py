"""Training the CenterNet detector on 8-bit B-scan images: one loop for simulation pretraining
and real fine-tuning (CleanRL-style: every hyperparameter in one config, the ``[detector]``
section :class:`pipelines.config.DetectorConfig`, with a run's steps, learning rate and seed in
:class:`DetectorRun`; the loop readable top to bottom).

A *source* yields training examples (uint8 image (256, W), boxes (N, 4) pixels, classes
(N,)) from an ``rng``: :class:`SimSource` renders a simulated wall line anew every time
(:mod:`.render`), :class:`ImageSource` draws a real labelled image. Each example is rescaled
in width, cropped to ``crop_width`` columns and photometrically augmented (:mod:`.augment`),
then encoded as CenterNet targets (:mod:`.targets`; the dense head's too, :mod:`.dense`).
With ``mosaic_prob`` an example is two or three such crops side by side, and with
``vertical_shift`` / ``vertical_scale`` it is moved and stretched in time; with ``copy_paste_prob``
one or two labelled hyperbolas of the real training images are pasted in (:func:`.augment.paste_donors`);
all three are switched off for the last ``augment_off_fraction`` of the steps. Losses (:mod:`.losses`): CenterNet's
penalty-reduced focal loss on the centre heatmap (alpha 2, beta 4, normalised by the number of
objects), then either L1 on log box size and on the centre offset at the centre cells, or the
dense head's GIoU over each box's Gaussian area. Adam with a cosine learning rate; with
``ema_decay`` an exponential moving average of the weights is what is scored and kept; every
``eval_every`` steps the model is scored on the validation images (mAP@0.5, :mod:`.metrics`)
and the best state kept.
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

from .augment import donors_from, paste_donors, photometric, random_crop, rescale_width, side_by_side, vertical_jitter
from .dense import encode_dense_targets
from .losses import dense_boxes, focal_loss, giou_loss, iou_branch_loss
from .metrics import average_precision
from .layout import STRIDE, STRIDE_MAX, input_planes, pad_planes
from .network import CenterNet
from .render import RenderRanges, render_record
from .targets import decode_heads, encode_targets

__all__ = ["DetectorRun", "SimSource", "ImageSource", "train_detector", "predict", "new_model",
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


class MixedSource:
    """Draws from several sources (each with a ``draw(rng)``), source k with probability
    ``weights[k] / sum(weights)``: e.g. P-GPR's images beside simulated lines of other instruments."""

    def __init__(self, sources: Sequence, weights: Sequence[float]):
        w = np.asarray(weights, dtype=np.float64)
        if len(sources) != len(w) or not len(w) or np.any(w < 0) or w.sum() <= 0:
            raise ValueError("a mixed source needs one non-negative weight per source, not all zero")
        self.sources, self.p = list(sources), w / w.sum()

    def draw(self, rng: np.random.Generator):
        return self.sources[int(rng.choice(len(self.sources), p=self.p))].draw(rng)


def pad_to_stride(image: np.ndarray, fill: int | None = None) -> np.ndarray:
    """Pad an image (rows, columns) at the bottom and right to multiples of STRIDE_MAX."""
    h, w = image.shape
    H, W = -(-h // STRIDE_MAX) * STRIDE_MAX, -(-w // STRIDE_MAX) * STRIDE_MAX
    if (H, W) == (h, w):
        return image
    out = np.full((H, W), np.median(image) if fill is None else fill, dtype=image.dtype)
    out[:h, :w] = image
    return out


def new_model(cfg: DetectorConfig, n_classes: int = 2) -> CenterNet:
    """A CenterNet from random weights shaped as the section says (box head, input planes,
    capacity, decoder width)."""
    return CenterNet(n_classes, width=cfg.width, box_head=cfg.box_head, in_channels=2 if cfg.background_plane else 1,
                     capacity=cfg.capacity)


def _crop(source, cfg: DetectorConfig, rng: np.random.Generator, width: int):
    img, boxes, classes = source.draw(rng)
    img, boxes = rescale_width(img, boxes, rng.uniform(*cfg.width_scale))
    return random_crop(img, boxes, classes, width, rng)


def source_donors(source) -> list:
    """The copy-paste donors (:func:`.augment.donors_from`) of every labelled image of ``source``'s
    :class:`ImageSource` parts (through a :class:`MixedSource`); simulated sources give none."""
    if isinstance(source, MixedSource):
        return [d for s in source.sources for d in source_donors(s)]
    if isinstance(source, ImageSource):
        return [d for im in source.images for d in donors_from(im.image, im.boxes, im.classes)]
    return []


def _example(source, cfg: DetectorConfig, rng: np.random.Generator, n_classes: int, strong: bool = True,
             donors: Sequence = ()):
    """One training example (planes (C, rows, crop_width), targets); ``strong``: the mosaic, the
    vertical jitter and the copy-paste (of ``donors``) are on."""
    if strong and cfg.mosaic_prob and rng.random() < cfg.mosaic_prob:
        k = int(rng.integers(2, 4))
        cuts = np.sort(rng.choice(np.arange(1, cfg.crop_width // STRIDE), size=k - 1, replace=False)) * STRIDE
        widths = np.diff(np.concatenate([[0], cuts, [cfg.crop_width]])).astype(int)
        img, boxes, classes = side_by_side([_crop(source, cfg, rng, int(w)) for w in widths])
    else:
        img, boxes, classes = _crop(source, cfg, rng, cfg.crop_width)
    if strong and donors and cfg.copy_paste_prob and rng.random() < cfg.copy_paste_prob:
        img, boxes, classes = paste_donors(img, boxes, classes, list(donors), rng, int(rng.integers(1, 3)),
                                           cfg.width_scale)
    if strong and (cfg.vertical_shift or cfg.vertical_scale != (1.0, 1.0)):
        img, boxes = vertical_jitter(img, boxes, rng.uniform(-cfg.vertical_shift, cfg.vertical_shift),
                                     rng.uniform(*cfg.vertical_scale))
    img, boxes = photometric(img, boxes, rng)
    img = pad_to_stride(img)
    oh, ow = img.shape[0] // STRIDE, img.shape[1] // STRIDE
    t = encode_targets(boxes, classes, n_classes, oh, ow)
    if cfg.box_head != "centre":
        t.update(encode_dense_targets(boxes, oh, ow))
    return input_planes(img, cfg.background_plane), t


def _batch(source, cfg, rng, n_classes, strong: bool = True, donors: Sequence = ()):
    xs, ts = zip(*[_example(source, cfg, rng, n_classes, strong, donors) for _ in range(cfg.batch_size)])
    x = torch.from_numpy(np.stack(xs))
    t = {k: torch.from_numpy(np.stack([d[k] for d in ts])) for k in ts[0]}
    return x, t


def _loss(out: dict, t: dict, cfg: DetectorConfig) -> tuple[torch.Tensor, dict]:
    heat = focal_loss(out["heatmap"], t["heatmap"])
    if "ltrb" in out:
        pred = dense_boxes(out["ltrb"])
        box = giou_loss(pred, t["box"], t["box_weight"])
        total = heat + cfg.giou_weight * box
        parts = {"heatmap": float(heat.detach()), "giou": float(box.detach())}
        if "iou" in out:
            quality = iou_branch_loss(out["iou"], pred, t["box"], t["box_weight"])
            total = total + cfg.iou_weight * quality
            parts["iou"] = float(quality.detach())
        return total, parts
    m = t["mask"].unsqueeze(1).float()
    n = m.sum().clamp(min=1.0)
    size = (F.l1_loss(out["size"], t["size"], reduction="none") * m).sum() / n
    off = (F.l1_loss(out["offset"], t["offset"], reduction="none") * m).sum() / n
    total = heat + cfg.size_weight * size + cfg.offset_weight * off
    return total, {"heatmap": float(heat.detach()), "size": float(size.detach()), "offset": float(off.detach())}


@torch.no_grad()
def _ema_update(ema: CenterNet, model: CenterNet, decay: float) -> None:
    for e, p in zip(ema.parameters(), model.parameters()):
        e.mul_(decay).add_(p.detach(), alpha=1.0 - decay)
    for e, b in zip(ema.buffers(), model.buffers()):
        e.copy_(b)


@torch.no_grad()
def predict(model: CenterNet, image: np.ndarray, score_threshold: float = 0.05):
    """Boxes (N, 4) pixels, classes (N,), scores (N,) of one uint8 image (any width), torch."""
    model.eval()
    bg = model.stem[0].in_channels == 2
    if bg:
        x = pad_planes(input_planes(image, True), pad_to_stride(image).shape[1])
    else:
        x = input_planes(pad_to_stride(image))
    out = model(torch.from_numpy(x)[None])
    return decode_heads({k: v[0].numpy() for k, v in out.items()}, score_threshold, image_shape=image.shape)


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
    model = model if model is not None else new_model(cfg, n_classes)
    ema = copy.deepcopy(model) if cfg.ema_decay else None
    strong_steps = int(round(run.steps * (1.0 - cfg.augment_off_fraction)))
    donors = source_donors(source) if cfg.copy_paste_prob else []
    opt = torch.optim.Adam(model.parameters(), lr=run.learning_rate, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: 0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * min(s, run.steps) / max(run.steps, 1))))
    history, best, best_map = [], copy.deepcopy(model.state_dict()), -1.0
    t0 = time.perf_counter()
    running: dict[str, float] = {}
    for step in range(1, run.steps + 1):
        model.train()
        x, t = _batch(source, cfg, rng, n_classes, strong=step <= strong_steps, donors=donors)
        loss, parts = _loss(model(x), t, cfg)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if ema is not None:
            _ema_update(ema, model, min(cfg.ema_decay, (1.0 + step) / (10.0 + step)))
        scored = ema if ema is not None else model
        for k, v in parts.items():
            running[k] = 0.9 * running.get(k, v) + 0.1 * v
        out_of_time = cfg.max_seconds and time.perf_counter() - t0 > cfg.max_seconds
        if step % cfg.eval_every == 0 or step == run.steps or out_of_time:
            val = evaluate_map(scored, val_images, n_classes) if val_images else None
            rec = {"step": step, "seconds": round(time.perf_counter() - t0, 1), **{k: round(v, 4) for k, v in running.items()},
                   "val_map50": val}
            history.append(rec)
            if log:
                losses = "  ".join(f"{k} {v:.3f}" for k, v in running.items())
                log(f"step {step:5d}  {rec['seconds']:7.1f} s  {losses}  val mAP@0.5 "
                    f"{'-' if val is None else f'{val:.3f}'}")
            score = val if val is not None else step
            if score >= best_map:
                best_map, best = score, copy.deepcopy(scored.state_dict())
        if out_of_time:
            break
    model.load_state_dict(best)
    return model, history
