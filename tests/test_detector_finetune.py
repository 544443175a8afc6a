"""Fine-tuning a trained detector model file on new labels (``detector.init_model``, the
``finetune`` preset): the rebuilt network computes what the file computes, training moves it
from there, and bad settings get one error naming them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from cli import run_cli

from pipelines.config import resolve_config
from pipelines.detector.layout import input_planes
from pipelines.detector.model_file import load_detector
from pipelines.detector.numpy_net import export_weights, forward
from pipelines.detector.warm_start import FrozenNorm, architecture_of, model_from_file
from test_detector import _one_image_pgpr_root


def _image(seed: int = 0, width: int = 320) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (256, width)).astype(np.uint8)


def test_the_rebuilt_network_computes_what_the_model_file_computes_in_either_mode():
    """The shipped model rebuilt for torch: train-mode and eval-mode outputs equal the numpy
    inference's to float32 round-off, and exporting it gives back the file's weights exactly."""
    shipped = load_detector()
    net = model_from_file(shipped)
    x = input_planes(_image())
    ref = forward(shipped.weights, x)
    for mode in (True, False):
        net.train(mode)
        with torch.no_grad():
            out = net(torch.from_numpy(x)[None])
        for k, v in ref.items():
            assert np.abs(out[k][0].numpy() - v).max() <= 1e-5 * max(1.0, np.abs(v).max()), (mode, k)
    back = export_weights(net.state_dict())
    assert set(back) == set(shipped.weights)
    assert all(np.array_equal(back[k], shipped.weights[k]) for k in back)


def test_a_training_step_moves_convolutions_and_shifts_but_no_normalisation_statistics():
    """One Adam step on a random target changes the convolutions and the frozen norms' shifts;
    their scale and statistics stay 1, 0 and 1 - eps (there are no batch statistics to learn)."""
    net = model_from_file(load_detector())
    norms = [m for m in net.modules() if isinstance(m, FrozenNorm)]
    assert len(norms) == 11 and not any(isinstance(m, torch.nn.BatchNorm2d) for m in net.modules())
    before = {k: v.clone() for k, v in net.state_dict().items()}
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    net.train()
    x = torch.from_numpy(np.stack([input_planes(_image(s)) for s in (1, 2)]))
    loss = net(x)["heatmap"].sigmoid().mean()
    opt.zero_grad()
    loss.backward()
    opt.step()
    after = net.state_dict()
    assert not torch.equal(after["stem.0.weight"], before["stem.0.weight"])
    assert not torch.equal(after["stem.1.bias"], before["stem.1.bias"])
    for k in after:
        if k.endswith(("1.weight", "running_mean", "running_var")) and "lat" not in k and "heatmap" not in k:
            assert torch.equal(after[k], before[k]), k


def test_the_finetune_preset_matches_the_shipped_model_network():
    """The preset's network fields are the shipped file's (a new shipped head needs the preset to
    follow, or every fine-tuning would be refused)."""
    dcfg = resolve_config("finetune").detector
    arch = architecture_of(load_detector())
    assert dcfg.init_model == "shipped" and dcfg.pretrain_steps == 0 and not dcfg.experiments
    assert (dcfg.box_head, dcfg.background_plane, dcfg.capacity, dcfg.width) == (
        arch.box_head, arch.background_plane, arch.capacity, arch.width)
    assert dcfg.max_seconds <= 20 * 60


def _finetune_args(data: Path, root: Path, *extra: str) -> tuple[str, ...]:
    return ("train-detector", "--preset", "finetune", "--run", "ft", "--data-dir", str(data), "--no-progress",
            "--set", "detector.finetune_steps=2", "--set", "detector.eval_every=1", "--set", "detector.batch_size=2",
            "--set", f"detector.pgpr_root={root}", *extra)


def test_fine_tuning_through_the_cli_starts_from_the_shipped_weights(tmp_path):
    """``acgpr train-detector --preset finetune`` on a one-image labelled folder: at a learning
    rate of 1e-9 two steps leave the shipped weights where they were (so the start was the
    shipped model, not random weights); metrics and card say what was fine-tuned on what."""
    root = _one_image_pgpr_root(tmp_path / "mine")
    r = run_cli(*_finetune_args(tmp_path / "data", root, "--set", "detector.finetune_lr=1e-9"))
    assert r.returncode == 0, r.stderr[-2000:]
    out = tmp_path / "data" / "ft" / "detector"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["shipped"] == "fine_tuned" and set(metrics["experiments"]) == {"fine_tuned", "entropy"}
    tuned, shipped = load_detector(out / "model.npz"), load_detector()
    for k, w in shipped.weights.items():
        assert np.abs(tuned.weights[k] - w).max() <= 1e-4 * max(1.0, np.abs(w).max()), k
    card = (out / "model_card.md").read_text()
    assert "fine-tuned on `" in card.splitlines()[0] and "Starting point" in card and "2 steps" in card
    assert tuned.meta["training"]["init_model"] == "shipped"
    assert json.loads((out / "manifest.json").read_text())["inputs"]["init_model"]


def test_fine_tuning_can_replay_what_the_start_was_trained_on(tmp_path):
    """``detector.replay_root``: a second labelled folder's train images mixed into the draws;
    the card and the model's meta say how many and at what share, the manifest hashes the folder."""
    root = _one_image_pgpr_root(tmp_path / "mine")
    replay = _one_image_pgpr_root(tmp_path / "theirs")
    r = run_cli(*_finetune_args(tmp_path / "data", root, "--set", f"detector.replay_root={replay}",
                                "--set", "detector.replay_fraction=0.4"))
    assert r.returncode == 0, r.stderr[-2000:]
    out = tmp_path / "data" / "ft" / "detector"
    meta = load_detector(out / "model.npz").meta["training"]
    assert meta["replay_images"] == 1 and meta["replay_fraction"] == 0.4
    assert "Replayed: 1 train images of `" in (out / "model_card.md").read_text()
    assert "replay_train_val" in json.loads((out / "manifest.json").read_text())["inputs"]


@pytest.mark.parametrize("extra, words", [
    (("--set", "detector.box_head=centre"), "detector.box_head = 'centre', the file {head!r}"),
    (("--set", "detector.experiments=true"), "detector.init_model fine-tunes a trained model"),
    (("--set", "detector.init_model=nowhere/model.npz"), "nowhere/model.npz: no such detector model file"),
    (("--set", "detector.replay_root=nowhere"), "nowhere: detector.replay_root is not a folder"),
    (("--set", "detector.replay_fraction=1.0"), "detector.replay_fraction must lie in [0, 1)"),
])
def test_bad_fine_tuning_settings_get_one_error_naming_them(tmp_path, extra, words):
    root = _one_image_pgpr_root(tmp_path / "mine")
    r = run_cli(*_finetune_args(tmp_path / "data", root, *extra))
    words = words.format(head=architecture_of(load_detector()).box_head)
    assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr, r.stderr[-1500:]
    assert not (tmp_path / "data" / "ft" / "detector" / "model.npz").exists()


def test_a_labelled_folder_written_in_pgpr_layout_reads_back(tmp_path):
    """``save_split`` then ``load_split``: the same pixels, classes and boxes (to the 6 decimals of
    the YOLO rows); an image without boxes gets an empty label file."""
    from pipelines.detector.pgpr import PgprImage, load_split, save_split

    boxes = np.array([[10.0, 20.5, 60.0, 90.0], [100.25, 5.0, 180.0, 40.0]])
    ims = [PgprImage(_image(3, 300), boxes, np.array([0, 1]), "line_a", "X"),
           PgprImage(_image(4, 200), np.zeros((0, 4)), np.zeros(0, dtype=np.int64), "line_b", "X")]
    save_split(tmp_path, "train", ims)
    back = load_split(tmp_path, "train")
    assert [b.name for b in back] == ["line_a", "line_b"]
    assert np.array_equal(back[0].image, ims[0].image) and back[0].classes.tolist() == [0, 1]
    assert np.abs(back[0].boxes - boxes).max() < 1e-3 and len(back[1].boxes) == 0
    assert (tmp_path / "train" / "labels" / "line_b.txt").read_text() == ""
