"""DQN on CartPole-v1: the correctness check of DESIGN section 8.

Trains :func:`pipelines.agents.train_dqn` for ``--steps`` env steps (default 100,000) and prints
the mean return of ``--eval-episodes`` greedy evaluation episodes (goal >= 475; the maximum is
500) and the wall time, per seed.

Settings (:data:`CARTPOLE`): CleanRL's dqn.py CartPole values (gamma 0.99, buffer 1e4,
target update 500, batch 128, MLP 120-84, epsilon linear 1 -> 0.05) adapted to a 5x smaller
budget: learning from step 1,000 instead of 10,000, an update every 2 steps instead of 10,
lr 5e-4 instead of 2.5e-4, exploration over 25k steps, plus Double DQN, a Huber loss and
gradient-norm clipping at 10 (our defaults). ``--set name=value`` overrides any DQNConfig field.

    python benchmarks/dqn_cartpole.py                      # seed 0
    python benchmarks/dqn_cartpole.py --seeds 0 1 2 --set learning_rate=2.5e-4
"""

from __future__ import annotations

import argparse
import ast
import time
from dataclasses import replace

import gymnasium as gym
import numpy as np
import torch

from pipelines.agents import DQNConfig, evaluate_agent, train_dqn

CARTPOLE = DQNConfig(
    network="mlp", mlp_hidden=(120, 84), dueling=False, double_dqn=True,
    learning_rate=5e-4, gamma=0.99, loss="huber", max_grad_norm=10.0,
    buffer_size=10_000, batch_size=128, learning_starts=1_000, train_frequency=2, gradient_steps=1,
    target_update=500, target_update_unit="step", tau=1.0,
    epsilon_schedule="linear", epsilon_start=1.0, epsilon_end=0.05, epsilon_decay_steps=25_000,
)


def _value(text: str):
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--eval-episodes", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest for this small MLP)")
    ap.add_argument("--set", nargs="*", default=[], metavar="NAME=VALUE", help="override DQNConfig fields")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    overrides = dict(kv.split("=", 1) for kv in args.set)
    results = []
    for seed in args.seeds:
        cfg = replace(CARTPOLE, seed=seed, **{k: _value(v) for k, v in overrides.items()})
        env = gym.make("CartPole-v1")
        t0 = time.perf_counter()
        res = train_dqn(env, cfg, total_steps=args.steps)
        train_s = time.perf_counter() - t0
        returns = evaluate_agent(gym.make("CartPole-v1"), res.agent, episodes=args.eval_episodes, seed=10_000)
        wall = time.perf_counter() - t0
        row = {"seed": seed, "steps": res.agent.global_step, "episodes": res.agent.episode,
               "updates": res.agent.updates, "eval_mean": float(returns.mean()), "eval_std": float(returns.std()),
               "eval_min": float(returns.min()), "last20_train_mean": float(np.mean(res.returns[-20:])),
               "train_s": train_s, "wall_s": wall}
        results.append(row)
        print(f"seed {seed}: {row['steps']} steps, {row['episodes']} episodes, {row['updates']} updates | "
              f"eval mean return {row['eval_mean']:.1f} +- {row['eval_std']:.1f} (min {row['eval_min']:.0f}) "
              f"over {args.eval_episodes} episodes | goal >= 475: {'PASS' if row['eval_mean'] >= 475 else 'FAIL'} | "
              f"train {train_s:.1f} s, wall {wall:.1f} s", flush=True)
    if len(results) > 1:
        m = np.array([r["eval_mean"] for r in results])
        print(f"over {len(results)} seeds: eval mean {m.mean():.1f} (min {m.min():.1f}), "
              f"{int((m >= 475).sum())}/{len(m)} reach 475")
    return results


if __name__ == "__main__":
    main()
