"""The pipe-physics probe (docs/design.md section 4; results in docs/experiments.md).

    python benchmarks/pipe_physics.py canonical   [--out data/probe]
    python benchmarks/pipe_physics.py convergence [--out data/probe]
    python benchmarks/pipe_physics.py simulate    [--triplets 480] [--out data/probe]
    python benchmarks/pipe_physics.py separability [--out data/probe]
    python benchmarks/pipe_physics.py cost        [--out data/probe]
    python benchmarks/pipe_physics.py summary     [--out data/probe]

Each part prints its table as markdown and writes it (``<part>.json`` and ``<part>.md``)
under ``--out``; ``simulate`` stores the random triplets' echoes (``triplets-<MHz>.npz``)
that ``separability`` reads. Everything is seeded: the same command gives the same numbers.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipelines.probe import study  # noqa: E402
from pipelines.probe.scene import GridRule, Soil  # noqa: E402

FREQUENCIES = [200e6, 250e6, 500e6, 1000e6, 1600e6]
CANONICAL_DEPTHS = (0.5, 1.5)
#: The issue's first look (#28): lossless-ish soils of eps_r 9 and 4.5, the pipe crown at 0.5 m.
FIRST_LOOK_SOILS = {"eps 9": Soil(9.0, 0.005), "dry sand eps 4.5": Soil(4.5, 0.002)}
CONVERGENCE_FREQUENCIES = [250e6, 500e6, 1000e6]
STUDY_FREQUENCIES = [250e6, 500e6, 1000e6]
#: The rule the random study runs with (chosen by the convergence study: docs/experiments.md).
STUDY_RULE = GridRule(12.0, 6.0)


def markdown(rows: list[dict], columns: list[str] | None = None) -> str:
    """Rows as a markdown table (the keys of the first row, or ``columns``)."""
    if not rows:
        return "(no rows)\n"
    cols = columns or list(rows[0])
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        out.append("| " + " | ".join(_fmt(r.get(c, "")) for c in cols) + " |")
    return "\n".join(out) + "\n"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) >= 1e4 or (v != 0 and abs(v) < 1e-3) else f"{v:g}"
    return str(v)


def save(out: Path, name: str, rows, text: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(rows, indent=1))
    (out / f"{name}.md").write_text(text)
    print(text)


def part_canonical(args) -> None:
    rows = study.canonical_rows(FREQUENCIES, STUDY_RULE, depths=CANONICAL_DEPTHS)
    first = study.canonical_rows([250e6, 500e6, 1000e6], STUDY_RULE, soils=FIRST_LOOK_SOILS)
    key = ["soil", "eps_soil", "sigma_soil", "depth_m", "frequency_mhz"]
    diffs = key + [k for k in rows[0] if k.startswith("diff ")]
    walls = key + [k for k in rows[0] if k.startswith("wall ")] + ["dx_mm", "seconds", "bscan_cell_updates"]
    amps = key + [k for k in rows[0] if k.startswith("amp ")]
    text = "".join(f"{title}\n\n" + markdown(r, c) + "\n" for title, r, c in (
        ("Echo differences (1 - peak normalised cross-correlation), canonical scenes:", rows, diffs),
        ("Peak echo / direct wave, canonical scenes:", rows, amps),
        ("Wall delays (measured vs 2 w sqrt(eps) / c, ns) and cost:", rows, walls),
        ("The first look's scenes (fixed soils, crown 0.5 m): differences", first, diffs),
        ("The first look's scenes: peak echo / direct wave", first, amps)))
    save(args.out, "canonical", {"canonical": rows, "first_look": first}, text)


def part_convergence(args) -> None:
    pipes = study.canonical_pipes()
    scenes = {k: pipes[k] for k in ("steel", "pvc_air", "concrete_air", "pvc_water", "concrete_water",
                                     "concrete_partial")}
    rows = study.convergence_rows(scenes, CONVERGENCE_FREQUENCIES)
    dry = {k: pipes[k] for k in ("steel", "pvc_air", "concrete_air")}
    rules = {k: v for k, v in study.CONVERGENCE_RULES.items() if v.water_cells_per_wavelength == 0}
    rows += study.convergence_rows(dry, [1600e6], rules=rules, reference=GridRule(20.0, 0.0, 2))
    save(args.out, "convergence", rows, markdown(rows))


def part_simulate(args) -> None:
    triplets = study.draw_triplets(args.triplets, seed=args.seed, depth=(study.DEPTH_BAND[0], args.depth_max))
    table = study.triplet_table(triplets)
    for f in args.frequencies:
        start = time.perf_counter()
        window = study.study_window(f, far_side=True, depth_max=args.depth_max)

        def progress(k, n, f=f, start=start):
            if k % 20 == 0 or k == n:
                print(f"  {f / 1e6:g} MHz: {k}/{n} triplets, {time.perf_counter() - start:.0f} s", flush=True)

        res = study.simulate_triplets(triplets, f, STUDY_RULE, window, progress=progress)
        args.out.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(args.out / f"triplets-{int(f / 1e6)}.npz", echoes=res.echoes, dt=res.dt,
                            frequency=f, eps_soil=res.eps_soil, sigma_soil=res.sigma_soil,
                            seconds=res.seconds, cell_updates=res.cell_updates, **table)


def part_summary(args) -> None:
    """Condensed tables of the parts already run under --out (docs/experiments.md quotes them)."""
    text = ""
    conv = args.out / "convergence.json"
    if conv.exists():
        text += "Grid convergence (aligned change vs reference, max over the group's scenes; early / whole window):\n\n"
        text += markdown(study.convergence_summary(json.loads(conv.read_text())))
    from pipelines.probe import separability

    for sep in sorted(args.out.glob("separability*.json")):
        rows = json.loads(sep.read_text())
        level = rows[0]["noise_db"] if rows else separability.NOISE_DB
        text += f"\nSeparability ({sep.name}), all scenes of each task (accuracy, Wilson 95 %, balanced):\n\n"
        text += markdown(separability.overall_table(rows))
        text += f"\nPVC vs concrete by contrast band |eps_soil - eps_wall|, noise {level:g} dB:\n\n"
        text += markdown(separability.band_table(rows, level))
        text += f"\nBy fill (PVC vs concrete, three classes), noise {level:g} dB:\n\n"
        text += markdown(separability.fill_table(rows, level))
    save(args.out, "summary", {}, text)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("part", choices=["canonical", "convergence", "simulate", "separability", "cost", "summary"])
    ap.add_argument("--out", type=Path, default=ROOT / "data" / "probe")
    ap.add_argument("--triplets", type=int, default=420)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--frequencies", type=float, nargs="+", default=[f / 1e6 for f in STUDY_FREQUENCIES],
                    help="MHz (simulate, separability)")
    ap.add_argument("--depth-max", type=float, default=study.DEPTH_BAND[1], help="deepest crown (m)")
    ap.add_argument("--no-cnn", action="store_true", help="separability: the logistic regressions only")
    ap.add_argument("--first", type=int, default=None, help="separability: the first N triplets of each file")
    ap.add_argument("--noise", type=float, nargs="+", default=None,
                    help="separability: noise levels, dB of the direct wave (the CNN at the first; "
                         "default -60 -40 -80, written to separability.json; others to separability_noise<...>.json)")
    args = ap.parse_args(argv)
    args.frequencies = [f * 1e6 for f in args.frequencies]
    {"canonical": part_canonical, "convergence": part_convergence, "simulate": part_simulate,
     "separability": part_separability, "cost": part_cost, "summary": part_summary}[args.part](args)


def part_separability(args) -> None:
    from pipelines.probe import separability

    levels = tuple(args.noise) if args.noise else (separability.NOISE_DB, -40.0, -80.0)
    rows = separability.study_rows(args.out, args.frequencies, seed=args.seed, noise_levels=levels,
                                   with_cnn=not args.no_cnn, n_triplets=args.first)
    name = "separability" + ("" if not args.noise else "_noise" + "_".join(f"{abs(n):g}" for n in args.noise))
    save(args.out, name, rows, markdown(rows))


def part_cost(args) -> None:
    from pipelines.probe import cost
    from pipelines.probe.scene import Pipe, concrete_wall, soil_at

    measured = []
    pipe = Pipe("concrete", 0.4, concrete_wall(0.4), 8.0, 0.03, "water")
    for f in FREQUENCIES:
        updates, seconds = cost.measure_bscan(f, soil_at(0.5, 0.2, 0.10, f), pipe, 0.8, STUDY_RULE,
                                              n_traces=8)
        measured.append({"frequency_mhz": f / 1e6, "traces": 8, "cell_updates": float(f"{updates:.3g}"),
                         "seconds": round(seconds, 1), "Mcells/s": round(updates / seconds / 1e6)})
    rate = sum(m["cell_updates"] for m in measured) / sum(m["seconds"] for m in measured)
    rows = cost.preset_rows(rate)
    text = ("Measured B-scans (moist soil, 0.4 m water-filled concrete pipe at 0.8 m, 2 m line):\n\n"
            + markdown(measured) + f"\nRate used below: {rate / 1e6:.0f} Mcells/s\n\n" + markdown(rows))
    save(args.out, "cost", {"measured": measured, "rate": rate, "presets": rows}, text)


if __name__ == "__main__":
    main()
