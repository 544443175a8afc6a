"""The ``[evaluate]`` section: the paper's section V experiments."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EvaluateConfig:
    """The evaluate stage (docs/design.md section 9; the paper's section V). Lengths in metres.

    Controlled-factor test sites (Figs. 7 and 8), each sweep point its own small dataset made
    by the generate stage (cached under ``evaluate/sweeps/<point>/``) from the run's generate
    config with one factor pinned and the others held or sampled as stated:
    ``clay_values`` / ``sand_values``: Fig. 7's fractions, heterogeneous soil, pipe of
    ``sweep_diameter`` at ``sweep_depth`` (the other fraction sampled in its feasible range,
    sand + clay <= 1); ``diameter_values`` / ``depth_values``: Fig. 8, in each of
    ``sweep_media`` (depth held at ``sweep_depth`` / diameter at ``sweep_diameter``).
    Materials, fills and surfaces are sampled as in the dataset. ``sweep_scenes_per_material``
    scenes per material and point; ``sweep_sites`` test sites per point (random pipe axes over
    those scenes) and ``sweep_episodes`` episodes per point and method in ``sweep_methods``.

    Convergence (Fig. 10, Table IV): the DQN under each epsilon policy of
    ``convergence_epsilons`` and tabular Q-learning, each with each reward of
    ``convergence_rewards``, trained for ``convergence_steps`` env steps on the train sites.
    Converged at the first episode after which the moving average of the episode return over
    ``convergence_window`` episodes stays within ``convergence_tolerance`` x (max - min of the
    moving average) of its final value.

    ``pgpr_root``: the P-GPR dataset ("" = ``shared/datasets/p-gpr`` beside the checkout; a
    missing dataset is reported, not an error); ``pgpr_splits``: its splits evaluated (all are
    test data: nothing is fitted to P-GPR); ``pgpr_images``: the first N images of each
    split only (0 = all; the smoke preset reads 8). ``workers``: processes for the independent
    training runs (in ``acgpr run`` with the sweep datasets queued behind them), the headline
    comparison's methods and the sweep evaluations (1 = in process). ``seed``: of the sweep scenes/sites.

    ``headline_seeds``: training seeds of each learned method in the headline (DQN, SB3 DQN,
    Q-learning): ``agent.seed``, ``agent.seed + 1``, ...; the extra runs go to
    ``agent/seeds/`` and the headline reports each seed and their mean and spread.
    """

    clay_values: tuple[float, ...] = (0.1, 0.3, 0.5, 0.7, 0.9)
    sand_values: tuple[float, ...] = (0.1, 0.3, 0.5, 0.7, 0.9)
    diameter_values: tuple[float, ...] = (0.05, 0.1, 0.2, 0.3)
    depth_values: tuple[float, ...] = (0.1, 0.2, 0.3, 0.45)
    sweep_media: tuple[str, ...] = ("dry_sand", "pavement", "heterogeneous")
    sweep_diameter: float = 0.15
    sweep_depth: float = 0.3
    sweep_scenes_per_material: int = 1
    sweep_sites: int = 6
    sweep_episodes: int = 12
    sweep_methods: tuple[str, ...] = ("dqn", "raster")
    convergence_rewards: tuple[str, ...] = ("roi", "class", "combined")
    convergence_epsilons: tuple[str, ...] = ("decay", "fixed", "random")
    convergence_steps: int = 4_000
    convergence_window: int = 20
    convergence_tolerance: float = 0.1
    pgpr_root: str = ""
    pgpr_splits: tuple[str, ...] = ("val", "train")
    pgpr_images: int = 0
    workers: int = 2
    seed: int = 7
    headline_seeds: int = 1

    def __post_init__(self):
        if self.headline_seeds < 1:
            raise ValueError(f"headline_seeds must be at least 1 (got {self.headline_seeds})")
        if self.pgpr_images < 0:
            raise ValueError(f"pgpr_images must be >= 0 (0 = every image; got {self.pgpr_images})")
