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
    """the preset's name (:mod:`.presets`)"""
    generate: GenerateConfig = field(default_factory=GenerateConfig)
    """``[generate]``: the dataset stage"""
    walls: WallConfig = field(default_factory=WallConfig)
    """``[walls]``: the wall scene family"""
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    """``[detector]``: the train-detector stage"""
    roi: RoiConfig = field(default_factory=RoiConfig)
    """``[roi]``: the build-roi stage"""
    classifier: ClassifierConfig = field(default_factory=ClassifierConfig)
    """``[classifier]``: the train-classifier stage"""
    survey: SurveyStageConfig = field(default_factory=SurveyStageConfig)
    """``[survey]``: the survey environment and its sites"""
    agent: AgentConfig = field(default_factory=AgentConfig)
    """``[agent]``: the train-agent stage"""
    evaluate: EvaluateConfig = field(default_factory=EvaluateConfig)
    """``[evaluate]``: the evaluate stage"""
