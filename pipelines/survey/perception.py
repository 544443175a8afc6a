"""The survey platform's perceptor: RoI detector + material classifier on the current line.

:class:`Perception` bundles what the survey environment needs to turn a line's B-scan
(n_traces, n_samples) into the paper's two sub-rewards: the calibrated Renyi/Otsu detector
(``build-roi``: config and the r_i weights a, b), the trained :class:`MaterialCNN`
(``train-classifier``) and the preprocessing both were built with. A run's perceptor is
loaded by :func:`pipelines.stages.upstream.load_perception`; build one by hand or inject a
stand-in (tests: :meth:`Perception.untrained`, or any ``classifier`` callable crop (64, 64)
(or (n_planes, 64, 64), :attr:`Perception.crop_spec`) -> probabilities).
"""

from __future__ import annotations

from dataclasses import dataclass
import numpy as np

from pipelines.roi.detector import RoiDetectorConfig, RoiResult, detect_roi, roi_reward
from pipelines.vocabulary import CLASSES

__all__ = ["Percept", "Perception", "CLASSES"]



@dataclass(frozen=True, eq=False)
class Percept:
    """What the perceptor made of one B-scan.

    box: the RoI (trace0, sample0, trace1, sample1), exclusive ends, or None.
    r_i: the RoI reward (0 without a box). probabilities: float64 (N,) class probabilities
    of the RoI crop; uniform (1/N) when there is no box (nothing was classified).
    classified: whether the classifier ran. result: the detector's full result (None when
    the detector was not run, e.g. too few traces).
    """

    box: tuple[int, int, int, int] | None
    r_i: float
    probabilities: np.ndarray
    classified: bool
    result: RoiResult | None = None

    @property
    def predicted_index(self) -> int | None:
        return int(np.argmax(self.probabilities)) if self.classified else None

    @property
    def confidence(self) -> float:
        """The top class probability (0 when nothing was classified)."""
        return float(np.max(self.probabilities)) if self.classified else 0.0

    @staticmethod
    def empty(n_classes: int) -> "Percept":
        return Percept(None, 0.0, np.full(n_classes, 1.0 / n_classes), False, None)


class Perception:
    """RoI detector + classifier + preprocessing.

    detector: the :class:`RoiDetectorConfig` used to find the RoI (default: its defaults).
    a, b: the weights of r_i (default: ``detector.a``, ``detector.b``).
    classifier: a :class:`torch.nn.Module` returning logits for (batch, n_planes, 64, 64) crops
    in [0, 1] (e.g. a :class:`MaterialCNN`; it is put in eval mode), or any callable mapping one
    crop (64, 64) float32 (several planes: (n_planes, 64, 64)) to N class probabilities; None:
    an untrained MaterialCNN (seed 0) taking ``crop_spec``'s planes.
    classes: the class names in the classifier's output order.
    crop_detector: the detector config whose preprocessing the classifier's crops were made
    with (``classifier.json``'s; default: ``detector``).
    crop_spec: the planes and rows of the classifier's crops
    (:class:`~pipelines.classifier.crops.CropSpec`, ``classifier.json``'s; default: one "shape"
    plane, rows resized); the survey environment's observation image shows the same planes.
    temperature: T of the classifier's temperature scaling (fitted on val by
    ``train-classifier``): the percept's probabilities are softmax(logits / T), calibrated.
    tempering: the independence correction tau of the episode's fused belief
    (:mod:`pipelines.survey.belief`; fitted on val too).
    device: where the classifier runs. threads: torch intra-op threads for the one-crop CPU
    inference of each step (the previous setting is restored after it; None: leave torch's
    setting). One crop is far too small to share among threads: on a 2-core machine with
    other work running, 2 threads made a step 5x slower (70 vs 14 ms) than 1.
    """

    def __init__(self, detector: RoiDetectorConfig | None = None, a: float | None = None, b: float | None = None,
                 classifier=None, classes=CLASSES, crop_detector: RoiDetectorConfig | None = None,
                 device: str = "cpu", threads: int | None = 1, temperature: float = 1.0, tempering: float = 1.0,
                 crop_spec=None):
        from pipelines.classifier.crops import CropSpec

        if not temperature > 0:
            raise ValueError(f"temperature must be positive (got {temperature})")
        if not 0 <= tempering <= 1:
            raise ValueError(f"tempering must lie in [0, 1] (got {tempering})")
        self.temperature, self.tempering = float(temperature), float(tempering)
        self.detector = detector if detector is not None else RoiDetectorConfig()
        self.a = float(self.detector.a if a is None else a)
        self.b = float(self.detector.b if b is None else b)
        self.crop_detector = crop_detector if crop_detector is not None else self.detector
        self.crop_spec: CropSpec = crop_spec if crop_spec is not None else CropSpec()
        self.classes = tuple(str(c) for c in classes)
        self.device = device
        self.threads = threads
        if classifier is None:
            classifier = _untrained_cnn(len(self.classes), 0, self.crop_spec.n_planes)
        planes = getattr(classifier, "in_channels", None)
        if planes is not None and int(planes) != self.crop_spec.n_planes:
            raise ValueError(f"the classifier takes {planes} input plane(s) but crop_spec has "
                             f"{self.crop_spec.n_planes} ({', '.join(self.crop_spec.planes)})")
        self.classifier = classifier
        self._is_module = _is_torch_module(classifier)
        if self._is_module:
            self.classifier = classifier.to(device).eval()

    # --- construction ------------------------------------------------------------------

    @classmethod
    def untrained(cls, seed: int = 0, detector: RoiDetectorConfig | None = None, crop_spec=None) -> "Perception":
        """Default detector and a randomly initialised MaterialCNN (seeded; the global torch
        RNG is left as it was) for ``crop_spec``'s crops: for tests and demos without trained
        artefacts."""
        n_planes = crop_spec.n_planes if crop_spec is not None else 1
        return cls(detector, classifier=_untrained_cnn(len(CLASSES), seed, n_planes), crop_spec=crop_spec)

    @classmethod
    def of_classifier(cls, detector: RoiDetectorConfig, a: float, b: float, classifier, meta: dict,
                      device: str = "cpu", threads: int | None = 1, calibrated: bool = True) -> "Perception":
        """The perceptor of a calibrated detector (``roi.json``'s config and r_i weights a, b)
        and a trained classifier with its ``classifier.json`` dict ``meta`` (with the
        ``detector_config`` and ``crop_spec`` the stages' reader adds): the classes, the crops'
        detector and planes, the temperature (``calibrated`` False: T = 1, the raw softmax) and
        the fusion's tempering. One construction for a run's artefacts and a site bank's copies."""
        return cls(detector, a, b, classifier, classes=meta["classes"], crop_detector=meta.get("detector_config"),
                   crop_spec=meta.get("crop_spec"), device=device, threads=threads,
                   temperature=float(meta.get("temperature", 1.0)) if calibrated else 1.0,
                   tempering=float(meta.get("fusion_tempering", 1.0)))

    # --- use ---------------------------------------------------------------------------

    @property
    def n_classes(self) -> int:
        return len(self.classes)

    def prepare(self, bscan: np.ndarray, dt: float) -> np.ndarray:
        """The B-scan preprocessed as the detector preprocesses it (float64, same shape)."""
        from pipelines.classifier.data import prepared_bscan

        b = np.asarray(bscan, dtype=np.float64)
        return prepared_bscan(b, dt, self.detector) if b.shape[0] > 0 else b

    def detect(self, bscan: np.ndarray, dt: float) -> RoiResult:
        return detect_roi(bscan, dt, self.detector)

    def classify(self, bscan: np.ndarray, dt: float, box) -> np.ndarray:
        """Calibrated class probabilities float64 (N,) of the crop ``box`` of ``bscan`` (the
        classifier's own input pipeline: :func:`pipelines.classifier.data.classifier_input`;
        softmax(logits / temperature))."""
        from pipelines.classifier.data import classifier_input

        crop, _, _ = classifier_input(bscan, dt, self.crop_detector, box, spec=self.crop_spec)
        if self._is_module:
            import torch

            x = torch.from_numpy(np.ascontiguousarray(crop, dtype=np.float32))
            x = (x[None] if x.dim() == 3 else x[None, None]).to(self.device)  # (1, n_planes, 64, 64)
            old = torch.get_num_threads()
            switch = self.threads is not None and self.device == "cpu" and old != self.threads
            if switch:
                torch.set_num_threads(int(self.threads))
            try:
                with torch.inference_mode():
                    p = torch.softmax(self.classifier(x) / self.temperature, dim=1)[0].double().cpu().numpy()
            finally:
                if switch:
                    torch.set_num_threads(old)
        else:
            p = np.asarray(self.classifier(crop), dtype=np.float64).reshape(-1)
            if self.temperature != 1.0 and p.shape == (self.n_classes,) and np.all(p >= 0):
                z = np.log(np.clip(p, 1e-12, None)) / self.temperature
                p = np.exp(z - z.max())
                p /= p.sum()
        if p.shape != (self.n_classes,) or not np.all(np.isfinite(p)):
            raise ValueError(f"the classifier returned {p.shape} probabilities, expected {self.n_classes} finite ones")
        return p

    def perceive(self, bscan: np.ndarray, dt: float) -> Percept:
        """Detect the RoI of ``bscan`` (n_traces, n_samples) and classify its crop."""
        result = self.detect(bscan, dt)
        if result.box is None:
            return Percept(None, 0.0, np.full(self.n_classes, 1.0 / self.n_classes), False, result)
        r_i = roi_reward(result, a=self.a, b=self.b)
        return Percept(tuple(int(v) for v in result.box), float(r_i), self.classify(bscan, dt, result.box), True,
                       result)


def _is_torch_module(obj) -> bool:
    try:
        from torch import nn
    except ImportError:  # pragma: no cover - torch is a core dependency
        return False
    return isinstance(obj, nn.Module)


def _untrained_cnn(n_classes: int, seed: int, in_channels: int = 1):
    import torch

    from pipelines.classifier.model import MaterialCNN

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = MaterialCNN(n_classes=n_classes, in_channels=in_channels)
    return model.eval()

