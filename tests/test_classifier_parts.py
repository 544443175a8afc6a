"""The Table II CNN, the rewards and the crops on cases with known answers."""

import numpy as np
import pytest
import torch

from pipelines.classifier import MaterialCNN, confidence_reward, entropy_reward_literal, roi_crop


def test_table_ii_shapes():
    net = MaterialCNN()
    assert net.features(torch.zeros(2, 1, 64, 64)).shape == (2, 1024)  # the paper's flatten size
    assert net(torch.zeros(5, 1, 64, 64)).shape == (5, 3)
    p = net.probabilities(torch.rand(4, 1, 64, 64))
    torch.testing.assert_close(p.sum(1), torch.ones(4))


def test_confidence_reward_bounds_and_literal_form():
    uniform, certain = np.full(3, 1 / 3), np.array([1.0, 0.0, 0.0])
    assert confidence_reward(uniform) == pytest.approx(0.0, abs=1e-12)
    assert confidence_reward(certain) == pytest.approx(np.log(3))
    assert entropy_reward_literal(uniform) == pytest.approx(np.log(3))
    assert entropy_reward_literal(certain) == pytest.approx(0.0)
    p = np.array([[0.7, 0.2, 0.1], [0.4, 0.3, 0.3]])
    np.testing.assert_allclose(confidence_reward(p) + entropy_reward_literal(p), np.log(3))
    assert confidence_reward(p)[0] > confidence_reward(p)[1]  # more confident, more reward


def test_crop_resizes_the_box_and_keeps_polarity():
    b = np.zeros((40, 200), dtype=np.float32)
    b[10:20, 50:90] = 1.0
    b[10:20, 90:130] = -1.0
    crop = roi_crop(b, (10, 50, 20, 130))
    assert crop.shape == (64, 64)
    assert crop[:30].mean() == pytest.approx(1.0, abs=0.02)  # positive half on top (time down)
    assert crop[34:].mean() == pytest.approx(0.0, abs=0.02)
    with pytest.raises(ValueError, match="outside"):
        roi_crop(b, (0, 0, 50, 10))


def test_cnn_learns_a_separable_pattern():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    x = rng.normal(0.5, 0.05, size=(256, 1, 64, 64)).astype(np.float32)
    y = rng.integers(0, 2, size=256)
    x[y == 1, :, 20:40, 20:40] += 0.3
    net = MaterialCNN(n_classes=2)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    xt, yt = torch.from_numpy(x), torch.from_numpy(y)
    for _ in range(60):
        idx = torch.randint(0, 256, (64,))
        loss = torch.nn.functional.cross_entropy(net(xt[idx]), yt[idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
    acc = (net.probabilities(xt).argmax(1) == yt).float().mean().item()
    assert acc > 0.95


def test_multi_plane_input_and_the_5d_form_of_one_crop():
    torch.manual_seed(0)
    net = MaterialCNN(in_channels=2).eval()
    x = torch.rand(3, 2, 64, 64)
    assert net(x).shape == (3, 3)
    # crop[None, None] of a (2, 64, 64) crop, as one-plane callers write it, is the same input
    torch.testing.assert_close(net(x[:1][:, None]), net(x[:1]))
    one = MaterialCNN().eval()
    torch.testing.assert_close(one(x[:, 0]), one(x[:, :1]))  # (B, H, W) is (B, 1, H, W)


def test_augment_moves_every_plane_together():
    from pipelines.classifier.train import as_batch, augment_batch

    x = np.full((4, 2, 8, 8), 0.5, dtype=np.float32)
    x[:, 0, 2, 3] = 1.0
    x[:, 1, 2, 3] = 0.0
    out = augment_batch(x, np.random.default_rng(0), 2)
    for i in range(4):
        hot = np.argwhere(out[i, 0] == 1.0)
        cold = np.argwhere(out[i, 1] == 0.0)
        assert len(hot) == 1 and np.array_equal(hot, cold)
    assert as_batch(x).shape == (4, 2, 8, 8) and as_batch(x[:, 0]).shape == (4, 1, 8, 8)


def test_crop_features_known_answer():
    from pipelines.classifier.separability import FEATURES, crop_features

    n_tr, n_s = 10, 200
    raw = np.zeros((n_tr, n_s))
    raw[:, 20] = 4.0        # direct wave: +4 at sample 20 in every trace
    prepared = np.zeros((n_tr, n_s))
    prepared[5, 100] = -2.0  # the echo: the largest sample has the sign opposite to the direct wave
    prepared[5, 104] = 1.0
    f = dict(zip(FEATURES, crop_features(raw, prepared, (0, 80, 10, 140))))
    raw_dc = raw - raw.mean(axis=1, keepdims=True)
    ref = abs(raw_dc.mean(axis=0)).max()
    assert f["log_peak"] == pytest.approx(np.log10(2.0 / ref))
    assert f["polarity"] == -1.0
    assert f["lobe_ratio"] == pytest.approx(-2.0)
    assert f["onset"] == pytest.approx(80 / 200) and f["height"] == pytest.approx(60 / 200)
    assert f["peak_to_rms"] == pytest.approx(2.0 / np.sqrt(5.0 / 600))


def test_logistic_regression_separates_separable_features():
    from pipelines.classifier.separability import fit_logistic, predict_logistic

    rng = np.random.default_rng(0)
    x = rng.normal(size=(300, 3))
    y = np.digitize(x[:, 0], [-0.5, 0.5])  # three classes along feature 0
    model = fit_logistic(x, y, 3, l2=1e-4, iters=2000)
    p = predict_logistic(model, x)
    assert p.shape == (300, 3) and np.allclose(p.sum(1), 1.0)
    assert (p.argmax(1) == y).mean() > 0.95


def test_trivial_classifier_baselines_known_answers():
    from pipelines.classifier.baselines import baseline_metrics
    from pipelines.classifier.data import CLASSES, CropSet

    def crops(labels, amp, pol, onset):
        n = len(labels)
        meta = {"crop_log_peak": np.asarray(amp, float), "crop_polarity": np.asarray(pol, float),
                "crop_onset": np.asarray(onset, float)}
        return CropSet(np.zeros((n, 4, 4), np.float32), np.asarray(labels, np.int64), meta)

    rng = np.random.default_rng(1)
    y = np.repeat([0, 1, 2], 60)  # metal, pvc, concrete
    pol = np.where(y == 0, -1.0, 1.0)  # metal flips the polarity
    amp = np.where(y == 1, 0.0, -1.0) + 0.05 * rng.normal(size=y.size)  # PVC brighter than concrete
    train = crops(y, amp, pol, rng.uniform(size=y.size))
    test_y = np.array([0, 0, 0, 1, 2])
    test = crops(test_y, [-1, -1, -1, 0, -1], [-1, -1, -1, 1, 1], [0.5] * 5)
    out = baseline_metrics(train, test)
    assert out["majority"]["class"] == CLASSES[0] and out["majority"]["accuracy"] == pytest.approx(0.6)
    assert out["majority"]["binary_class"] == "non-metal"  # 120 non-metal vs 60 metal training crops
    assert out["majority"]["metal_vs_nonmetal_accuracy"] == pytest.approx(0.4)
    assert out["majority"]["pvc_vs_concrete_accuracy"] == pytest.approx(0.5)
    assert out["physical_logistic"]["accuracy"] == 1.0
    assert out["physical_logistic"]["pvc_vs_concrete_accuracy"] == 1.0


def test_reflection_coefficients_known_answers():
    from pipelines.classifier.contrast import pvc_concrete_gap, reflection_coefficient, top_echo_coefficient

    assert reflection_coefficient(9.0, 4.0) == pytest.approx(0.2)  # (3 - 2) / (3 + 2)
    assert reflection_coefficient(4.0, 9.0) == pytest.approx(-0.2)
    assert reflection_coefficient(5.0, 5.0) == 0.0
    soil = np.array([2.0, 9.0, 16.0])
    assert np.all(top_echo_coefficient("metal", "water", soil) == -1.0)
    water = top_echo_coefficient("pvc", "water", soil)
    assert water[1] == pytest.approx((3 - np.sqrt(80)) / (3 + np.sqrt(80))) and np.all(water < 0)
    assert np.all(top_echo_coefficient("concrete", "air", soil) > 0)
    solid = top_echo_coefficient("pvc", "solid", soil)
    assert solid[0] < 0 < solid[1]  # PVC takes metal's polarity in soil below eps_r 4
    assert pvc_concrete_gap(9.0) == pytest.approx(0.2 - (3 - np.sqrt(4.94)) / (3 + np.sqrt(4.94)))
    with pytest.raises(ValueError, match="unknown pipe material 'wood'"):
        top_echo_coefficient("wood", "solid", soil)
    with pytest.raises(ValueError, match="unknown pipe fill 'oil'"):
        top_echo_coefficient("pvc", "oil", soil)


def test_soil_bands_table_and_amplitude_overlap():
    from pipelines.classifier.contrast import SOIL_BANDS, amplitude_overlap, contrast_table, soil_bands

    assert soil_bands(np.array([3.0, 4.5, 6.0, 20.0, np.nan])).tolist() == [0, 1, 2, 3, -1]
    assert len(SOIL_BANDS) == 4
    table = contrast_table(np.array([3.0, 3.0, 16.0, np.nan]), np.array(["dry", "dry", "wet", "wet"]))
    assert table["all"]["n"] == 3 and table["wet"]["n"] == 1
    assert table["dry"]["share_metal_polarity"]["pvc_solid"] == 1.0  # eps 3 < 4
    assert table["wet"]["share_metal_polarity"]["pvc_solid"] == 0.0
    assert table["wet"]["median_R"]["pvc_solid"] == pytest.approx(2 / 6)  # (4 - 2) / (4 + 2)
    assert table["all"]["share_metal_polarity"]["water_fill"] == 1.0  # eps_r 80 above any soil
    assert table["all"]["share_metal_polarity"]["air_fill"] == 0.0
    metal = np.linspace(0.0, 1.0, 101)  # p10 = 0.1, p90 = 0.9
    water = np.array([0.5, 0.95, 2.0, -1.0])
    lp = np.concatenate([metal, water])
    is_metal = np.r_[np.ones(101, bool), np.zeros(4, bool)]
    fill = np.array(["solid"] * 101 + ["water"] * 4)
    out = amplitude_overlap(lp, is_metal, fill)
    assert out["metal"]["log_peak_p10_p50_p90"] == pytest.approx([0.1, 0.5, 0.9])
    assert out["non-metal, water"]["share_inside_metal_range"] == 0.25 and out["non-metal, water"]["n"] == 4


def test_soil_permittivity_from_the_truth_travel_time():
    from pipelines.classifier.data import soil_permittivity
    from pipelines.physics.constants import C0

    gap, depth, eps = 0.06, 0.3, 9.0
    tau = gap / C0 + depth * np.sqrt(eps) / C0
    truth = {"depth_below_antenna": gap + depth, "velocity": (gap + depth) / tau}
    assert soil_permittivity(truth, depth) == pytest.approx(eps)
    assert np.isnan(soil_permittivity({}, depth))


def test_scene_subset_keeps_whole_scenes_of_every_material():
    from pipelines.classifier.data import CropSet
    from pipelines.stages.train_classifier import scene_subset

    scene = np.repeat(np.arange(12), 3)  # 12 scenes x 3 frequencies
    labels = (scene // 4).astype(np.int64)  # 4 scenes per material
    crops = CropSet(np.zeros((36, 64, 64), np.float32), labels, {"scene_id": scene})
    keep = scene_subset(crops, 0.5, seed=0)
    kept = np.unique(scene[keep])
    assert len(kept) == 6 and all(np.sum(kept // 4 == c) == 2 for c in range(3))
    assert np.array_equal(keep, np.isin(scene, kept))  # all frequencies of a kept scene
    assert scene_subset(crops, 0.01, seed=0).sum() == 9  # at least one scene per material
