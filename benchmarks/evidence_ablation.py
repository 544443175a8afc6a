"""The evidence ablation on the survey baselines (docs/experiments.md, "evidence over an episode").

    python benchmarks/evidence_ablation.py data/quick [--split val] [--episodes 100] [--gates 0,0.5,1] \
        [--tau 1.0] [--belief-only]

Evaluates the sweep heuristic and the offline raster on the run's ``--split`` sites ("val" to
choose a setting, "test" to report it) for each of last window / belief (``survey.evidence``,
at each ``survey.belief_gate`` of ``--gates``) x raw / calibrated classifier probabilities,
with the quick preset's survey and baseline settings, and prints success (three-class and
metal vs non-metal), material accuracy, the declared rate, the mean views fused and the mean
steps. No training: it needs a run directory whose build-roi and train-classifier stages are
done.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--split", default="test", help="sites: val (to choose) or test (to report)")
    ap.add_argument("--episodes", type=int, default=None, help="episodes per method (default: the preset's)")
    ap.add_argument("--gates", default="0", help="comma-separated survey.belief_gate values of the belief rows")
    ap.add_argument("--tau", type=float, default=None,
                    help="the belief's independence correction in [0, 1] (default: the run's, classifier.json)")
    ap.add_argument("--belief-only", action="store_true", help="leave out the last-window rows")
    args = ap.parse_args()
    try:
        gates = [float(g) for g in args.gates.split(",")]
    except ValueError:
        gates = [-1.0]
    if not all(0 <= g <= 1 for g in gates):
        raise SystemExit(f"error: --gates {args.gates!r}: expected comma-separated numbers in [0, 1]")
    if args.tau is not None and not 0 <= args.tau <= 1:
        raise SystemExit(f"error: --tau {args.tau}: expected a number in [0, 1]")

    from pipelines.agents.baselines import RasterSurvey, SweepHeuristic
    from pipelines.agents.evaluate import evaluate_policy
    from pipelines.stages.train_agent import make_env
    from pipelines.config import resolve_config
    from pipelines.stages.upstream import load_perception

    base = resolve_config(args.preset, [], [])
    a = base.agent
    n = args.episodes or a.eval_episodes
    print(f"{'setting':40s} {'method':10s} {'success':>8s} {'metal':>7s} {'material':>9s} {'declared':>9s} "
          f"{'views':>6s} {'steps':>6s}")
    rows = ([] if args.belief_only else [(False, 0.0)]) + [(True, g) for g in gates]
    for evidence, gate in rows:
        for calibrated in (False, True):
            cfg = replace(base, survey=replace(base.survey, evidence=evidence, belief_gate=gate))
            perception = load_perception(args.run_dir, calibrated=calibrated)
            if args.tau is not None:
                perception.tempering = args.tau
            env = make_env(cfg, args.run_dir, args.split, "gain", perception=perception)
            tau = f" tau {perception.tempering:.2f}" if evidence else ""
            setting = (f"{f'belief gate {gate:g}{tau}' if evidence else 'last window'}, "
                       f"{'calibrated' if calibrated else 'raw softmax'}")
            for name, pol in (("heuristic", SweepHeuristic(slow_ri=a.heuristic_slow_ri, pass_m=a.heuristic_pass_m,
                                                            shift_m=a.heuristic_shift_m,
                                                            declare_ri=a.heuristic_declare_ri)),
                              ("raster", RasterSurvey(spacing=a.raster_spacing, window=a.raster_window))):
                t = time.perf_counter()
                res = evaluate_policy(env, pol, n, seed=a.eval_seed, name=name)
                s = res["summary"]
                declared = [r for r in res["episodes"] if r["declared"]]
                views = sum(r["views"] for r in declared) / len(declared) if declared else 0.0
                ma = s["material_accuracy"]
                print(f"{setting:40s} {name:10s} {s['success_rate']:8.1%} {s['success_rate_metal']:7.1%} "
                      f"{'n/a' if ma is None else f'{ma:.1%}':>9s} {s['declared_rate']:9.1%} "
                      f"{views:6.2f} {s['mean_steps']:6.1f}"
                      f"  ({time.perf_counter() - t:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
