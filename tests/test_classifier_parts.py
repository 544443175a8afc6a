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
