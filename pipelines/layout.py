"""Where each stage's artefacts lie in a run directory ``DATA_DIR/RUN/``: every directory and
file name, defined once, and :class:`RunLayout`, the paths of one run.

Every reader of an upstream artefact takes its path from here (docs/design.md section 2); a
stage's reader of its own format sits beside its writer in :mod:`pipelines.stages`. The ground
layer: imports nothing of acgpr.

    data/<run>/
      scenes/      generate          manifest.json, shards.json, shard-*.npz, scenes.csv, card.md
      roi/         build-roi         roi.json, metrics.json, figures
      classifier/  train-classifier  model.pt, classifier.json, history.csv, metrics.json, predictions.csv,
                                     figures
      detector/    train-detector    model.npz, model_card.md, metrics.json, examples.png
      agent/       train-agent       <policy>-<reward>-<epsilon>/ (model.pt | q_table.npz | sb3.json,
                                     episodes.csv, checkpoints/), seeds/, convergence/, comparison.*
      evaluate/    evaluate          sweeps/<point>/scenes/ (the controlled-factor datasets)
      report/      evaluate          index.html, report.md, metrics.json, figures/
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

# --- directories of a run, one per stage ----------------------------------------------
SCENES_DIR = "scenes"
ROI_DIR = "roi"
CLASSIFIER_DIR = "classifier"
DETECTOR_DIR = "detector"
AGENT_DIR = "agent"
EVALUATE_DIR = "evaluate"
REPORT_DIR = "report"

# --- every stage -------------------------------------------------------------------------
MANIFEST = "manifest.json"
METRICS = "metrics.json"

# --- generate (scenes/) ----------------------------------------------------------------
SCENES_CSV = "scenes.csv"
CARD = "card.md"
EXAMPLES_PNG = "examples.png"

# --- build-roi (roi/) ------------------------------------------------------------------
ROI_JSON = "roi.json"
ROI_FIG5 = "fig5_examples.png"
ROI_BARS_PNG = "hit_rate_by_medium_material.png"

# --- train-classifier (classifier/) ------------------------------------------------------
CLASSIFIER_MODEL = "model.pt"
CLASSIFIER_META = "classifier.json"
CLASSIFIER_HISTORY = "history.csv"
CONFUSION_PNG = "confusion.png"
FIG9_PNG = "fig9_accuracy_vs_roi.png"
LEARNING_CURVE_PNG = "learning_curve.png"
RELIABILITY_PNG = "reliability.png"
CLASSIFIER_PREDICTIONS = "predictions.csv"  # per crop of the evaluated split: scene, frequency, probabilities

# --- train-detector (detector/) --------------------------------------------------------
DETECTOR_MODEL = "model.npz"
DETECTOR_CARD = "model_card.md"

# --- train-agent (agent/<policy>-<reward>-<epsilon>/ and agent/) -------------------------
AGENT_MODEL = "model.pt"
Q_TABLE = "q_table.npz"
SB3_META = "sb3.json"
EPISODES_CSV = "episodes.csv"
AGENT_CURVE_PNG = "learning_curve.png"
CHECKPOINTS_DIR = "checkpoints"
CHECKPOINT_STAGE = "stage.json"
DQN_CHECKPOINT = "last.pt"
SB3_CHECKPOINT = "sb3_last.pt"
Q_CHECKPOINT = "q_last.npz"
SEEDS_DIR = "seeds"
CONVERGENCE_DIR = "convergence"
COMPARISON_JSON = "comparison.json"
COMPARISON_MD = "comparison.md"
COMPARISON_CSV = "comparison_episodes.csv"

# --- evaluate (evaluate/ and report/) --------------------------------------------------
SWEEPS_DIR = f"{EVALUATE_DIR}/sweeps"
FIGURES_DIR = "figures"


def agent_run_name(policy: str, reward: str, epsilon: str) -> str:
    """The directory name of one training run under ``agent/``: ``<policy>-<reward>-<epsilon>``."""
    return f"{policy}-{reward}-{epsilon}"


@dataclass(frozen=True)
class RunLayout:
    """The paths of one run directory (module doc); nothing is read or made."""

    run_dir: Path

    def __post_init__(self):
        object.__setattr__(self, "run_dir", Path(self.run_dir))

    @property
    def name(self) -> str:
        return self.run_dir.name

    @property
    def scenes(self) -> Path:
        return self.run_dir / SCENES_DIR

    @property
    def dataset_manifest(self) -> Path:
        return self.scenes / MANIFEST

    @property
    def roi(self) -> Path:
        return self.run_dir / ROI_DIR

    @property
    def roi_json(self) -> Path:
        return self.roi / ROI_JSON

    @property
    def classifier(self) -> Path:
        return self.run_dir / CLASSIFIER_DIR

    @property
    def classifier_model(self) -> Path:
        return self.classifier / CLASSIFIER_MODEL

    @property
    def classifier_meta(self) -> Path:
        return self.classifier / CLASSIFIER_META

    @property
    def detector(self) -> Path:
        return self.run_dir / DETECTOR_DIR

    @property
    def agent(self) -> Path:
        return self.run_dir / AGENT_DIR

    def agent_run(self, policy: str, reward: str, epsilon: str) -> Path:
        """One training run's directory, ``agent/<policy>-<reward>-<epsilon>/``."""
        return self.agent / agent_run_name(policy, reward, epsilon)

    @property
    def sweeps(self) -> Path:
        return self.run_dir / SWEEPS_DIR

    @property
    def report(self) -> Path:
        return self.run_dir / REPORT_DIR
