"""The survey environment's Gymnasium id, registered without importing Gymnasium eagerly.

``import pipelines`` must make ``gymnasium.make("acgpr/Survey-v0")`` work (:data:`ENV_ID`), but
most of the package (the FDTD engine behind ``acgpr simulate``, the settings) never needs
Gymnasium, whose import costs more than NumPy's. So the id is registered at once when
Gymnasium is already imported, and otherwise right after Gymnasium's own import completes,
whichever comes first (a one-shot finder on ``sys.meta_path``).
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys

from pipelines.vocabulary import ENV_ID

ENTRY_POINT = "pipelines.stages.upstream:survey_env"


def register_survey_env() -> None:
    """Register :data:`ENV_ID` with Gymnasium (once; imports Gymnasium)."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=ENTRY_POINT, kwargs={"split": "train"})


class _AfterImport(importlib.abc.MetaPathFinder):
    """Runs ``hook`` right after the top-level module ``name`` has been executed, then leaves."""

    def __init__(self, name: str, hook) -> None:
        self.name, self.hook = name, hook

    def find_spec(self, fullname, path=None, target=None):
        if fullname != self.name:
            return None
        if self in sys.meta_path:
            sys.meta_path.remove(self)
        spec = importlib.util.find_spec(fullname)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        run, hook = spec.loader.exec_module, self.hook

        def exec_then_hook(module):
            run(module)
            hook()

        spec.loader.exec_module = exec_then_hook  # type: ignore[method-assign]
        return spec


def register_when_gymnasium_loads() -> None:
    """Register now if Gymnasium is imported, else as soon as it is."""
    if "gymnasium" in sys.modules:
        register_survey_env()
    elif not any(isinstance(f, _AfterImport) for f in sys.meta_path):
        sys.meta_path.insert(0, _AfterImport("gymnasium", register_survey_env))
