"""DQN on CartPole-v1: the correctness check of docs/design.md section 8.

Trains :func:`pipelines.agents.train_dqn` for ``--steps`` env steps (default 50,000, the goal
being >= 475 within 100,000) and prints, per seed, the mean return of ``--eval-episodes``
greedy evaluation episodes (the maximum is 500) and the wall time.

Settings (:data:`CARTPOLE`): the RL Baselines3 Zoo's tuned CartPole-v1 DQN values (lr 2.3e-3,
batch 64, buffer 1e5, learning from step 1,000, 128 Adam steps every 256 env steps, target
copy every 10 env steps, epsilon 1 -> 0.04 over the first 8,000 steps, MLP 256-256, gamma
0.99, Huber loss, gradient-norm clip 10, plain DQN). stable-baselines3's DQN with the same
values reaches 500 on seeds 0-2 at 50k steps on this machine, as ours does.

Measured on this (shared, 2-core) machine, 50k steps, seeds 0, 1, 2: 500.0, 500.0, 500.0
(every evaluation episode hits the 500 limit), 97-123 s each; stable-baselines3 2.9.2 with the
same settings: 500.0 x 3, 178-208 s each. Trained on to 100k steps, the same settings collapse
(22.6 / 102.1 / 500.0): DQN on CartPole is known to degrade once solved, as the replay memory
fills with 500-step episodes and the failure states are forgotten. CleanRL's CartPole
settings (lr 2.5e-4, an update every 10 steps, learning from 10k) need ~500k steps; adapted
to 100k (learning from 1k, an update every 2 steps, lr 5e-4) they gave 107 / 405 / 500.
``--set name=value`` overrides any DQNConfig field.

    python benchmarks/dqn_cartpole.py                      # seed 0, 50k steps
    python benchmarks/dqn_cartpole.py --seeds 0 1 2 --steps 100000 --set double_dqn=True
"""

from __future__ import annotations

import argparse
import ast
import time
from dataclasses import replace

import gymnasium as gym
import numpy as np
import torch

from pipelines.agents import evaluate_agent, train_dqn
from pipelines.config import DQNConfig, EpsilonSchedule

CARTPOLE = DQNConfig(
    network="mlp", mlp_hidden=(256, 256), dueling=False, double_dqn=False,
    learning_rate=2.3e-3, gamma=0.99, loss="huber", max_grad_norm=10.0,
    buffer_size=100_000, batch_size=64, learning_starts=1_000, train_frequency=256, gradient_steps=128,
    target_update=10, target_update_unit="step", tau=1.0,
    epsilon=EpsilonSchedule(kind="linear", start=1.0, end=0.04, decay_steps=8_000),
)


def _value(text: str):
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=50_000)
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
