"""Entry point of the ``acgpr`` console script."""

from __future__ import annotations

import typer

from . import bench, generate, show, simulate
from .errors import show_warnings_plainly

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="acgpr: autonomous cognitive GPR toolkit (FDTD engine, datasets, RoI, classifier, agents).")
app.command("simulate")(simulate.simulate)
app.command("bench")(bench.bench)
app.command("generate")(generate.generate)
app.command("show")(show.show)


@app.callback()
def _main() -> None:
    show_warnings_plainly()


if __name__ == "__main__":
    app()
