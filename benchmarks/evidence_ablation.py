"""The evidence ablation on the survey baselines (docs/experiments.md, "evidence over an episode").

    python benchmarks/evidence_ablation.py data/quick [--episodes 100]

Evaluates the sweep heuristic and the offline raster on the run's test sites for each of
last window / belief (``survey.evidence``) x raw / calibrated classifier probabilities, with
the quick preset's survey and baseline settings, and prints success (three-class and metal vs
non-metal), material accuracy, the declared rate and the mean steps. No training: it needs a
run directory whose build-roi and train-classifier stages are done.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--episodes", type=int, default=None, help="episodes per method (default: the preset's)")
    args = ap.parse_args()

    from pipelines.agents.baselines import RasterSurvey, SweepHeuristic
    from pipelines.agents.evaluate import evaluate_policy
    from pipelines.agents.stage import make_env
    from pipelines.config import resolve_config
    from pipelines.survey import Perception

    base = resolve_config(args.preset, [], [])
    a = base.agent
    n = args.episodes or a.eval_episodes
    print(f"{'setting':32s} {'method':10s} {'success':>8s} {'metal':>7s} {'material':>9s} {'declared':>9s} {'steps':>6s}")
    for evidence in (False, True):
        for calibrated in (False, True):
            cfg = replace(base, survey=replace(base.survey, evidence=evidence))
            env = make_env(cfg, args.run_dir, "test", "gain",
                           perception=Perception.from_run(args.run_dir, calibrated=calibrated))
            setting = f"{'belief' if evidence else 'last window'}, {'calibrated' if calibrated else 'raw softmax'}"
            for name, pol in (("heuristic", SweepHeuristic(slow_ri=a.heuristic_slow_ri, pass_m=a.heuristic_pass_m,
                                                            shift_m=a.heuristic_shift_m,
                                                            declare_ri=a.heuristic_declare_ri)),
                              ("raster", RasterSurvey(spacing=a.raster_spacing, window=a.raster_window))):
                t = time.perf_counter()
                s = evaluate_policy(env, pol, n, seed=a.eval_seed, name=name)["summary"]
                ma = s["material_accuracy"]
                print(f"{setting:32s} {name:10s} {s['success_rate']:8.1%} {s['success_rate_metal']:7.1%} "
                      f"{'n/a' if ma is None else f'{ma:.1%}':>9s} {s['declared_rate']:9.1%} {s['mean_steps']:6.1f}"
                      f"  ({time.perf_counter() - t:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
