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
import warnings

from pipelines.vocabulary import ENV_ID

ENTRY_POINT = "pipelines.stages.upstream:survey_env"


def register_survey_env() -> None:
    """Register :data:`ENV_ID` with Gymnasium (once; imports Gymnasium)."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=ENTRY_POINT, kwargs={"split": "train"})


class _HookedLoader(importlib.abc.Loader):
    """``loader`` of one module, running ``after`` once that module has been executed; every
    other attribute (resource readers and the like) is the wrapped loader's."""

    def __init__(self, loader, after) -> None:
        self._loader, self._after = loader, after

    def __getattr__(self, name):
        return getattr(self._loader, name)

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module) -> None:
        self._loader.exec_module(module)
        self._after()


class _AfterImport(importlib.abc.MetaPathFinder):
    """Runs ``hook`` right after the top-level module ``name`` has been imported, then leaves
    ``sys.meta_path``. A spec asked for without an import (``importlib.util.find_spec``) is
    answered without the hook being spent: the finder stays for the real import."""

    def __init__(self, name: str, hook) -> None:
        self.name, self.hook, self._busy = name, hook, False

    def find_spec(self, fullname, path=None, target=None):
        if fullname != self.name or self._busy:
            return None
        self._busy = True
        try:
            spec = importlib.util.find_spec(fullname)
        finally:
            self._busy = False
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        spec.loader = _HookedLoader(spec.loader, self._done)
        return spec

    def _done(self) -> None:
        if self in sys.meta_path:
            sys.meta_path.remove(self)
        try:
            self.hook()
        except Exception as exc:  # never break the user's import of the library itself
            warnings.warn(f"acgpr could not register its Gymnasium environment: {exc}", RuntimeWarning,
                          stacklevel=2)


def register_when_gymnasium_loads() -> None:
    """Register now if Gymnasium is imported, else as soon as it is."""
    if "gymnasium" in sys.modules:
        register_survey_env()
        return
    if not any(isinstance(f, _AfterImport) for f in sys.meta_path):
        sys.meta_path.insert(0, _AfterImport("gymnasium", register_survey_env))
    if "gymnasium" in sys.modules:  # imported by another thread meanwhile
        register_survey_env()
