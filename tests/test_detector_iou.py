"""The dense head's IoU branch (box head "dense_iou"): its loss on known pairs, the IoU-aware
score in decoding, the mirror merge, the numpy forward and a short training."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipelines.detector.layout import STRIDE
from pipelines.detector.targets import IOU_SCORE_POWER, decode_heads, merge_flipped


def _exact_ltrb(box, out_h, out_w):
    """The log distances (4, h, w) that give ``box`` at every cell."""
    px = (np.arange(out_w) + 0.5) * STRIDE
    py = (np.arange(out_h) + 0.5) * STRIDE
    zero = np.zeros((out_h, out_w))
    d = np.stack([px[None, :] - box[0] + zero, py[:, None] - box[1] + zero,
                  box[2] - px[None, :] + zero, box[3] - py[:, None] + zero])
    return np.log(np.maximum(d, 1e-3) / STRIDE)


def _logit(p):
    return math.log(p / (1 - p))


def test_iou_branch_loss_is_the_cross_entropy_against_the_boxes_iou():
    torch = pytest.importorskip("torch")
    from pipelines.detector.losses import iou_branch_loss

    def cells(*boxes):
        return torch.tensor(boxes, dtype=torch.float64).T.reshape(1, 4, 1, len(boxes))

    # half overlap: IoU 50 / 150 = 1/3; a logit of exactly 1/3 leaves the target's entropy
    pred, tgt = cells([0.0, 0.0, 10.0, 10.0]), cells([5.0, 0.0, 15.0, 10.0])
    one = torch.ones(1, 1, 1, dtype=torch.float64)
    logit = torch.full((1, 1, 1, 1), _logit(1 / 3), dtype=torch.float64)
    entropy = -(1 / 3 * math.log(1 / 3) + 2 / 3 * math.log(2 / 3))
    assert float(iou_branch_loss(logit, pred, tgt, one)) == pytest.approx(entropy, rel=1e-9)
    # a perfect box and a confident logit: no loss; a zero-weight cell does not count
    same = cells([0.0, 0.0, 10.0, 10.0], [0.0, 0.0, 1.0, 1.0])
    far = cells([0.0, 0.0, 10.0, 10.0], [50.0, 50.0, 60.0, 60.0])
    logits = torch.tensor([20.0, 20.0], dtype=torch.float64).reshape(1, 1, 1, 2)
    weight = torch.tensor([[[1.0, 0.0]]], dtype=torch.float64)
    assert float(iou_branch_loss(logits, same, far, weight)) == pytest.approx(0.0, abs=1e-8)
    # the IoU is a target only: no gradient reaches the predicted boxes
    pred = pred.clone().requires_grad_(True)
    logit = torch.zeros((1, 1, 1, 1), dtype=torch.float64, requires_grad=True)
    iou_branch_loss(logit, pred, tgt, one).backward()
    assert pred.grad is None or float(pred.grad.abs().sum()) == 0.0
    assert float(logit.grad.abs().sum()) > 0


def test_the_iou_branch_loss_is_least_where_the_branch_predicts_the_iou():
    """Free logits per cell minimised by the loss converge to the IoU of each cell's box."""
    torch = pytest.importorskip("torch")
    from pipelines.detector.losses import box_iou_giou, iou_branch_loss

    pred = torch.tensor([[0.0, 0.0, 10.0, 10.0], [2.0, 0.0, 12.0, 10.0], [0.0, 0.0, 10.0, 30.0]],
                        dtype=torch.float64).T.reshape(1, 4, 1, 3)
    tgt = torch.tensor([[0.0, 0.0, 10.0, 10.0]] * 3, dtype=torch.float64).T.reshape(1, 4, 1, 3)
    iou, _ = box_iou_giou(pred, tgt)
    assert np.allclose(iou.numpy().ravel(), [1.0, 80 / 120, 1 / 3])
    logits = torch.zeros((1, 1, 1, 3), dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([logits], lr=0.1)
    for _ in range(600):
        opt.zero_grad()
        iou_branch_loss(logits, pred, tgt, torch.ones(1, 1, 3, dtype=torch.float64)).backward()
        opt.step()
    q = torch.sigmoid(logits).detach().numpy().ravel()
    assert np.allclose(q[1:], [80 / 120, 1 / 3], atol=0.01) and q[0] > 0.97


def test_decode_ranks_equal_peaks_by_their_predicted_iou():
    h, w = 32, 64
    heat = np.full((2, h, w), -9.0)
    heat[0, 8, 10] = heat[0, 20, 45] = _logit(0.8)  # two steel peaks of the same probability
    iou = np.full((1, h, w), _logit(0.5))
    iou[0, 8, 10], iou[0, 20, 45] = _logit(0.2), _logit(0.9)
    box = np.array([20.0, 10.0, 220.0, 110.0])  # holds both peaks' cells
    out = {"heatmap": heat, "ltrb": _exact_ltrb(box, h, w), "iou": iou}
    boxes, classes, scores = decode_heads(out, 0.3)
    a = IOU_SCORE_POWER
    assert len(scores) == 2 and np.all(classes == 0)
    assert scores[0] == pytest.approx(0.8 ** (1 - a) * 0.9 ** a) and scores[1] == pytest.approx(0.8 ** (1 - a) * 0.2 ** a)
    assert np.allclose(boxes[0], box, atol=1e-6) and np.allclose(boxes[1], box, atol=1e-6)
    # without the branch the same peaks tie at their probability
    _, _, plain = decode_heads({"heatmap": heat, "ltrb": out["ltrb"]}, 0.3)
    assert np.allclose(plain, 0.8)
    # the threshold applies to the IoU-aware score: 0.8 ** .5 * 0.2 ** .5 = 0.4 is dropped at 0.5
    assert len(decode_heads(out, 0.5)[0]) == 1


def test_the_mirror_merge_averages_the_iou_logits_column_for_column():
    h, w = 4, 6
    rng = np.random.default_rng(0)
    out = {"heatmap": rng.normal(size=(2, h, w)), "ltrb": rng.normal(size=(4, h, w)), "iou": rng.normal(size=(1, h, w))}
    mirror = {k: v.copy() for k, v in out.items()}
    mirror["iou"] = rng.normal(size=(1, h, w))
    merged = merge_flipped(out, mirror)
    assert np.allclose(merged["iou"], 0.5 * (out["iou"] + mirror["iou"][..., ::-1]))


def test_numpy_forward_equals_torch_with_the_iou_branch_and_the_model_file_decodes(tmp_path):
    torch = pytest.importorskip("torch")
    from pipelines.detector.infer import detect_image
    from pipelines.detector.model_file import load_detector, save_detector
    from pipelines.detector.network import CenterNet
    from pipelines.detector.numpy_net import export_weights, forward

    torch.manual_seed(0)
    net = CenterNet(box_head="dense_iou").eval()
    x = np.random.default_rng(1).normal(size=(256, 64)).astype(np.float32)
    with torch.no_grad():
        ref = net(torch.from_numpy(x)[None, None])
    weights = export_weights(net.state_dict())
    out = forward(weights, x)
    assert set(out) == {"heatmap", "ltrb", "iou"} and out["iou"].shape == (1, 64, 16)
    for k in out:
        assert np.abs(out[k] - ref[k][0].numpy()).max() < 1e-4 * max(1.0, float(ref[k].abs().max()))
    path = save_detector(tmp_path / "m.npz", weights, {"classes": ["steel", "pipe"], "score_threshold": 0.0,
                                                       "box_head": "dense_iou"})
    model = load_detector(path)
    assert "iou.w" in model.weights
    det = detect_image(model, np.random.default_rng(2).integers(0, 255, (256, 90)).astype(np.uint8), 0.0, 5)
    assert len(det.boxes) == 5 and np.all(np.diff(det.scores) <= 0)


def test_a_short_training_with_the_iou_branch_runs_and_records_its_loss():
    """Forty steps on one synthetic hyperbola: the branch is trained (its loss recorded, finite)
    while the boxes' GIoU loss falls."""
    pytest.importorskip("torch")
    from dataclasses import replace

    from pipelines.config import DetectorConfig
    from pipelines.detector.pgpr import PgprImage
    from pipelines.detector.train import DetectorRun, ImageSource, train_detector

    img = np.full((256, 320), 128, np.uint8)
    xs = np.arange(90, 211)
    ys = (60 + np.sqrt(40.0 ** 2 + ((xs - 150) * 40 / 30) ** 2) - 40).round().astype(int)
    for x, y in zip(xs, ys):
        img[y - 1:y + 2, x] = 255
    box = np.array([[90.0, 58.0, 211.0, ys.max() + 2.0]])
    src = ImageSource([PgprImage(img, box, np.array([0]), "h", "sim")])
    cfg = replace(DetectorConfig(), box_head="dense_iou", batch_size=4, crop_width=256, eval_every=20,
                  capacity=0.5, width=16, width_scale=(1.0, 1.0))
    model, hist = train_detector(src, DetectorRun(cfg, steps=40, learning_rate=3e-3, seed=0))
    assert model.box_head == "dense_iou" and hasattr(model, "iou")
    assert all(np.isfinite(h["iou"]) and 0 < h["iou"] < 2 for h in hist)
    assert hist[-1]["giou"] < hist[0]["giou"]
    with pytest.raises(ValueError, match="dense_iou"):
        replace(DetectorConfig(), box_head="iou")
