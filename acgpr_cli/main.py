"""Entry point of the ``acgpr`` console script."""

from __future__ import annotations

import typer

from . import bench, generate, show, simulate
from . import train_classifier
from . import build_roi
from . import detect
from . import train_agent
from . import evaluate, run
from .errors import show_warnings_plainly

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="acgpr: autonomous cognitive GPR toolkit (FDTD engine, datasets, RoI, classifier, agents).")
app.command("simulate")(simulate.simulate)
app.command("bench")(bench.bench)
app.command("generate")(generate.generate)
app.command("show")(show.show)
app.command("build-roi")(build_roi.build_roi)
app.command("train-classifier")(train_classifier.train_classifier)
app.command("detect")(detect.detect)
app.command("train-agent")(train_agent.train_agent)
app.command("evaluate")(evaluate.evaluate)
app.command("run")(run.run)


@app.callback()
def _main() -> None:
    show_warnings_plainly()


if __name__ == "__main__":
    app()
