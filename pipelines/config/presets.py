"""The named presets (smoke, quick, standard, pgpr, pgpr-long, finetune, paper) as data: what each changes from the
dataclass defaults, in the tables of a TOML file (``section -> field -> value``; an embedded
config's changes as a nested table, or a whole config value). The dataclass defaults are the
paper world at the quick preset's scale before the utilities world (what ``--preset quick
--set scenes.materials=paper`` keeps apart from the world's own fields); ``quick`` draws the
utilities world (:data:`QUICK_WORLD`), ``standard`` the probe's whole decision
(:data:`STANDARD_WORLD`). The ``[agent]`` section's DQN, Q-learning and exploration defaults are
:data:`.agents.QUICK_DQN`, :data:`.agents.QUICK_QLEARNING` and :data:`.agents.QUICK_EPSILON`."""

from __future__ import annotations

import dataclasses
from dataclasses import replace
from typing import Any

from .agents import PAPER_DQN, PAPER_EPISODES
from .errors import ConfigError
from .pipeline import PipelineConfig

#: The quick preset's world: the utilities world (docs/design.md section 4, "The quick and
#: standard presets") at what a 30-minute run affords: antennas 250 / 375 / 500 MHz (the decided
#: 1 GHz B-scan alone would cost 4x the rest), crowns 0.3-0.6 m, steel 0.1-0.45 m, 16 traces over
#: 1.2 m, the cell rule at 12 cells in soil and walls and 6 in water, each B-scan simulated to its
#: pipe's far side within a 60 ns record of 384 samples, the receiver's floor at -100 dB.
QUICK_WORLD: dict[str, Any] = {
    "scenes": {"materials": "utilities", "depth": (0.3, 0.6), "metal_diameter": (0.1, 0.45),
               "cells_per_wavelength": 12.0, "water_cells_per_wavelength": 6.0},
    "scenes_per_material": 50, "frequencies": (250e6, 375e6, 500e6), "n_traces": 16, "line_length": 1.2,
    "trace_spacing": 1.2 / 15, "time_window": 60e-9, "n_samples": 384, "window_rule": "pipe"}
#: The quick preset's Figs. 7-8 sweeps on the utilities world: its own sizes and depths, fewer points.
QUICK_SWEEPS: dict[str, Any] = {
    "clay_values": (0.1, 0.5, 0.9), "sand_values": (0.1, 0.5, 0.9), "diameter_values": (0.1, 0.25, 0.45),
    "depth_values": (0.3, 0.45, 0.6), "sweep_media": ("dry_sand", "heterogeneous"), "sweep_diameter": 0.3,
    "sweep_depth": 0.45}
#: The standard preset's world: the pipe-physics probe's decision whole (antennas 250 / 500 /
#: 1000 MHz, crowns 0.3-1.5 m, the 15 / 10 cell rule, 32 traces over 2 m, windows to the water
#: bore's far side, 600 scenes): what issue #29's figures are judged on.
STANDARD_WORLD: dict[str, Any] = {
    "scenes": {"materials": "utilities"},
    "scenes_per_material": 200, "frequencies": (250e6, 500e6, 1000e6), "n_traces": 32, "line_length": 2.0,
    "trace_spacing": 2.0 / 31, "time_window": 100e-9, "n_samples": 640, "window_rule": "pipe", "shard_size": 8}

#: What the utilities world's classifier sees (the probe's decision, docs/design.md sections 4
#: and 6): the crop's shape and its amplitude relative to the direct wave, and 64 rows of stored
#: samples from just above the box's top (wall echoes 1-2 ns apart keep their rows).
WORLD_CROPS: dict[str, Any] = {"channels": ("shape", "amplitude"), "crop_rows": "stored"}

#: The survey platform records a trace every 4 cm (the bank's traces, 6-8 cm apart, are
#: interpolated), so that a 3 m line holds the W = 64 traces of a full window.
WORLD_SURVEY: dict[str, Any] = {"trace_spacing": 0.04}
#: The shipped detector's long schedule (``acgpr train-detector --preset pgpr-long``, issue #31):
#: real labels only (no wall dataset needed), the dense box head, a weight average, the 1-D mosaic
#: and vertical jitter off for the last 15 % of the steps, a wider column rescaling, 60 simulated
#: rebar rows of other instruments in a quarter of the draws; 6,000 steps (2,851 s on the 2
#: cores, 2026-12-24 night, plus 324 s simulating the rows), capped at 3 h.
PGPR_LONG_DETECTOR: dict[str, Any] = {
    "pretrain_steps": 0, "finetune_steps": 6000, "finetune_lr": 2e-3, "box_head": "dense", "ema_decay": 0.999,
    "instrument_lines": 60, "instrument_fraction": 0.25,
    "mosaic_prob": 0.3, "vertical_shift": 12.0, "vertical_scale": (0.9, 1.1), "augment_off_fraction": 0.15,
    "width_scale": (0.7, 1.4), "eval_every": 500, "experiments": False, "max_seconds": 10_800.0}

#: Fine-tuning the shipped detector on a user's own labels (``acgpr train-detector --preset finetune
#: --set detector.pgpr_root=DIR``, DIR in P-GPR's layout; issue #31 item 1): the shipped model's
#: weights as the start (its network fields, batch norms frozen), the long schedule's augmentation,
#: a quarter of its learning rate, 1,500 steps, training capped at 18 minutes so the whole
#: command stays within 20 (docs/results.md section 5, "Fine-tuning on your own labels").
FINETUNE_DETECTOR: dict[str, Any] = {
    **{k: PGPR_LONG_DETECTOR[k] for k in ("pretrain_steps", "box_head", "ema_decay", "mosaic_prob", "vertical_shift",
                                          "vertical_scale", "augment_off_fraction", "width_scale", "experiments")},
    "init_model": "shipped", "finetune_steps": 1500, "finetune_lr": 5e-4, "eval_every": 250, "max_seconds": 1080.0}

CHANGES: dict[str, dict[str, dict[str, Any]]] = {
    "smoke": {
        "generate": {"scenes_per_material": 4, "n_traces": 12, "n_samples": 128,
                     "frequencies": (200e6, 300e6, 400e6), "depth": (0.1, 0.3), "diameter": (0.05, 0.2),
                     "time_window": 10e-9, "line_length": 0.6, "trace_spacing": 0.6 / 11, "shard_size": 4},
        "survey": {"n_train_sites": 0},
        "evaluate": {"clay_values": (0.1, 0.9), "sand_values": (0.1, 0.9), "diameter_values": (0.05, 0.2),
                     "depth_values": (0.15, 0.3), "sweep_media": ("dry_sand",), "sweep_diameter": 0.1,
                     "sweep_depth": 0.2, "sweep_sites": 2, "sweep_episodes": 2, "convergence_steps": 150,
                     "convergence_window": 5, "pgpr_splits": ("val",), "pgpr_images": 8, "headline_seeds": 2},
        "agent": {"total_steps": 300, "eval_episodes": 6, "checkpoint_every": 5,
                  "dqn": {"buffer_size": 2_000, "batch_size": 32, "learning_starts": 100, "target_update": 100,
                          "epsilon": {"decay": 0.99}},
                  "qlearning": {"epsilon": {"decay": 0.99}}},
    },
    # quick: the classifier also trains on 400 survey sites' windows (docs/experiments.md, "2026-12-21"); with
    # ~8x the crops per epoch its best val epochs came at 8-10, so patience 10; the learning curve's two extra
    # trainings are left to the paper preset (why: docs/experiments.md, "2026-12-22: timings moved out of code
    # comments")
    "quick": {
        "generate": QUICK_WORLD,
        "classifier": {"survey_sites": 400, "patience": 10, "learning_curve": (), **WORLD_CROPS},
        "survey": WORLD_SURVEY,
        # the DQN told its budget is a fourth 60,000-step training (843 s beside other jobs, 2026-12-24
        # night): over the quick run's 30 minutes, so it is the standard preset's (and --set's)
        "evaluate": {**QUICK_SWEEPS, "budget_agent": False},
    },
    "standard": {
        "generate": STANDARD_WORLD,
        "classifier": {"survey_sites": 1000, "patience": 10, **WORLD_CROPS},
        "survey": WORLD_SURVEY,
        "evaluate": {"clay_values": (0.1, 0.5, 0.9), "sand_values": (0.1, 0.5, 0.9),
                     "diameter_values": (0.1, 0.3, 0.45, 0.6), "depth_values": (0.3, 0.6, 1.0, 1.5),
                     "sweep_diameter": 0.3, "sweep_depth": 0.6},
    },
    "pgpr": {
        "generate": {"family": "wall"},
    },
    "pgpr-long": {
        "generate": {"family": "wall"},
        "detector": PGPR_LONG_DETECTOR,
    },
    "finetune": {
        "generate": {"family": "wall"},
        "detector": FINETUNE_DETECTOR,
    },
    "paper": {
        "generate": {"scenes_per_material": 4480, "n_traces": 64, "n_samples": 512,
                     "frequencies": (400e6, 900e6, 1600e6), "depth": (0.1, 0.8), "diameter": (0.02, 0.3),
                     "line_length": 1.2, "trace_spacing": 1.2 / 63, "time_window": 25e-9, "shard_size": 64,
                     "window_rule": "pipe"},
        "classifier": {"survey_sites": 2000},
        "survey": {"n_train_sites": 0},
        "evaluate": {"diameter_values": (0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3),
                     "depth_values": (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8),
                     "clay_values": (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9),
                     "sand_values": (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9),
                     "sweep_diameter": 0.05, "sweep_scenes_per_material": 10, "sweep_sites": 60,
                     "sweep_episodes": 100, "convergence_steps": 20_000, "convergence_window": 100, "workers": 4},
        "agent": {"total_steps": 0, "total_episodes": PAPER_EPISODES, "eval_episodes": 500, "device": "auto",
                  "dqn": PAPER_DQN,
                  "qlearning": {"gamma": 0.99, "epsilon": PAPER_DQN.epsilon}},
    },
}

#: The paper preset draws the paper's world (``--set scenes.materials=paper``), whichever world
#: the defaults draw (docs/design.md section 4, "The utilities world").
CHANGES["paper"]["generate"]["scenes"] = {"materials": "paper"}


def _changed(obj: Any, changes: dict[str, Any]) -> Any:
    """``obj`` (a frozen dataclass) with ``changes``: a nested dict changes an embedded config
    field by field, any other value replaces the field; one ``replace`` per level, so each
    level is validated once, with all its changes."""
    values = {name: _changed(getattr(obj, name), v) if isinstance(v, dict) and dataclasses.is_dataclass(getattr(obj, name))
              else v for name, v in changes.items()}
    return replace(obj, **values)


def _build(name: str) -> PipelineConfig:
    return _changed(PipelineConfig(preset=name), CHANGES[name])


PRESETS: dict[str, PipelineConfig] = {name: _build(name) for name in CHANGES}


def preset(name: str) -> PipelineConfig:
    """The named preset; ConfigError listing the known ones otherwise."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset '{name}' (known: {', '.join(PRESETS)})")
    return PRESETS[name]
