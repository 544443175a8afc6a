"""The classification reward r_m from the classifier's probabilities p (..., N).

The paper writes r_m = -sum p log p (the Shannon entropy H), which pays the agent for being
*uncertain*. acgpr's reward is the confidence log N - H(p), in [0, log N]: 0 for a uniform
guess, log N for a certain one. The literal form is kept for comparison (Fig. 10, Table IV).
"""

from __future__ import annotations

import numpy as np


def _entropy(p: np.ndarray) -> np.ndarray:
    p = np.clip(np.asarray(p, dtype=np.float64), 0.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0, p * np.log(p), 0.0)
    return -terms.sum(axis=-1)


def confidence_reward(p: np.ndarray) -> np.ndarray | float:
    """log N - H(p) in nats, for probabilities p of shape (..., N)."""
    n = np.asarray(p).shape[-1]
    r = np.log(n) - _entropy(p)
    return float(r) if np.ndim(r) == 0 else r


def entropy_reward_literal(p: np.ndarray) -> np.ndarray | float:
    """The paper's literal r_m = -sum p log p (nats)."""
    r = _entropy(p)
    return float(r) if np.ndim(r) == 0 else r
