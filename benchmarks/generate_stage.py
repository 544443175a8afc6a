"""The generate stage of the working tree against the same stage at another git revision,
command line to command line, on the same shards of the same dataset.

    python benchmarks/generate_stage.py --against REV [--world paper|quick] [--shards 3] [--start 1] [--rounds 2]
    python benchmarks/generate_stage.py --against REV --shards 0 --rounds 1   # the whole stage

Checks ``REV`` out into a temporary git worktree and runs ``acgpr generate --preset quick
--shard K/N`` there and in the working tree, one fresh process per run, the two sides
alternating (A B, then B A, ...) so that a machine whose pace drifts slows both alike; each run
writes to its own empty data directory, so every run simulates. Each job K of N is one shard
of the dataset (N: the dataset's shard count); ``--shards S`` takes S of them from shard
``--start`` (1-based), and
``--shards 0`` runs the whole stage, every shard in one process a side.

``--world paper`` (the default) runs the quick preset as it was before the utilities world
(docs/design.md section 4): on a side whose presets have the utilities world
(``pipelines.config.presets.QUICK_WORLD``), ``--preset quick`` with a TOML file that sets each
field that world overrides back to its dataclass default, the paper world at the quick scale;
on a side from before it (``REV`` older than commit ``ca44121``), its plain ``--preset quick``.
``--world quick`` runs the plain quick preset on both sides (for a ``REV`` that already has
the utilities world).

Prints each run's wall seconds (process start to exit) and its engine seconds per scene (the
stage's own ``cost per scene`` line), the summed wall seconds of each side and their ratio, and
which arrays of each shard differ between the two sides (none: the same bytes). Nothing is kept.
A revision before commit ``3407fe8`` draws scene truth with numpy's float64 power, whose
AVX-512 routine differs in the last bit from the C library's: on such a CPU run with
``NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL"`` in the environment to compare truth arrays too
(docs/robustness.md, "The same numbers on every CPU"). Compare ratios, not seconds, on a shared
machine.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = "import sys; sys.argv[0] = 'acgpr'; from acgpr_cli.main import app; app()"
COST = re.compile(r"cost per scene: ([0-9.]+) s engine time")


def paper_world_toml() -> str:
    """TOML overrides that turn this tree's quick preset back into the paper world at the quick
    scale: every generate field :data:`QUICK_WORLD` sets, at its dataclass default."""
    import dataclasses

    from pipelines.config import GenerateConfig
    from pipelines.config.presets import QUICK_WORLD

    defaults = GenerateConfig()

    def value(v) -> str:
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, (tuple, list)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, bool):
            return "true" if v else "false"
        return repr(v)

    lines = ["[generate]"]
    lines += [f"{k} = {value(getattr(defaults, k))}" for k in QUICK_WORLD if k != "scenes"]
    scenes = dataclasses.asdict(defaults.scenes)
    lines += ["[generate.scenes]"] + [f"{k} = {value(scenes[k])}" for k in QUICK_WORLD.get("scenes", {})]
    return "\n".join(lines) + "\n"


def shard_count(config_files: list[Path]) -> int:
    from pipelines.config import resolve_config
    from pipelines.generate.shards import shard_ranges
    from pipelines.scenes import sample_scenes

    gcfg = resolve_config("quick", config_files).generate
    return len(shard_ranges(len(sample_scenes(gcfg)), gcfg.shard_size))


def run_side(tree: Path, extra: list[str], job: str | None, data_dir: Path) -> tuple[float, float]:
    """(wall seconds, engine seconds per scene) of one ``acgpr generate`` run in ``tree``:
    job ``"K/N"``, or every shard when None."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, "-c", LAUNCH, "generate", "--preset", "quick", *extra, "--run", "q",
           *(["--shard", job] if job else []), "--data-dir", str(data_dir), "--no-progress"]
    start = time.perf_counter()
    done = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"error: acgpr generate failed in {tree}:\n{done.stderr[-2000:]}")
    cost = COST.search(done.stdout + done.stderr)
    if cost is None:
        raise SystemExit(f"error: acgpr generate --shard {job} in {tree} simulated nothing:\n{done.stdout[-1000:]}")
    return wall, float(cost.group(1))


def differing_arrays(a: Path, b: Path) -> list[str]:
    shards_a = sorted(a.glob("q/scenes/shard-*.npz"))
    shards_b = sorted(b.glob("q/scenes/shard-*.npz"))
    if [p.name for p in shards_a] != [p.name for p in shards_b] or not shards_a:
        return ["(different shard files)"]
    out = set()
    for pa, pb in zip(shards_a, shards_b):
        with np.load(pa) as x, np.load(pb) as y:
            out |= set(x.files) ^ set(y.files)
            out |= {k for k in set(x.files) & set(y.files) if not np.array_equal(x[k], y[k])}
    return sorted(out)


def warm_up(tree: Path) -> None:
    """Build (or find in the cache) the tree's native libraries outside the timed runs."""
    code = "from pipelines.physics.solver_native import native_available; assert native_available()"
    subprocess.run([sys.executable, "-c", code], cwd=tree, env={**os.environ, "PYTHONPATH": str(tree)},
                   check=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", required=True, help="git revision whose generate stage is the baseline")
    ap.add_argument("--world", choices=("paper", "quick"), default="paper",
                    help="paper: the quick preset before the utilities world; quick: the quick preset as is")
    ap.add_argument("--shards", type=int, default=3, help="shards of the dataset to time (0: the whole stage)")
    ap.add_argument("--start", type=int, default=1, help="the first shard timed (1-based)")
    ap.add_argument("--rounds", type=int, default=2, help="timed runs of each side per shard")
    args = ap.parse_args()
    if args.shards < 0 or args.rounds < 1 or args.start < 1:
        raise SystemExit("error: --shards must be at least 0, --rounds and --start at least 1")
    with tempfile.TemporaryDirectory(prefix="acgpr-stage-") as tmp:
        tmp_path = Path(tmp)
        base = tmp_path / "base"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), args.against],
                       check=True, capture_output=True)
        try:
            extra: dict[Path, list[str]] = {base: [], ROOT: []}
            configs: list[Path] = []
            if args.world == "paper":
                toml = tmp_path / "paper_world.toml"
                toml.write_text(paper_world_toml())
                configs = [toml]
                for tree in extra:
                    if "QUICK_WORLD" in (tree / "pipelines" / "config" / "presets.py").read_text():
                        extra[tree] = ["--config", str(toml)]
            n = shard_count(configs)
            if args.shards and args.start + args.shards - 1 > n:
                raise SystemExit(f"error: --start {args.start} with --shards {args.shards} goes past the "
                                 f"dataset's {n} shards")
            sides = {"base": (base, extra[base]), "here": (ROOT, extra[ROOT])}
            for tree, _ in sides.values():
                warm_up(tree)
            report(sides, n, args, tmp_path)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
                           capture_output=True)


def report(sides: dict, n: int, args, tmp_path: Path) -> None:
    walls = {s: 0.0 for s in sides}
    what = f"{args.shards} from shard {args.start}" if args.shards else "all in one run"
    print(f"{args.world} world, quick scale: {n} shards, {what}; {args.rounds} rounds each side "
          f"(base: {args.against}, here: the working tree)")
    print(f"{'round':>5} {'shard':>5} {'side':>5} {'wall s':>7} {'engine s/scene':>15}")
    differing: set[str] = set()
    for r in range(args.rounds):
        dirs = {}
        for k in range(args.start, args.start + args.shards) if args.shards else [0]:
            order = list(sides) if (r + k) % 2 == 0 else list(sides)[::-1]
            for side in order:
                tree, extra = sides[side]
                data_dir = tmp_path / f"{side}-r{r}"
                wall, engine = run_side(tree, extra, f"{k}/{n}" if k else None, data_dir)
                walls[side] += wall
                dirs[side] = data_dir
                print(f"{r:>5} {k or 'all':>5} {side:>5} {wall:7.1f} {engine:15.2f}")
        differing |= set(differing_arrays(dirs["base"], dirs["here"]))
    print(f"summed wall: base {walls['base']:.1f} s, here {walls['here']:.1f} s: "
          f"here is {walls['base'] / walls['here']:.2f}x the base")
    print("arrays that differ between the sides: " + (", ".join(sorted(differing)) or "none (the same bytes)"))


if __name__ == "__main__":
    main()
