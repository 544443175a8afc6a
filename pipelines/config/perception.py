"""The ``[detector]``, ``[roi]`` and ``[classifier]`` sections: the perception stages."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class DetectorConfig:
    """The train-detector stage (pipelines.detector.stage): a CenterNet pretrained on the wall
    family's simulations with randomised rendering, fine-tuned on P-GPR's train split, every
    choice (checkpoint, score threshold) made on P-GPR val; P-GPR test is never read.

    pretrain_steps / finetune_steps: optimiser steps of each phase; the real-only baseline
    trains for both together. batch_size, crop_width (columns, a multiple of 32),
    pretrain_lr / finetune_lr (Adam, cosine), eval_every (steps between validation scores),
    size_weight (of the L1 loss on log box size beside the centre heatmap's focal loss).
    real_fractions: also fine-tune on these fractions of the P-GPR train images (seeded
    subsets), to see how many real labels the pretraining saves. experiments: run the real-only
    and fewer-labels experiments too (False: pretrain and fine-tune only, the shipped model).
    pgpr_root: P-GPR ("" = $ACGPR_PGPR_ROOT or shared/datasets/p-gpr beside the checkout).
    threads: torch CPU threads (0 = torch's default). seed.
    """

    pretrain_steps: int = 1200
    finetune_steps: int = 1200
    batch_size: int = 12
    crop_width: int = 320
    pretrain_lr: float = 2e-3
    finetune_lr: float = 1e-3
    eval_every: int = 200
    size_weight: float = 1.0
    real_fractions: tuple[float, ...] = (0.25, 0.5)
    experiments: bool = True
    pgpr_root: str = ""
    threads: int = 0
    seed: int = 0


@dataclass(frozen=True)
class RoiConfig:
    """The build-roi stage: the grid searched to calibrate the detector on the training split.

    alphas: Renyi entropy orders tried; smooth_samples / smooth_traces: entropy-curve smoothing
    windows tried (samples / traces); gains: time-varying gains tried ("none", "power" = t/T,
    "power:P" = (t/T)^P, "exp" = +40 dB over the record, "exp:DB"); thresholds: which Otsu
    threshold bounds the run ("upper", the paper's, and/or "lower"); max_train_bscans: cap on
    training B-scans used for calibration (0 = all); seed: of that sample.
    refine, refine_mute, refine_onset, refine_before, refine_after, refine_lateral: the box
    refinement grid (``RoiDetectorConfig.refine``, ours), searched after the entropy grid with
    its best point on the same B-scans; "none" (the paper's box) competes.

    Why the default grid brackets these values: docs/experiments.md, "RoI calibration grid (2026-12-13)".
    """

    alphas: tuple[float, ...] = (0.5, 1.0)
    smooth_samples: tuple[int, ...] = (31, 61)
    smooth_traces: tuple[int, ...] = (9, 13)
    gains: tuple[str, ...] = ("power:2", "power:3")
    thresholds: tuple[str, ...] = ("upper",)
    max_train_bscans: int = 300
    seed: int = 0
    refine: tuple[str, ...] = ("none", "energy")
    refine_mute: tuple[float, ...] = (1.25, 1.5, 1.75)
    refine_onset: tuple[float, ...] = (0.1, 0.2, 0.3)
    refine_before: tuple[float, ...] = (1.0, 1.5)
    refine_after: tuple[float, ...] = (3.0, 4.0, 5.0)
    refine_lateral: tuple[float, ...] = (0.01, 0.02, 0.05)


@dataclass(frozen=True)
class ClassifierConfig:
    """The train-classifier stage (paper Table II; Adam lr 1e-3, batch 64).

    epochs: maximum epochs; patience: early-stopping epochs without validation improvement;
    crop_source: "detected" (the calibrated RoI detector's box, as the agent sees it) or
    "truth" (the ground-truth box); augment: random flips/shifts of training crops;
    shift_pixels: largest random shift (crop pixels, each axis) of the augmentation;
    dropout, hidden: the Table II network's dropout rate and dense width;
    threads: CPU threads torch uses while training (0 = torch's default; 1 is fastest for
    this small network on a shared 2-core machine: 0.6 s/epoch vs 4 s with 2 contended threads); seed;
    learning_curve: fractions (each in (0, 1)) of the training scenes on which the stage also
    trains and scores the same network, to show how accuracy grows with data (metrics.json
    ``learning_curve``; each costs about one more training of the B-scan crops alone; () skips it).
    survey_sites: survey sites laid out over the training scenes whose survey windows'
    RoI crops join the training crops (0: B-scan crops only; full W-trace windows of lines
    through the area's central square); then the val and test sites' windows (lines from a
    random start, as an agent's) select the epoch, fit the temperature and are scored
    (:mod:`pipelines.classifier.survey_windows`); survey_lines: lines per site;
    survey_stride: traces between the ends of successive val and test windows on a line.

    Crop representations tried: docs/experiments.md, "Classifier crops (2026-12-13)".
    """

    # epochs / patience chosen on the quick preset's val split: with 30 / 6 training stopped
    # near epoch 10 at chance level (val accuracy 0.33-0.38); the best val epochs were 35-85.
    epochs: int = 100
    batch_size: int = 64
    learning_rate: float = 1e-3
    patience: int = 25
    crop_source: str = "detected"
    augment: bool = True
    shift_pixels: int = 4
    dropout: float = 0.3
    hidden: int = 256
    threads: int = 1
    seed: int = 0
    learning_curve: tuple[float, ...] = (0.25, 0.5)
    survey_sites: int = 0
    survey_lines: int = 8
    survey_stride: int = 16

    def __post_init__(self):
        if self.crop_source not in ("detected", "truth"):
            raise ValueError(f"crop_source must be detected or truth (got '{self.crop_source}')")
        for name in ("epochs", "batch_size", "patience", "hidden"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1 (got {getattr(self, name)})")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate must be positive (got {self.learning_rate})")
        if not 0 <= self.dropout < 1:
            raise ValueError(f"dropout must be in [0, 1) (got {self.dropout})")
        if any(not 0 < f < 1 for f in self.learning_curve):
            raise ValueError(f"learning_curve fractions must lie in (0, 1) (got {list(self.learning_curve)})")
        if self.survey_sites < 0:
            raise ValueError(f"survey_sites must be >= 0 (got {self.survey_sites})")
        for name in ("survey_lines", "survey_stride"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1 (got {getattr(self, name)})")
        if not 0 <= self.shift_pixels < 32:  # half the 64-pixel crop
            raise ValueError(f"shift_pixels must be in [0, 32) (got {self.shift_pixels})")
