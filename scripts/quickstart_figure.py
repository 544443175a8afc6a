"""docs/figures/quickstart_detect.png: the README quickstart's two detections side by side
(the simulated gprMax cylinder, left; P-GPR's IECAS_0090, right), each overlay scaled to 512 rows.

    python scripts/quickstart_figure.py [--out docs/figures/quickstart_detect.png]

Runs the quickstart's commands through the installed CLI (`acgpr simulate`, `acgpr detect`) in a
temporary directory, so the figure shows what the shipped model reports today."""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _acgpr(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "acgpr_cli.main", *args], check=True, cwd=ROOT)


def main(argv: list[str] | None = None) -> int:
    import cv2
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "figures" / "quickstart_detect.png")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        _acgpr("simulate", "examples/cylinder_Bscan_2D.in", "-n", "60", "--out", str(t / "cylinder.npz"))
        _acgpr("detect", str(t / "cylinder.npz"), "-o", str(t / "cylinder.png"))
        _acgpr("detect", "tests/data/pgpr/IECAS_0090.png", "-o", str(t / "iecas.png"))
        panels = []
        for name in ("cylinder.png", "iecas.png"):
            img = cv2.imread(str(t / name), cv2.IMREAD_COLOR)
            panels.append(cv2.resize(img, (int(round(img.shape[1] * 512 / img.shape[0])), 512),
                                     interpolation=cv2.INTER_NEAREST))
        cv2.imwrite(str(args.out), np.hstack(panels))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
