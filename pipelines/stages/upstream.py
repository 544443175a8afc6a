"""A run's upstream artefacts as the objects the libraries take: the perceptor (calibrated
RoI detector + trained classifier) and survey environments over the run's sites.

The libraries (survey, agents, classifier, detector) never open a run directory; the stages
and the ``acgpr/Survey-v0`` Gymnasium id open it here and hand the loaded objects down
(docs/design.md section 2). Each artefact's file names are in :mod:`pipelines.layout`; each
stage's reader sits beside its writer (:func:`~pipelines.stages.build_roi.load_roi_detector`,
:func:`~pipelines.stages.train_classifier.load_classifier`).
"""

from __future__ import annotations

from pathlib import Path

from pipelines.config import PipelineConfig, SurveyConfig
from pipelines.generate.dataset import Dataset
from pipelines.layout import RunLayout
from pipelines.survey.env import SurveyEnv
from pipelines.survey.perception import Perception
from pipelines.survey.sites import Site, make_sites

__all__ = ["load_perception", "make_survey_env", "survey_env", "method_policy", "run_sites"]


def load_perception(run_dir: str | Path, device: str = "cpu", threads: int | None = 1,
                    calibrated: bool = True) -> Perception:
    """The calibrated detector (``roi/roi.json``) and the trained classifier (``classifier/``)
    of ``run_dir``, with the crops' planes and rows (``crop_spec``), the classifier's
    temperature and the fusion's tempering from ``classifier.json`` (``calibrated=False``: the
    raw softmax, T = 1, as the paper's per-window test uses it); raises ArtefactError naming
    the missing stage."""
    from pipelines.stages.build_roi import load_roi_detector
    from pipelines.stages.train_classifier import load_classifier

    detector, a, b = load_roi_detector(run_dir)
    model, meta = load_classifier(run_dir)
    return Perception.of_classifier(detector, a, b, model, meta, device, threads, calibrated)


def make_survey_env(run_dir: str | Path, split: str = "train", config: SurveyConfig | dict | None = None,
                    perception: Perception | str | None = None, n_sites: int | None = None, seed: int = 0,
                    render_mode: str | None = None) -> SurveyEnv:
    """A :class:`SurveyEnv` over sites of ``run_dir``'s dataset (``split`` "train" for training,
    "test" for held-out sites: the test split, or val when there is none; ``n_sites`` sites
    laid out with ``seed``), with the run's calibrated detector and trained classifier unless
    ``perception`` is given."""
    if config is None:
        config = SurveyConfig()
    elif isinstance(config, dict):
        config = SurveyConfig.from_dict(config)
    sites = make_sites(Dataset(run_dir), split, n_sites, config.area, seed, central=config.central)
    if perception is None:
        perception = load_perception(run_dir)
    return SurveyEnv(sites=sites, config=config, perception=perception, render_mode=render_mode)


def survey_env(sites: list[Site] | None = None, perception: Perception | str | None = None,
               config: SurveyConfig | dict | None = None, run_dir: str | Path | None = None,
               split: str = "train", n_sites: int | None = None, seed: int = 0,
               render_mode: str | None = None, bank: str | Path | None = None,
               config_hash: str | None = None) -> SurveyEnv:
    """The ``acgpr/Survey-v0`` entry point: a :class:`SurveyEnv` of ``sites`` and
    ``perception``; or of ``run_dir`` (:func:`make_survey_env`); or, with neither, of a site
    bank (:mod:`pipelines.stages.site_bank`): ``bank`` (a directory made by ``acgpr
    make-site-bank``; None or "builtin": the one the package ships), its ``split`` scenes
    ("train" or "test") and its perceptor, with its ``[survey]`` section (a dict ``config``
    changes some of its fields). Given ``sites`` or ``perception`` replace the run's or the
    bank's. ``config_hash``: the world (generate config hash, or a prefix of 8+ characters)
    the bank must come from: another is refused, or only warned about for ``bank="builtin"``."""
    if run_dir is not None:
        if bank is not None:
            raise ValueError("acgpr/Survey-v0 takes a run_dir or a bank, not both")
        if sites is None:
            return make_survey_env(run_dir, split, config, perception, n_sites, seed, render_mode)
        return SurveyEnv(sites=sites, perception=perception if perception is not None else load_perception(run_dir),
                         config=config, render_mode=render_mode)
    if sites is not None and perception is not None and bank is None:
        return SurveyEnv(sites=sites, perception=perception, config=config, render_mode=render_mode)
    from pipelines.stages.site_bank import BUILTIN, check_world, load_site_bank

    site_bank = load_site_bank(bank)
    check_world(site_bank, config_hash, explicit_builtin=bank is not None and str(bank) == BUILTIN)
    return site_bank.env(split, config, perception, n_sites, seed, render_mode, sites=sites)


def method_policy(method: str, cfg: PipelineConfig, run_dir: str | Path, env, reward: str, epsilon: str):
    """The evaluation policy of one comparison ``method``: a learned one ("dqn", "sb3",
    "qlearning") loaded from the run's ``agent/<method>-<reward>-<epsilon>/`` (greedy), or a
    hand-written one ("random", "heuristic", "raster") built from ``cfg.agent``."""
    from pipelines.agents.policies import LEARNED_METHODS, baseline_policy, load_policy

    if method in LEARNED_METHODS:
        return load_policy(RunLayout(run_dir).agent_run(method, reward, epsilon), env, cfg)
    return baseline_policy(method, cfg.agent)


def run_sites(survey, run_dir: str | Path, split: str, n_sites: int | None = None) -> list[Site]:
    """The sites of ``split`` of ``run_dir``'s dataset as the stages lay them out
    (:func:`pipelines.survey.sites.stage_sites`)."""
    from pipelines.survey.sites import stage_sites

    return stage_sites(survey, Dataset(run_dir), split, n_sites)
