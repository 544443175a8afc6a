"""Train and compare variants of one learned survey policy at the headline's budget
(docs/experiments.md: SB3's tuning on the val sites, the ablation of our DQN's additions).

    python benchmarks/agent_variants.py data/quick --policy sb3 --split val \\
        --variant "lr 1e-4:agent.sb3_learning_rate=1e-4" \\
        --variant "explore 0.25:agent.sb3_exploration_fraction=0.25"
    python benchmarks/agent_variants.py data/quick --policy dqn --split test \\
        --variant "no counterfactual declarations:agent.dqn.counterfactual_declare=false" \\
        --variant "1-step returns:agent.dqn.n_step=1"

Each ``--variant "NAME:KEY=VALUE;KEY=VALUE"`` is the preset's config with those ``--set``
overrides. The variant "headline" (no overrides, always first) is the run's own headline
training (``agent/<policy>-<reward>-decay``, cached when current); the others train into
``agent/variants/<policy>-<name>/`` (each cached by its manifest), ``--workers`` at a time.
Every variant is then evaluated greedily on ``--episodes`` episodes of the ``--split`` sites
("val" to tune, "test" to report) with the same reset seeds, and the table is printed and
merged into ``agent/variants/<policy>-<split>.json`` (a variant evaluated again replaces its
row; the other calls' rows stay). The run's build-roi and train-classifier stages must be done.
"""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path


def parse_variant(text: str) -> tuple[str, dict[str, str]]:
    """``"NAME:KEY=VALUE;KEY=VALUE"`` -> (name, {key: value})."""
    name, _, sets = text.partition(":")
    if not name.strip() or not sets.strip():
        raise SystemExit(f"error: --variant {text!r}: expected NAME:KEY=VALUE[;KEY=VALUE]")
    out = {}
    for item in sets.split(";"):
        key, eq, value = item.partition("=")
        if not eq:
            raise SystemExit(f"error: --variant {text!r}: {item!r} is not KEY=VALUE")
        out[key.strip()] = value.strip()
    return name.strip(), out


def merge_rows(old: list[dict], new: list[dict]) -> list[dict]:
    """``old`` rows whose variant name is not in ``new``, in their order, then ``new``."""
    names = {r["variant"] for r in new}
    return [r for r in old if r.get("variant") not in names] + list(new)


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9.]+", "-", name).strip("-").lower()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--policy", choices=("dqn", "sb3", "qlearning"), required=True)
    ap.add_argument("--split", default="val", help="sites to evaluate on: val (tuning) or test (reporting)")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--variant", action="append", default=[], help="NAME:KEY=VALUE[;KEY=VALUE] (repeatable)")
    ap.add_argument("--episodes", type=int, default=None, help="episodes per variant (default: the preset's)")
    ap.add_argument("--workers", type=int, default=2, help="trainings at a time")
    args = ap.parse_args()

    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from pipelines.agents.evaluate import evaluate_policy
    from pipelines.agents.policies import load_policy
    from pipelines.stages.train_agent import make_env
    from pipelines.config import apply_overrides, resolve_config
    from pipelines.generate.dataset import with_dataset_config
    from pipelines.stages.agent_trainings import TrainJob, run_job

    run_dir = Path(args.run_dir)
    base = with_dataset_config(resolve_config(args.preset, [], []), run_dir)
    reward = base.survey.reward
    variants = [("headline", {}, f"agent/{args.policy}-{reward}-decay")]
    for text in args.variant:
        name, sets = parse_variant(text)
        variants.append((name, sets, f"agent/variants/{args.policy}-{_slug(name)}"))
    cfgs = [apply_overrides(base, sets) for _, sets, _ in variants]
    jobs = [TrainJob(args.policy, reward, "decay", 0, d, "variant") for _, _, d in variants]

    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, args.workers), mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(run_job, cfg, str(run_dir), job, False) for cfg, job in zip(cfgs, jobs)]
        trained = [f.result() for f in futures]
    print(f"trained {sum(not t['skipped'] for t in trained)} of {len(variants)} variants in "
          f"{time.perf_counter() - t0:.0f} s", flush=True)

    rows = []
    print(f"{'variant':40s} {'success':>8s} {'95 % CI':>10s} {'metal':>7s} {'material':>9s} {'declared':>9s} "
          f"{'steps':>6s} {'train s':>8s}")
    for cfg, (name, sets, d), t in zip(cfgs, variants, trained):
        env = make_env(cfg, run_dir, args.split, reward)
        n = args.episodes or cfg.agent.eval_episodes
        s = evaluate_policy(env, load_policy(run_dir / d, env, cfg), n, seed=cfg.agent.eval_seed, name=name)["summary"]
        ci = s["success_rate_ci95"]
        ma = s["material_accuracy"]
        rows.append({"variant": name, "overrides": sets, "stage_dir": d, "split": args.split,
                     "sites": len(env.sites), "skipped": t["skipped"], "steps": t["steps"], "train_s": t["train_s"],
                     **{k: s.get(k) for k in (
                         "episodes", "wins", "success_rate", "success_rate_ci95", "success_rate_metal",
                         "material_accuracy", "declared_rate", "mean_steps")}})
        print(f"{name:40s} {s['success_rate']:8.1%} {f'{100 * ci[0]:.0f}-{100 * ci[1]:.0f} %':>10s} "
              f"{s['success_rate_metal']:7.1%} {'n/a' if ma is None else f'{ma:.1%}':>9s} "
              f"{s['declared_rate']:9.1%} {s['mean_steps']:6.1f} {t['train_s'] or 0:8.0f}", flush=True)
    out = run_dir / "agent" / "variants" / f"{args.policy}-{args.split}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        old = json.loads(out.read_text()).get("variants", []) if out.exists() else []
    except (OSError, ValueError):
        old = []  # an unreadable earlier table is replaced, not merged
    out.write_text(json.dumps({"policy": args.policy, "split": args.split, "preset": args.preset,
                               "variants": merge_rows(old, rows)}, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
