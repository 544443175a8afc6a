"""The ``[detector]``, ``[roi]`` and ``[classifier]`` sections: the perception stages."""

from __future__ import annotations

from dataclasses import dataclass


#: Box refinements of the RoI detector (``roi.refine``; :mod:`pipelines.roi.detector`).
REFINE_KINDS: tuple[str, ...] = ("none", "energy")
#: The refinement grid's fields of ``[roi]`` (each a list of values tried).
ROI_REFINE_FIELDS: tuple[str, ...] = ("refine_mute", "refine_onset", "refine_before", "refine_after", "refine_lateral")
#: The planes a classifier crop can hold (``classifier.channels``; :mod:`pipelines.classifier.crops`):
#: "shape", the box scaled to its own peak; "amplitude", its amplitudes relative to the direct wave.
CROP_PLANES: tuple[str, ...] = ("shape", "amplitude")
#: How a crop's 64 rows are taken from the box (``classifier.crop_rows``): "resize", the box's
#: samples resized into 64 rows; "stored", 64 consecutive stored samples from just above the box.
CROP_ROWS: tuple[str, ...] = ("resize", "stored")


def check_crop_layout(channels, crop_rows, where: str = "classifier") -> None:
    """ValueError naming ``where``.channels / ``where``.crop_rows unless ``channels`` is a
    non-empty tuple of distinct :data:`CROP_PLANES` names and ``crop_rows`` one of :data:`CROP_ROWS`."""
    if isinstance(channels, str) or not isinstance(channels, (tuple, list)):
        raise ValueError(f"{where}.channels: a list of plane names ({', '.join(CROP_PLANES)}), got {channels!r}")
    if not channels:
        raise ValueError(f"{where}.channels is empty: name at least one plane ({', '.join(CROP_PLANES)})")
    for name in channels:
        if name not in CROP_PLANES:
            raise ValueError(f"{where}.channels: unknown plane {name!r} (known: {', '.join(CROP_PLANES)})")
    if len(set(channels)) != len(channels):
        raise ValueError(f"{where}.channels: a plane is named twice ({', '.join(channels)})")
    if crop_rows not in CROP_ROWS:
        raise ValueError(f"{where}.crop_rows: one of {', '.join(CROP_ROWS)} (got {crop_rows!r})")


@dataclass(frozen=True)
class DetectorConfig:
    """The train-detector stage (pipelines.stages.train_detector): a CenterNet pretrained on the wall
    family's simulations with randomised rendering, fine-tuned on P-GPR's train split, every
    choice (checkpoint, score threshold) made on P-GPR val; P-GPR test is never read. Every
    hyperparameter of the training loop (:func:`pipelines.detector.train.train_detector`) is a
    field here; the loop's steps, learning rate and seed come per phase from the fields below."""

    pretrain_steps: int = 1200
    """optimiser steps of the pretraining on simulated walls; the real-only baseline trains for
    both phases' steps together"""
    finetune_steps: int = 1200
    """optimiser steps of the fine-tuning on P-GPR train"""
    batch_size: int = 12
    """training examples per optimiser step"""
    crop_width: int = 320
    """training window (columns, a multiple of 32, at least 64)"""
    pretrain_lr: float = 2e-3
    """pretraining learning rate (Adam, cosine to 2 % of it)"""
    finetune_lr: float = 1e-3
    """fine-tuning learning rate (Adam, cosine to 2 % of it)"""
    weight_decay: float = 1e-4
    """Adam's weight decay"""
    width_scale: tuple[float, float] = (0.8, 1.25)
    """(min, max) range of the random column rescaling of a training example"""
    eval_every: int = 200
    """optimiser steps between validation scores"""
    size_weight: float = 1.0
    """weight of the L1 loss on log box size beside the centre heatmap's focal loss"""
    offset_weight: float = 1.0
    """weight of the L1 loss on the centre offset"""
    max_seconds: float = 0.0
    """wall-clock cap of each training run (s; 0 = none)"""
    real_fractions: tuple[float, ...] = (0.25, 0.5)
    """also fine-tune on these fractions (each in (0, 1)) of the P-GPR train images (seeded
    subsets), to see how many real labels the pretraining saves"""
    experiments: bool = True
    """run the real-only and fewer-labels experiments too (False: pretrain and fine-tune only,
    the shipped model)"""
    pgpr_root: str = ""
    """the labelled images: P-GPR ("" = $ACGPR_PGPR_ROOT or shared/datasets/p-gpr beside the
    checkout) or any folder in its layout (``train/`` and ``val/``, each ``images/`` and ``labels/``
    of YOLO text rows, class 0 steel, 1 pipe), e.g. a user's own labels"""
    init_model: str = ""
    """a detector model file to start from ("shipped": the package's; "" = random weights, or the
    simulation pretraining): the fine-tuning of a trained model on new labels
    (pipelines.detector.warm_start); needs pretrain_steps = 0, experiments = false and the
    network fields (box_head, background_plane, capacity, width) equal to the file's"""
    replay_root: str = ""
    """a second labelled folder in P-GPR's layout whose train images are mixed into the training
    draws at ``replay_fraction`` ("" = none): what the starting model was trained on (P-GPR for
    the shipped model), so that a fine-tuning on new labels keeps what it could do"""
    replay_fraction: float = 0.5
    """the share of training draws taken from ``replay_root``'s train images"""
    threads: int = 0
    """torch CPU threads (0 = torch's default)"""
    seed: int = 0
    """seed of the pretraining; the fine-tuning uses seed + 1"""
    box_head: str = "centre"
    """"centre": CenterNet's size and offset at the centre cell; "dense": distances to the four
    sides learnt over a Gaussian area with a GIoU loss (pipelines.detector.dense); "dense_iou": the
    dense head with an IoU branch that learns how well each cell's box fits, which decoding
    multiplies into the score (pipelines.detector.targets.decode)"""
    giou_weight: float = 5.0
    """weight of the dense head's GIoU loss beside the heatmap's focal loss"""
    iou_weight: float = 1.0
    """weight of the IoU branch's binary cross-entropy (box_head "dense_iou")"""
    ema_decay: float = 0.0
    """decay of the exponential moving average of the weights that is scored and kept (0 = none;
    the decay ramps up as min(decay, (1 + step) / (10 + step)))"""
    background_plane: bool = False
    """give the network a second input plane, each row minus its median along the line"""
    capacity: float = 1.0
    """multiplier of the encoder's channels (1 = 16-32-64-96-128)"""
    width: int = 48
    """decoder channels"""
    mosaic_prob: float = 0.0
    """probability that a training example is two or three crops of different images side by side"""
    vertical_shift: float = 0.0
    """largest random shift of a training example in time (rows, either way; 0 = none)"""
    vertical_scale: tuple[float, float] = (1.0, 1.0)
    """(min, max) range of its random stretch in time"""
    copy_paste_prob: float = 0.0
    """probability that a training example gets one or two labelled hyperbolas of the real
    training lines pasted in where it holds no box (their rows' bands removed, edges tapered;
    pipelines.detector.augment.paste_donors)"""
    augment_off_fraction: float = 0.0
    """the last fraction of each run's steps trained without the mosaic, the vertical jitter and
    the copy-paste"""
    instrument_lines: int = 0
    """simulated rebar rows recorded by other instruments' profiles (1-2.6 GHz,
    pipelines.detector.instruments) mixed into the real training images (0: none); simulated
    once per stage directory and kept there"""
    instrument_fraction: float = 0.25
    """the share of training draws taken from those lines"""

    def __post_init__(self):
        if self.box_head not in ("centre", "dense", "dense_iou"):
            raise ValueError(f"detector.box_head must be 'centre', 'dense' or 'dense_iou' (got {self.box_head!r})")
        if not 0 <= self.ema_decay < 1:
            raise ValueError(f"detector.ema_decay must lie in [0, 1) (got {self.ema_decay})")
        if self.instrument_lines < 0 or not 0 <= self.instrument_fraction < 1:
            raise ValueError("detector.instrument_lines must be >= 0 and instrument_fraction in [0, 1)")
        if not all(0 <= v <= 1 for v in (self.mosaic_prob, self.copy_paste_prob, self.augment_off_fraction)):
            raise ValueError("detector.mosaic_prob, copy_paste_prob and augment_off_fraction must lie in [0, 1]")
        if not 0 < self.vertical_scale[0] <= self.vertical_scale[1] or self.capacity <= 0 or self.width < 1:
            raise ValueError("detector.vertical_scale must be 0 < min <= max; detector.capacity and width positive")
        for f in self.real_fractions:
            if not 0 < f < 1:
                raise ValueError(f"detector.real_fractions must lie in (0, 1) (got {f})")
        if self.crop_width % 32 or self.crop_width < 64:
            raise ValueError(f"detector.crop_width must be a multiple of 32, at least 64 (got {self.crop_width})")
        if not 0 <= self.replay_fraction < 1 or (
                self.replay_root and self.instrument_lines and self.replay_fraction + self.instrument_fraction >= 1):
            raise ValueError("detector.replay_fraction must lie in [0, 1), and with instrument lines "
                             "replay_fraction + instrument_fraction below 1")
        if self.init_model and (self.pretrain_steps or self.experiments):
            raise ValueError("detector.init_model fine-tunes a trained model: it needs detector.pretrain_steps = 0 "
                             "and detector.experiments = false")


@dataclass(frozen=True)
class RoiConfig:
    """The build-roi stage: the grid searched to calibrate the detector on the training split.
    Why the default grid brackets these values: docs/experiments.md, "RoI calibration grid
    (2026-12-13)"."""

    alphas: tuple[float, ...] = (0.5, 1.0)
    """Renyi entropy orders tried (each > 0)"""
    smooth_samples: tuple[int, ...] = (31, 61)
    """entropy-curve smoothing windows tried along time (samples)"""
    smooth_traces: tuple[int, ...] = (9, 13)
    """entropy-curve smoothing windows tried along the line (traces)"""
    gains: tuple[str, ...] = ("power:2", "power:3")
    """time-varying gains tried ("none", "power" = t/T, "power:P" = (t/T)^P, "exp" = +40 dB over
    the record, "exp:DB")"""
    thresholds: tuple[str, ...] = ("upper",)
    """which Otsu threshold bounds the run ("upper", the paper's, and/or "lower")"""
    max_train_bscans: int = 300
    """cap on training B-scans used for calibration (0 = all)"""
    seed: int = 0
    """seed of that sample of training B-scans"""
    refine: tuple[str, ...] = ("none", "energy")
    """box refinements tried (``RoiDetectorConfig.refine``, ours), searched after the entropy grid
    with its best point on the same B-scans; "none" (the paper's box) competes"""
    refine_mute: tuple[float, ...] = (1.25, 1.5, 1.75)
    """"energy" refinement grid: ``RoiDetectorConfig.refine_mute`` values tried"""
    refine_onset: tuple[float, ...] = (0.1, 0.2, 0.3)
    """"energy" refinement grid: ``refine_onset`` values tried (each in (0, 1])"""
    refine_before: tuple[float, ...] = (1.0, 1.5)
    """"energy" refinement grid: ``refine_before`` values tried (each >= 0)"""
    refine_after: tuple[float, ...] = (3.0, 4.0, 5.0)
    """"energy" refinement grid: ``refine_after`` values tried (each > 0)"""
    refine_lateral: tuple[float, ...] = (0.01, 0.02, 0.05)
    """"energy" refinement grid: ``refine_lateral`` values tried (each in [0, 1])"""

    def __post_init__(self):
        """The grid's own checks (:func:`pipelines.roi.calibrate.detector_grid` and
        :func:`~pipelines.roi.calibrate.refine_grid` repeat them for their callers); a gain
        spec is parsed against the dataset's record length by the stage."""
        for th in self.thresholds:
            if th not in ("upper", "lower"):
                raise ValueError(f"roi.thresholds: 'upper' or 'lower' (got {th!r})")
        for name in ("alphas", "smooth_samples", "smooth_traces", "gains", "thresholds"):
            if not getattr(self, name):
                raise ValueError(f"roi.{name} is empty: the calibration grid needs at least one value")
        for a in self.alphas:
            if not float(a) > 0:
                raise ValueError(f"roi.alphas: entropy orders must be > 0 (got {a})")
        for name in ("smooth_samples", "smooth_traces"):
            for w in getattr(self, name):
                if int(w) < 1:
                    raise ValueError(f"roi.{name}: windows must be >= 1 (got {w})")
        for k in self.refine:
            if k not in REFINE_KINDS:
                raise ValueError(f"roi.refine: one of {', '.join(REFINE_KINDS)} (got {k!r})")
        if not self.refine:
            raise ValueError("roi.refine is empty: list 'none' and/or 'energy'")
        if "energy" in self.refine:
            for name in ROI_REFINE_FIELDS:
                if not getattr(self, name):
                    raise ValueError(f"roi.{name} is empty")
            ok = {"refine_onset": lambda v: 0 < v <= 1, "refine_before": lambda v: v >= 0,
                  "refine_after": lambda v: v > 0, "refine_lateral": lambda v: 0 <= v <= 1}
            for name, good in ok.items():
                for v in getattr(self, name):
                    if not good(v):
                        raise ValueError(f"roi.{name} = {v!r}: an energy refinement needs 0 < onset <= 1, "
                                         "before >= 0, after > 0, 0 <= lateral <= 1")


@dataclass(frozen=True)
class ClassifierConfig:
    """The train-classifier stage (paper Table II; Adam lr 1e-3, batch 64). Crop representations
    tried: docs/experiments.md, "Classifier crops (2026-12-13)"."""

    epochs: int = 100
    """maximum epochs; with patience, chosen on the quick preset's val split: with 30 / 6
    training stopped near epoch 10 at chance level (val accuracy 0.33-0.38); the best val epochs
    were 35-85"""
    batch_size: int = 64
    """training crops per optimiser step"""
    learning_rate: float = 1e-3
    """Adam's learning rate"""
    patience: int = 25
    """early-stopping epochs without validation improvement (chosen with ``epochs``)"""
    crop_source: str = "detected"
    """"detected" (the calibrated RoI detector's box, as the agent sees it) or "truth" (the
    ground-truth box)"""
    augment: bool = True
    """random flips/shifts of training crops"""
    shift_pixels: int = 4
    """largest random shift (crop pixels, each axis) of the augmentation; below 32, half the
    64-pixel crop"""
    dropout: float = 0.3
    """the Table II network's dropout rate"""
    hidden: int = 256
    """the Table II network's dense width"""
    threads: int = 1
    """CPU threads torch uses while training (0 = torch's default; 1 is fastest for this small
    network on a shared 2-core machine: docs/experiments.md, "2026-12-22: timings moved out of
    code comments")"""
    seed: int = 0
    """seed of the training"""
    learning_curve: tuple[float, ...] = (0.25, 0.5)
    """fractions (each in (0, 1)) of the training scenes on which the stage also trains and
    scores the same network, to show how accuracy grows with data (metrics.json
    ``learning_curve``; each costs about one more training of the B-scan crops alone; () skips
    it)"""
    survey_sites: int = 0
    """survey sites laid out over the training scenes whose survey windows' RoI crops join the
    training crops (0: B-scan crops only; full W-trace windows of lines through the area's
    central square); then the val and test sites' windows (lines from a random start, as an
    agent's) select the epoch, fit the temperature and are scored
    (:mod:`pipelines.classifier.survey_windows`)"""
    survey_lines: int = 8
    """survey lines per site"""
    survey_stride: int = 16
    """traces between the ends of successive val and test windows on a line"""
    channels: tuple[str, ...] = ("shape",)
    """the planes of every crop, in this order (:data:`CROP_PLANES`; docs/design.md section 6):
    "shape" = the crop scaled to its own peak, x / (2 max|x|) + 0.5 (the paper's grayscale:
    polarity kept, strength lost); "amplitude" = the same crop's amplitudes a relative to the
    B-scan's direct wave (a = x / r, r the signed largest sample of the raw B-scan's DC-removed
    mean trace), 0.5 + 0.5 sign(a) max(0, 1 + 20 log10|a| / 100 dB): 1 = the direct wave's peak
    with its polarity (stronger is clipped there), 0 = that peak reversed, 0.5 = -100 dB or less.
    One plane gives (64, 64) crops, n planes (n, 64, 64); the survey observation's image shows
    the same planes"""
    crop_rows: str = "resize"
    """the crop's 64 rows (time): "resize" = the box's samples resized into 64 rows (cv2
    INTER_AREA); "stored" = 64 consecutive stored samples of the preprocessed B-scan, from 8
    samples above the box's top (``pipelines.classifier.crops.STORED_LEAD``; samples past the
    record's ends are no signal), so one row is one sample (0.18 ns at 5.6 samples per ns).
    The columns are the box's traces resized to 64 either way"""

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
        check_crop_layout(self.channels, self.crop_rows)
