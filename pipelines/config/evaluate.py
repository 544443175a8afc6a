"""The ``[evaluate]`` section: the paper's section V experiments."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EvaluateConfig:
    """The evaluate stage (docs/design.md section 9; the paper's section V). Lengths in metres.

    Controlled-factor test sites (Figs. 7 and 8): each sweep point is its own small dataset made
    by the generate stage (cached under ``evaluate/sweeps/<point>/``) from the run's generate
    config with one factor pinned and the others held or sampled as stated below; materials,
    fills and surfaces are sampled as in the dataset. Convergence (Fig. 10, Table IV): the DQN
    under each epsilon policy of ``convergence_epsilons`` and tabular Q-learning, each with each
    reward of ``convergence_rewards``, trained for ``convergence_steps`` env steps on the train
    sites.
    """

    clay_values: tuple[float, ...] = (0.1, 0.3, 0.5, 0.7, 0.9)
    """Fig. 7's clay fractions: heterogeneous soil, pipe of ``sweep_diameter`` at ``sweep_depth``
    (the other fraction sampled in its feasible range, sand + clay <= 1)"""
    sand_values: tuple[float, ...] = (0.1, 0.3, 0.5, 0.7, 0.9)
    """Fig. 7's sand fractions (as ``clay_values``)"""
    diameter_values: tuple[float, ...] = (0.05, 0.1, 0.2, 0.3)
    """Fig. 8's pipe diameters (m), in each of ``sweep_media``, depth held at ``sweep_depth``"""
    depth_values: tuple[float, ...] = (0.1, 0.2, 0.3, 0.45)
    """Fig. 8's pipe depths (m), in each of ``sweep_media``, diameter held at ``sweep_diameter``"""
    sweep_media: tuple[str, ...] = ("dry_sand", "pavement", "heterogeneous")
    """the media of Fig. 8's sweeps"""
    sweep_diameter: float = 0.15
    """pipe diameter held in the sweeps of other factors (m)"""
    sweep_depth: float = 0.3
    """pipe depth held in the sweeps of other factors (m)"""
    sweep_scenes_per_material: int = 1
    """scenes per material and point"""
    sweep_sites: int = 6
    """test sites per point (random pipe axes over those scenes)"""
    sweep_episodes: int = 12
    """episodes per point and method in ``sweep_methods``"""
    sweep_methods: tuple[str, ...] = ("dqn", "raster")
    """the methods evaluated at each sweep point"""
    convergence_rewards: tuple[str, ...] = ("roi", "class", "combined")
    """the rewards of the convergence runs"""
    convergence_epsilons: tuple[str, ...] = ("decay", "fixed", "random")
    """the DQN's epsilon policies of the convergence runs"""
    convergence_steps: int = 4_000
    """env steps per convergence run, on the train sites"""
    convergence_window: int = 20
    """episodes of the moving average of the episode return: converged at the first episode after
    which it stays within ``convergence_tolerance`` x (max - min of the moving average) of its
    final value"""
    convergence_tolerance: float = 0.1
    """see ``convergence_window``"""
    pgpr_root: str = ""
    """the P-GPR dataset ("" = $ACGPR_PGPR_ROOT or ``shared/datasets/p-gpr`` beside the checkout;
    a missing dataset is reported, not an error)"""
    pgpr_splits: tuple[str, ...] = ("val", "train")
    """P-GPR's splits evaluated (all are test data: nothing is fitted to P-GPR)"""
    pgpr_images: int = 0
    """the first N images of each split only (0 = all; the smoke preset reads 8)"""
    workers: int = 2
    """processes for the independent training runs (in ``acgpr run`` with the sweep datasets
    queued behind them), the headline comparison's methods and the sweep evaluations (1 = in
    process)"""
    seed: int = 7
    """seed of the sweep scenes/sites"""
    headline_seeds: int = 1
    """training seeds of each learned method in the headline (DQN, SB3 DQN, Q-learning):
    ``agent.seed``, ``agent.seed + 1``, ...; the extra runs go to ``agent/seeds/`` and the
    headline reports each seed and their mean and spread"""

    budgets: tuple[float, ...] = (0.15, 0.30, 0.45, 0.60, 1.00)
    """the budgeted comparison (docs/design.md section 9, issue #30): step budgets as fractions of
    the raster's full-survey steps, strictly ascending; each method's success under each on the
    headline's test episodes, report section "Success against a step budget" (empty: off)"""
    budget_bootstrap: int = 2000
    """site-bootstrap replicates of the budgeted comparison's intervals"""
    budget_agent: bool = True
    """also train the headline DQN told its budget: each training episode draws its budget from
    ``budgets`` (as steps) and sees the remaining fraction in its observation
    (``agent/budget/dqn-<reward>-decay/``); the budgeted comparison's subject, run once per
    budget (False: the DQN is scored from its unbudgeted episode)"""

    def __post_init__(self):
        b = tuple(float(v) for v in self.budgets)
        if b and (any(v <= 0 for v in b) or any(y <= x for x, y in zip(b, b[1:]))):
            raise ValueError(f"evaluate.budgets must be positive and strictly ascending (got {list(b)})")
        if b and len(b) < 2:
            raise ValueError(f"evaluate.budgets needs at least two fractions for a curve, or none (got {list(b)})")
        if self.budget_bootstrap < 1:
            raise ValueError(f"evaluate.budget_bootstrap must be at least 1 (got {self.budget_bootstrap})")
        if self.headline_seeds < 1:
            raise ValueError(f"headline_seeds must be at least 1 (got {self.headline_seeds})")
        if self.pgpr_images < 0:
            raise ValueError(f"pgpr_images must be >= 0 (0 = every image; got {self.pgpr_images})")
