"""When does a trained DQN declare, and what could a better stopping rule gain?
(docs/experiments.md, "2026-12-18: what caps the DQN").

    python benchmarks/stopping_rule.py data/quick [--stage agent/dqn-gain-decay] [--split val] \
        [--set survey.percept_obs=false]   # the overrides the stage was trained with

Rolls the DQN greedily on ``--episodes`` episodes of the ``--split`` sites (the evaluation's
reset seeds) and records, at every step, the margin of the declare action's Q-value over the
best move's and ``info["declare_reward"]`` (what declaring there would earn; ground truth,
for analysis only). Because the greedy path up to the first step whose margin exceeds
``-delta`` is the same for every delta >= 0, one rollout gives the exact outcome of each rule
"declare once Q(declare) > max Q(move) - delta" (delta 0 is the greedy policy itself), and
the oracle: the episodes whose greedy path passes any state where declaring would win, the
most that any stopping rule on this policy can reach.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

DELTAS = (0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0)


def rollouts(env, agent, n: int, seed: int) -> list[dict]:
    """Per episode: the greedy path's (margin, declare_reward) per step and its outcome."""
    d = env.declare_action
    out = []
    for i in range(n):
        obs, info = env.reset(seed=seed + i, options={"site": i % len(env.sites)})
        margins, rewards = [], []
        terminated = truncated = False
        while not (terminated or truncated):
            q = agent.q_values(obs)
            margins.append(float(q[d] - np.max(np.delete(q, d))))
            rewards.append(float(info["declare_reward"]))
            obs, _, terminated, truncated, info = env.step(int(np.argmax(q)))
        out.append({"margins": margins, "declare_rewards": rewards, "success": bool(info["success"]),
                    "declared": bool(info["declared"])})
    return out


def stopping_rule(episodes: list[dict], delta: float) -> dict:
    """Wins, declarations and mean steps of "declare at the first margin > -delta"."""
    wins = declared = steps = 0
    for e in episodes:
        hit = next((k for k, m in enumerate(e["margins"]) if m > -delta), None)
        if hit is None:
            steps += len(e["margins"])
            continue
        declared += 1
        wins += e["declare_rewards"][hit] > 0
        steps += hit + 1
    return {"delta": delta, "wins": wins, "declared": declared, "mean_steps": steps / len(episodes)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--stage", default=None, help="the DQN's stage directory (default: the headline's)")
    ap.add_argument("--split", default="val")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--episodes", type=int, default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="the config overrides the stage was trained with (repeatable)")
    args = ap.parse_args()

    from pipelines.agents.policies import load_policy
    from pipelines.stages.train_agent import make_env
    from pipelines.config import resolve_config
    from pipelines.generate.dataset import with_dataset_config

    run_dir = Path(args.run_dir)
    cfg = with_dataset_config(resolve_config(args.preset, [], args.set), run_dir)
    stage = args.stage or f"agent/dqn-{cfg.survey.reward}-decay"
    env = make_env(cfg, run_dir, args.split, cfg.survey.reward)
    agent = load_policy(run_dir / stage, env, cfg).agent
    n = args.episodes or cfg.agent.eval_episodes
    t0 = time.perf_counter()
    eps = rollouts(env, agent, n, cfg.agent.eval_seed)
    rules = [stopping_rule(eps, d) for d in DELTAS]
    oracle = sum(any(r > 0 for r in e["declare_rewards"]) for e in eps)
    print(f"{stage} on {n} {args.split} episodes ({time.perf_counter() - t0:.0f} s): greedy wins "
          f"{sum(e['success'] for e in eps)}, declares {sum(e['declared'] for e in eps)}; "
          f"oracle stopping on the greedy paths: {oracle}")
    print(f"{'delta':>6s} {'wins':>5s} {'declared':>9s} {'steps':>6s}")
    for r in rules:
        print(f"{r['delta']:6.2f} {r['wins']:5d} {r['declared']:9d} {r['mean_steps']:6.1f}")
    out = run_dir / "agent" / "variants" / f"stopping-rule-{Path(stage).name}-{args.split}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"stage": stage, "split": args.split, "episodes": n, "oracle_wins": oracle,
                               "rules": rules}, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
