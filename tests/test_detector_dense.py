"""The detector's dense box head, its GIoU loss, the new augmentations and the weight average
(issue #31 item 2), on cases whose answer is known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipelines.detector.augment import side_by_side, vertical_jitter
from pipelines.detector.dense import boxes_at, encode_dense_targets, merge_flipped_ltrb
from pipelines.detector.layout import STRIDE, input_planes, pad_planes
from pipelines.detector.targets import decode_heads


def _exact_ltrb(box, out_h, out_w):
    """The log distances (4, h, w) that give ``box`` at every cell (a perfect dense head)."""
    px = (np.arange(out_w) + 0.5) * STRIDE
    py = (np.arange(out_h) + 0.5) * STRIDE
    d = np.stack([px[None, :] - box[0] + 0 * py[:, None], py[:, None] - box[1] + 0 * px[None, :],
                  box[2] - px[None, :] + 0 * py[:, None], box[3] - py[:, None] + 0 * px[None, :]])
    return np.log(np.maximum(d, 1e-3) / STRIDE)


def test_dense_targets_cover_a_gaussian_area_inside_the_box_and_weigh_log_area():
    box = np.array([[40.0, 20.0, 120.0, 60.0]])  # 80 x 40 px: 20 x 10 cells
    t = encode_dense_targets(box, 32, 64)
    w = t["box_weight"]
    ys, xs = np.nonzero(w)
    px, py = (xs + 0.5) * STRIDE, (ys + 0.5) * STRIDE
    assert np.all((px > 40) & (px < 120) & (py > 20) & (py < 60))
    assert w[10, 20] == w.max()  # the centre cell (cx 80 px -> 20, cy 40 px -> 10) weighs most
    assert math.isclose(w.sum(), math.log1p(20 * 10), rel_tol=1e-5)
    assert np.all(t["box"][:, ys, xs] == box[0][:, None])
    # the area is narrower than the box (sigma 0.54 x w / 6 cells): the box's corner cells learn nothing
    assert w[5, 10] == 0 and w[14, 29] == 0


def test_dense_targets_give_a_shared_cell_to_the_smaller_box():
    big, small = [0.0, 0.0, 200.0, 100.0], [90.0, 40.0, 110.0, 60.0]
    t = encode_dense_targets(np.array([small, big]), 32, 64)  # order must not matter
    iy, ix = 12, 25  # pixel (102, 50): inside both
    assert t["box_weight"][iy, ix] > 0 and list(t["box"][:, iy, ix]) == small
    t2 = encode_dense_targets(np.array([big, small]), 32, 64)
    assert np.array_equal(t["box"], t2["box"]) and np.array_equal(t["box_weight"], t2["box_weight"])


def test_a_tiny_box_is_still_learnt_at_its_centre_cell():
    t = encode_dense_targets(np.array([[41.0, 41.0, 42.0, 42.0]]), 32, 32)
    assert np.count_nonzero(t["box_weight"]) == 1 and t["box_weight"][10, 10] > 0


def test_dense_decode_of_a_perfect_head_returns_the_box():
    box = np.array([37.0, 18.5, 141.0, 77.0])
    h, w = 64, 64
    heat = np.full((2, h, w), -9.0)
    heat[1, 12, 22] = 4.0  # one peak, class pipe
    out = {"heatmap": heat, "ltrb": _exact_ltrb(box, h, w)}
    boxes, classes, scores = decode_heads(out, 0.3)
    assert len(boxes) == 1 and classes[0] == 1 and scores[0] > 0.98
    assert np.allclose(boxes[0], box, atol=1e-6)
    assert np.allclose(boxes_at(out["ltrb"], np.array([5]), np.array([10]))[0], box, atol=1e-6)


def test_dense_flip_merge_of_an_image_and_its_mirror_gives_the_same_box():
    h, w, W = 16, 40, 160
    box = np.array([30.0, 10.0, 70.0, 50.0])
    mirrored = np.array([W - box[2], box[1], W - box[0], box[3]])
    merged = merge_flipped_ltrb(_exact_ltrb(box, h, w), _exact_ltrb(mirrored, h, w))
    assert np.allclose(boxes_at(merged, np.array([7]), np.array([12]))[0], box, atol=1e-6)


def test_giou_loss_on_known_pairs():
    torch = pytest.importorskip("torch")
    from pipelines.detector.losses import dense_boxes, giou_loss

    def cells(*boxes):
        return torch.tensor(boxes, dtype=torch.float64).T.reshape(1, 4, 1, len(boxes))

    one = torch.ones(1, 1, 1)
    same = cells([0.0, 0.0, 10.0, 10.0])
    assert float(giou_loss(same, same, one)) == pytest.approx(0.0, abs=1e-12)
    # disjoint unit boxes one apart: IoU 0, union 2, hull 3 -> GIoU -1/3, loss 4/3
    assert float(giou_loss(cells([0.0, 0.0, 1.0, 1.0]), cells([2.0, 0.0, 3.0, 1.0]), one)) == pytest.approx(4 / 3)
    # half overlap: inter 50, union 150, hull 150 -> loss 1 - 1/3
    assert float(giou_loss(cells([0.0, 0.0, 10.0, 10.0]), cells([5.0, 0.0, 15.0, 10.0]), one)) == pytest.approx(2 / 3)
    # weights: a zero-weight cell does not count
    two = cells([0.0, 0.0, 10.0, 10.0], [0.0, 0.0, 1.0, 1.0])
    tgt = cells([0.0, 0.0, 10.0, 10.0], [50.0, 50.0, 60.0, 60.0])
    assert float(giou_loss(two, tgt, torch.tensor([[[1.0, 0.0]]], dtype=torch.float64))) == pytest.approx(0.0)
    # dense_boxes is boxes_at in torch
    ltrb = np.random.default_rng(0).normal(size=(4, 3, 5))
    got = dense_boxes(torch.from_numpy(ltrb)[None])[0].numpy()
    iy, ix = np.divmod(np.arange(15), 5)
    assert np.allclose(got[:, iy, ix].T, boxes_at(ltrb, iy, ix))


def _hyperbola_image(width=320, apex=(150.0, 60.0), a=30.0, b=40.0):
    """A bright hyperbola (row = sqrt(y0^2 + ((x - x0) b / a)^2) ... ) on gray, with its box:
    the legs drawn while they stay within 60 columns of the apex."""
    img = np.full((256, width), 128, np.uint8)
    x0, y0 = apex
    xs = np.arange(width)
    ys = y0 + np.sqrt(b * b + ((xs - x0) * b / a) ** 2) - b
    on = np.abs(xs - x0) <= 60
    for x, y in zip(xs[on], ys[on]):
        img[int(round(y)) - 1:int(round(y)) + 2, x] = 255
    box = np.array([[x0 - 60, y0 - 2, x0 + 61, ys[on].max() + 2]])
    return img, box


def _bright_extent(img):
    rows, cols = np.nonzero(img > 200)
    return cols.min(), rows.min(), cols.max() + 1, rows.max() + 1


def test_vertical_jitter_keeps_the_box_on_the_hyperbola():
    img, box = _hyperbola_image()
    ref = np.array(_bright_extent(img), float)
    for shift, scale in ((12.0, 1.0), (-10.0, 1.1), (5.0, 0.9)):
        out, b = vertical_jitter(img, box, shift, scale)
        got = np.array(_bright_extent(out), float)
        assert out.shape == img.shape
        # the bright curve moved as the box did: rows map as y * scale + shift (to a pixel)
        assert abs(got[1] - (ref[1] * scale + shift)) <= 1.5 and abs(got[3] - (ref[3] * scale + shift)) <= 2.5
        assert b[0, 1] <= got[1] + 1 and b[0, 3] >= got[3] - 1 and b[0, 0] == box[0, 0]


def test_side_by_side_shifts_the_boxes_with_their_crops():
    a, ba = _hyperbola_image(160, (80.0, 60.0))
    b, bb = _hyperbola_image(96, (48.0, 100.0))
    img, boxes, classes = side_by_side([(a, ba, np.array([0])), (b, bb, np.array([1]))])
    assert img.shape == (256, 256) and list(classes) == [0, 1]
    assert np.allclose(boxes[1], bb[0] + [160, 0, 160, 0])
    right = img[:, 160:]
    assert np.array_equal(right, b)


def test_copy_paste_puts_the_donor_hyperbola_inside_its_new_box_and_leaves_its_bands_behind():
    """A hyperbola cut out of a line with bright horizontal bands, pasted into a line that has a
    box already: the pasted curve lies in the appended box (its own rows, new columns), nothing
    of the donor's bands comes along, and the old box is not covered."""
    from pipelines.detector.augment import donors_from, paste_donors

    src, box = _hyperbola_image(320, (150.0, 60.0))
    src[80:84] = 230  # a flat reflection across the donor's whole line, over its hyperbola's legs
    (d,) = donors_from(src, box, np.array([1]))
    assert d.row0 == int(box[0, 1]) - 6 and d.cls == 1 and d.patch.max() == 255 - 128
    assert np.abs(d.patch[80 - d.row0:84 - d.row0]).max() == 0  # the band is the rows' median: gone
    dst, old = _hyperbola_image(480, (80.0, 120.0))
    rng = np.random.default_rng(0)
    out, boxes, classes = paste_donors(dst, old, np.array([0]), [d], rng, n=1)
    assert len(boxes) == 2 and list(classes) == [0, 1] and np.allclose(boxes[0], old[0])
    nb = boxes[1]
    assert np.allclose(nb[[1, 3]], box[0, [1, 3]]) and np.isclose(nb[2] - nb[0], box[0, 2] - box[0, 0])
    diff = out.astype(float) - dst.astype(float)
    rows, cols = np.nonzero(diff > 60)  # the pasted curve
    assert len(cols) > 100
    assert cols.min() >= nb[0] - 1 and cols.max() <= nb[2] + 1 and rows.min() >= nb[1] - 1 and rows.max() <= nb[3] + 1
    assert np.abs(diff[:d.row0]).max() == 0 and np.abs(diff[80:84]).max() <= 1  # no band came along
    ix = max(0.0, min(nb[2], old[0, 2]) - max(nb[0], old[0, 0]))
    assert ix * (min(nb[3], old[0, 3]) - max(nb[1], old[0, 1])) <= 0.1 * (nb[2] - nb[0]) * (nb[3] - nb[1])
    same, sb, _ = paste_donors(dst, old, np.array([0]), [], rng, n=2)  # no donors: unchanged
    assert np.array_equal(same, dst) and np.allclose(sb, old)


def test_background_plane_removes_flat_reflections():
    img = np.full((256, 96), 128, np.uint8)
    img[40:44] = 220  # a flat reflection across the line
    img[100, 30] = 250  # one point
    planes = input_planes(img, True)
    assert planes.shape == (2, 256, 96)
    assert np.abs(planes[1, 40:44]).max() == 0 and planes[1, 100, 30] > 1.5
    padded = pad_planes(planes, 128)
    assert padded.shape == (2, 256, 128) and np.all(padded[1, :, 96:] == 0)
    assert np.all(padded[0, :, 96:] == np.median(planes[0]))


def test_numpy_forward_equals_torch_for_the_dense_head_with_two_planes(tmp_path):
    torch = pytest.importorskip("torch")
    from pipelines.detector.infer import detect_image
    from pipelines.detector.model_file import load_detector, save_detector
    from pipelines.detector.network import CenterNet
    from pipelines.detector.numpy_net import export_weights, forward

    torch.manual_seed(0)
    net = CenterNet(box_head="dense", in_channels=2, capacity=1.5)
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.5, 0.5)
            m.running_var.uniform_(0.5, 2.0)
    net.eval()
    x = np.random.default_rng(1).normal(size=(2, 256, 64)).astype(np.float32)
    with torch.no_grad():
        ref = net(torch.from_numpy(x)[None])
    weights = export_weights(net.state_dict())
    out = forward(weights, x)
    assert set(out) == {"heatmap", "ltrb"}
    for k in out:
        assert np.abs(out[k] - ref[k][0].numpy()).max() < 1e-4 * max(1.0, float(ref[k].abs().max()))
    path = save_detector(tmp_path / "m.npz", weights, {"classes": ["steel", "pipe"], "score_threshold": 0.0,
                                                       "box_head": "dense", "background_plane": True})
    model = load_detector(path)
    det = detect_image(model, np.random.default_rng(2).integers(0, 255, (256, 90)).astype(np.uint8), 0.0, 5)
    assert len(det.boxes) == 5
    with pytest.raises(Exception, match="box head"):
        bad = save_detector(tmp_path / "b.npz", weights, {"classes": ["steel", "pipe"], "score_threshold": 0.1,
                                                          "box_head": "corners"})
        load_detector(bad)


def test_weight_average_follows_the_decayed_mean():
    torch = pytest.importorskip("torch")
    from pipelines.detector.train import _ema_update

    a, b = torch.nn.Linear(1, 1), torch.nn.Linear(1, 1)
    with torch.no_grad():
        a.weight.fill_(0.0)
        b.weight.fill_(1.0)
    for _ in range(3):
        _ema_update(a, b, 0.5)
    assert float(a.weight.detach()) == pytest.approx(1 - 0.5 ** 3)


def test_a_short_dense_training_with_every_augmentation_learns(tmp_path):
    """Thirty steps on one synthetic hyperbola image: the dense loss falls and the exported model decodes."""
    pytest.importorskip("torch")
    from dataclasses import replace

    from pipelines.config import DetectorConfig
    from pipelines.detector.pgpr import PgprImage
    from pipelines.detector.train import DetectorRun, ImageSource, train_detector

    img, box = _hyperbola_image(320)
    src = ImageSource([PgprImage(img, box, np.array([0]), "h", "sim")])
    cfg = replace(DetectorConfig(), box_head="dense", ema_decay=0.9, mosaic_prob=0.5, vertical_shift=8,
                  vertical_scale=(0.9, 1.1), augment_off_fraction=0.3, background_plane=True, batch_size=4,
                  crop_width=128, eval_every=10, capacity=0.5, width=16)
    model, hist = train_detector(src, DetectorRun(cfg, steps=30, learning_rate=3e-3, seed=0))
    assert hist[-1]["giou"] < hist[0]["giou"] or hist[-1]["heatmap"] < hist[0]["heatmap"]
    assert model.stem[0].in_channels == 2 and model.box_head == "dense"


def test_a_training_example_with_copy_paste_holds_the_pasted_hyperbola_as_an_object():
    """With copy_paste_prob 1 the example's centre heatmap has one more object (a donor of the
    source's own labelled images); simulated sources give no donors."""
    from dataclasses import replace

    from pipelines.config import DetectorConfig
    from pipelines.detector.pgpr import PgprImage
    from pipelines.detector.train import ImageSource, MixedSource, SimSource, _example, source_donors

    img, box = _hyperbola_image(160, (80.0, 60.0))
    src = ImageSource([PgprImage(img, box, np.array([0]), "h", "sim")])
    fake_sim = SimSource([{"traces": np.zeros((4, 4)), "spacing": 1.0, "dt": 1.0, "boxes_m": np.zeros((0, 4)),
                           "classes": np.zeros(0)}])
    donors = source_donors(MixedSource([src, fake_sim], [1, 1]))
    assert len(donors) == 1 and donors[0].cls == 0
    counts = {}
    for p in (0.0, 1.0):
        cfg = replace(DetectorConfig(), box_head="dense", crop_width=480, width_scale=(1.0, 1.0), copy_paste_prob=p)
        _, t = _example(src, cfg, np.random.default_rng(1), 2, donors=donors)
        counts[p] = int((t["heatmap"] == 1.0).sum())
    assert counts[0.0] == 1 and counts[1.0] in (2, 3)  # one or two pasted, where the crop has room


def test_box_fusion_averages_what_the_runs_agree_on_and_discounts_the_rest():
    from pipelines.detector.boxes import fuse_boxes

    boxes = np.array([[10, 10, 50, 50], [12, 10, 52, 50], [100, 0, 120, 30], [11, 11, 49, 49]], float)
    classes = np.array([0, 0, 0, 1])
    scores = np.array([0.8, 0.4, 0.6, 0.9])
    b, c, s = fuse_boxes(boxes, classes, scores, n_runs=2)
    assert len(b) == 3  # the two steel boxes fuse; the pipe box of the same place stays apart
    k = int(np.flatnonzero((c == 0) & (b[:, 0] < 20))[0])
    assert np.allclose(b[k], (0.8 * boxes[0] + 0.4 * boxes[1]) / 1.2) and s[k] == pytest.approx(0.6)
    lone = int(np.flatnonzero(b[:, 0] == 100)[0])
    assert s[lone] == pytest.approx(0.3)
    assert list(s) == sorted(s, reverse=True)
    e = fuse_boxes(np.zeros((0, 4)), np.zeros(0, int), np.zeros(0), 3)
    assert e[0].shape == (0, 4)


PGPR_IMAGE = __import__("pathlib").Path(__file__).parent / "data" / "pgpr" / "IECAS_0090.png"


def test_one_real_b_scan_at_three_column_scales_is_found_at_each(tmp_path):
    """IECAS_0090 squeezed to 0.4 x and stretched to 2.5 x its columns, as a picture with no header:
    `acgpr detect --column-scale auto` picks the scale itself and finds
    at least half the labelled hyperbolas at each, boxes in the picture's own pixels."""
    import cv2
    import json

    from cli import run_cli
    from pipelines.detector.boxes import iou_matrix
    from pipelines.detector.pgpr import read_labels

    gray = cv2.imread(str(PGPR_IMAGE), cv2.IMREAD_GRAYSCALE)
    truth, _ = read_labels(PGPR_IMAGE.with_suffix(".txt"), gray.shape[1], gray.shape[0])
    found_at = {}
    for factor in (0.4, 1.0, 2.5):
        cols = int(round(gray.shape[1] * factor))
        path = tmp_path / f"x{factor}.png"
        cv2.imwrite(str(path), cv2.resize(gray, (cols, gray.shape[0]), interpolation=cv2.INTER_LINEAR))
        r = run_cli("detect", str(path), "--json", "--no-overlay", "--column-scale", "auto")
        assert r.returncode == 0, r.stderr
        (res,) = json.loads(r.stdout)["results"]
        boxes = np.array([[b["x0"], b["y0"], b["x1"], b["y1"]] for b in res["boxes"]]).reshape(-1, 4)
        t = truth * [factor, 1, factor, 1]
        found_at[factor] = ((iou_matrix(t, boxes) >= 0.3).any(axis=1).mean() if len(boxes) else 0.0,
                            res["column_scale"])
    for factor, (found, chosen) in found_at.items():
        assert found >= 0.5, found_at
        assert abs(np.log(chosen * factor)) < np.log(1.8), found_at  # the search undid the resampling
    r = run_cli("detect", str(PGPR_IMAGE), "--column-scale", "fast", "--no-overlay")
    assert r.returncode == 2 and "--column-scale must be 'auto' or a factor" in r.stderr


def test_fusing_a_scale_with_itself_gives_the_single_detection_back():
    import cv2

    from pipelines.detector.infer import detect_image
    from pipelines.detector.model_file import load_detector

    model = load_detector()
    gray = cv2.imread(str(PGPR_IMAGE), cv2.IMREAD_GRAYSCALE)
    one = detect_image(model, gray, column_scales=(1.0,))
    two = detect_image(model, gray, column_scales=(1.0, 1.0))
    assert len(one.boxes) and np.allclose(two.boxes, one.boxes) and np.allclose(two.scores, one.scores)
    wide = detect_image(model, gray, column_scales=(0.8, 1.25))  # boxes come back in the input's columns
    assert len(wide.boxes) and wide.boxes[:, 2].max() <= gray.shape[1] + 1e-6


def test_detect_cli_fuses_the_test_time_scales_it_is_given(tmp_path):
    """`acgpr detect --tta-scales 0.8,1,1.25` reports the library's fused multi-scale detection
    of the picture (boxes on IECAS_0090's labelled hyperbolas) and names the factors; a bad
    list gets one error naming the option."""
    import cv2
    import json

    from cli import run_cli
    from pipelines.detector.boxes import iou_matrix
    from pipelines.detector.infer import detect_image
    from pipelines.detector.model_file import load_detector
    from pipelines.detector.pgpr import read_labels

    r = run_cli("detect", str(PGPR_IMAGE), "--json", "--no-overlay", "--tta-scales", "0.8,1,1.25")
    assert r.returncode == 0, r.stderr
    (res,) = json.loads(r.stdout)["results"]
    assert res["tta_scales"] == [0.8, 1.0, 1.25]
    got = np.array([[b["x0"], b["y0"], b["x1"], b["y1"]] for b in res["boxes"]]).reshape(-1, 4)
    gray = cv2.imread(str(PGPR_IMAGE), cv2.IMREAD_GRAYSCALE)
    lib = detect_image(load_detector(), gray, column_scales=(0.8, 1.0, 1.25))
    assert got.shape == lib.boxes.shape and np.allclose(got, lib.boxes, atol=1e-6)
    truth, _ = read_labels(PGPR_IMAGE.with_suffix(".txt"), gray.shape[1], gray.shape[0])
    assert (iou_matrix(truth, got) >= 0.5).any(axis=1).sum() >= 4
    # the shipped model's default path is these scales; "1" runs one detection; a file without the key, one
    (default,) = json.loads(run_cli("detect", str(PGPR_IMAGE), "--json", "--no-overlay").stdout)["results"]
    assert default["tta_scales"] == [0.8, 1.0, 1.25] and default["boxes"] == res["boxes"]
    (single,) = json.loads(run_cli("detect", str(PGPR_IMAGE), "--json", "--no-overlay", "--tta-scales", "1").stdout)[
        "results"]
    one = detect_image(load_detector(), gray, column_scales=(1.0,))
    assert single["tta_scales"] == [1.0] and len(single["boxes"]) == len(one.boxes)
    from pipelines.detector.model_file import DetectorModel

    bare = load_detector()
    bare = DetectorModel(bare.weights, {k: v for k, v in bare.meta.items() if k != "column_scales"})
    assert np.allclose(detect_image(bare, gray).boxes, one.boxes)
    bad = run_cli("detect", str(PGPR_IMAGE), "--no-overlay", "--tta-scales", "0.8,x")
    assert bad.returncode == 2 and "--tta-scales must be comma-separated factors" in bad.stderr


def test_the_scale_search_takes_the_middle_of_a_plateau_over_a_lone_peak():
    from pipelines.detector.infer import AUTO_MARGIN, AUTO_SCALES, pick_column_scale

    grid = AUTO_SCALES  # 0.25 ... 4, 1 in the middle
    assert grid[4] == 1.0
    # a plateau over 0.25-0.5 beats a lone spike at 4 that scores higher alone
    r = np.array([0.80, 0.82, 0.80, 0.40, 0.30, 0.30, 0.30, 0.30, 0.90])
    assert pick_column_scale(grid, r) == grid[1]
    # a flat rating everywhere, or one that beats 1 by less than the margin, keeps 1
    assert pick_column_scale(grid, np.full(9, 0.5)) == 1.0
    r = np.full(9, 0.5)
    r[6] = 0.5 + 2 * AUTO_MARGIN * 0.9  # smoothed: 0.5 + 0.9 margin at 2, 0.5 at 1
    assert pick_column_scale(grid, r) == 1.0
    r[6] = 0.5 + 2.2 * AUTO_MARGIN
    assert pick_column_scale(grid, r) == grid[6]
    # the ends repeat: a rising edge at the grid's end picks the end
    assert pick_column_scale(grid, np.linspace(0.1, 0.9, 9)) == grid[-1]
