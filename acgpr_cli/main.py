"""Entry point of the ``acgpr`` console script.

Commands load lazily: ``acgpr --help`` imports none of them, and ``acgpr simulate`` imports the
engine and not torch, the classifier or the agents. Each command is a function in its own
module (``COMMANDS``: name -> module, function, one-line help); the module is imported and the
function turned into a click command by Typer only when the command runs or shows its help.
"""

from __future__ import annotations

import importlib

from typer.core import TyperCommand, TyperGroup

#: name -> (module of acgpr_cli, function, the one line ``acgpr --help`` shows).
COMMANDS: dict[str, tuple[str, str, str]] = {
    "simulate": ("simulate", "simulate", "Run an FDTD model (gprMax .in or acgpr TOML): A-scan or B-scan."),
    "bench": ("bench", "bench", "Engine throughput in Mcells/s per backend."),
    "generate": ("generate", "generate", "Generate (or resume) a preset's B-scan dataset: data/RUN/scenes."),
    "show": ("show", "show", "Draw one B-scan with its labels."),
    "convert": ("convert", "convert", "Convert a field file (DZT, DT1, rd3/rd7, SEG-Y) to npz, PNG or SEG-Y."),
    "build-roi": ("build_roi", "build_roi", "Calibrate and score the entropy RoI detector: data/RUN/roi."),
    "train-classifier": ("train_classifier", "train_classifier", "Train the material CNN: data/RUN/classifier."),
    "train-detector": ("train_detector", "train_detector",
                       "Train the learned B-scan detector on P-GPR (pgpr: sim-pretrained; pgpr-long: the shipped "
                       "model; finetune: the shipped model on your labels): data/RUN/detector."),
    "detect": ("detect", "detect", "Find hyperbolas (steel / pipe) in B-scan files with the learned detector."),
    "train-agent": ("train_agent", "train_agent", "Train the survey agents: data/RUN/agent."),
    "evaluate": ("evaluate", "evaluate", "The paper's experiments and the report: data/RUN/report."),
    "run": ("run", "run", "Every stage of a preset, each skipped when current."),
    "make-site-bank": ("make_site_bank", "make_site_bank",
                       "Pack a finished run's sites and perceptor into a site bank for acgpr/Survey-v0."),
}


def _plain_help(option):
    from .coercion import plain_param

    if option is not None:
        plain_param(option)
    return option


class PlainCommand(TyperCommand):
    """Typer's command class, its ``--help`` flag given the plain coercion of coercion.py."""

    def get_help_option(self, ctx):
        return _plain_help(super().get_help_option(ctx))


class LazyGroup(TyperGroup):
    """A Typer group whose commands are imported on first use (module docstring); Typer's own
    group class (Typer carries its own click), so ``typer.Exit`` and its error display behave as
    in any Typer app. The values of the commands' options are read without pydantic where
    Typer's reading of them is plain (coercion.py)."""

    def get_help_option(self, ctx):
        return _plain_help(super().get_help_option(ctx))

    def list_commands(self, ctx) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx, name: str):
        if name not in COMMANDS:
            return None
        import typer
        import typer.main

        module, function, _ = COMMANDS[name]
        fn = getattr(importlib.import_module(f"acgpr_cli.{module}"), function)
        from .coercion import plain_coercion

        app = typer.Typer(add_completion=False)
        app.command(name, cls=PlainCommand)(fn)
        command = typer.main.get_command(app)
        plain_coercion(command)  # str / int / float / Path values without pydantic (coercion.py)
        return command

    def format_commands(self, ctx, formatter) -> None:
        with formatter.section("Commands"):
            formatter.write_dl([(name, help_) for name, (_, _, help_) in COMMANDS.items()])


def _main() -> None:
    from .errors import show_warnings_plainly
    from .signals import stop_children_on_sigterm

    show_warnings_plainly()
    stop_children_on_sigterm()


# rich_markup_mode=None: the plain help layout, which lists the commands from COMMANDS (Typer's
# rich layout would import every command to describe it)
app = LazyGroup(name="acgpr", callback=_main, no_args_is_help=True, rich_markup_mode=None,
                help="acgpr: autonomous cognitive GPR toolkit (FDTD engine, datasets, RoI, classifier, "
                     "detector, agents).")


if __name__ == "__main__":
    app()
