"""The detector's training losses (torch): CenterNet's penalty-reduced focal loss on the centre
heatmap, the generalised IoU loss of the dense box head (:mod:`.dense`) and the binary
cross-entropy of its IoU branch."""

from __future__ import annotations

import torch
from torch.nn import functional as F

from .layout import STRIDE

__all__ = ["focal_loss", "giou_loss", "dense_boxes", "box_iou_giou", "iou_branch_loss"]


def focal_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """CenterNet's focal loss (alpha 2, beta 4) of heatmap logits against Gaussian targets (same
    shape, 1 at the centres), summed and divided by the number of centres (at least 1)."""
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    pos = target.eq(1).float()
    neg = 1.0 - pos
    pos_loss = torch.log(p) * (1 - p) ** 2 * pos
    neg_loss = torch.log(1 - p) * p ** 2 * (1 - target) ** 4 * neg
    n = pos.sum().clamp(min=1.0)
    return -(pos_loss.sum() + neg_loss.sum()) / n


def dense_boxes(ltrb: torch.Tensor) -> torch.Tensor:
    """The pixel boxes (B, 4, h, w) (x0, y0, x1, y1) a dense head's log distances (B, 4, h, w)
    give at every cell (:func:`pipelines.detector.dense.boxes_at`, in torch)."""
    b, _, h, w = ltrb.shape
    d = torch.exp(ltrb.clamp(-5, 8)) * STRIDE
    px = (torch.arange(w, dtype=ltrb.dtype) + 0.5) * STRIDE
    py = (torch.arange(h, dtype=ltrb.dtype) + 0.5) * STRIDE
    px, py = px.view(1, 1, w).expand(b, h, w), py.view(1, h, 1).expand(b, h, w)
    return torch.stack([px - d[:, 0], py - d[:, 1], px + d[:, 2], py + d[:, 3]], dim=1)


def box_iou_giou(pred: torch.Tensor, target: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """IoU and generalised IoU (both (B, h, w)) of boxes ``pred`` and ``target`` (B, 4, h, w)
    (x0, y0, x1, y1) cell by cell."""
    x0 = torch.maximum(pred[:, 0], target[:, 0])
    y0 = torch.maximum(pred[:, 1], target[:, 1])
    x1 = torch.minimum(pred[:, 2], target[:, 2])
    y1 = torch.minimum(pred[:, 3], target[:, 3])
    inter = (x1 - x0).clamp(min=0) * (y1 - y0).clamp(min=0)
    area_p = (pred[:, 2] - pred[:, 0]).clamp(min=0) * (pred[:, 3] - pred[:, 1]).clamp(min=0)
    area_t = (target[:, 2] - target[:, 0]).clamp(min=0) * (target[:, 3] - target[:, 1]).clamp(min=0)
    union = (area_p + area_t - inter).clamp(min=1e-6)
    hull = ((torch.maximum(pred[:, 2], target[:, 2]) - torch.minimum(pred[:, 0], target[:, 0])) *
            (torch.maximum(pred[:, 3], target[:, 3]) - torch.minimum(pred[:, 1], target[:, 1]))).clamp(min=1e-6)
    iou = inter / union
    return iou, iou - (hull - union) / hull


def giou_loss(pred: torch.Tensor, target: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Weighted mean of 1 - GIoU between boxes ``pred`` and ``target`` (B, 4, h, w) (x0, y0, x1, y1)
    with cell weights (B, h, w) (0: no box there); divided by the weights' sum (at least 1e-6)."""
    _, giou = box_iou_giou(pred, target)
    mask = weight > 0
    if not bool(mask.any()):
        return pred.sum() * 0.0
    return ((1.0 - giou) * weight)[mask].sum() / weight.sum().clamp(min=1e-6)


def iou_branch_loss(iou_logits: torch.Tensor, pred: torch.Tensor, target: torch.Tensor,
                    weight: torch.Tensor) -> torch.Tensor:
    """Weighted mean binary cross-entropy of the IoU branch's logits (B, 1, h, w) against the IoU
    of each cell's predicted box ``pred`` with its target box (both (B, 4, h, w)), over the cells
    with ``weight`` (B, h, w) > 0. The IoU is a target only: no gradient reaches the boxes
    through it (IoU-aware detectors' quality branch)."""
    mask = weight > 0
    if not bool(mask.any()):
        return iou_logits.sum() * 0.0
    iou, _ = box_iou_giou(pred.detach(), target)
    bce = F.binary_cross_entropy_with_logits(iou_logits[:, 0], iou.clamp(0, 1), reduction="none")
    return (bce * weight)[mask].sum() / weight.sum().clamp(min=1e-6)
