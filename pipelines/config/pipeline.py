"""Every section together: one :class:`PipelineConfig` per run."""

from __future__ import annotations

from dataclasses import dataclass, field

from .agents import AgentConfig
from .evaluate import EvaluateConfig
from .generate import GenerateConfig, WallConfig
from .perception import ClassifierConfig, DetectorConfig, RoiConfig
from .survey import SurveyStageConfig


@dataclass(frozen=True)
class PipelineConfig:
    """All stages' configurations; more stages join as they are built."""

    preset: str = "quick"
    generate: GenerateConfig = field(default_factory=GenerateConfig)
    walls: WallConfig = field(default_factory=WallConfig)
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    roi: RoiConfig = field(default_factory=RoiConfig)
    classifier: ClassifierConfig = field(default_factory=ClassifierConfig)
    survey: SurveyStageConfig = field(default_factory=SurveyStageConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    evaluate: EvaluateConfig = field(default_factory=EvaluateConfig)
