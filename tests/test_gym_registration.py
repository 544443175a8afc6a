"""``import pipelines`` registers acgpr/Survey-v0 whichever of it and Gymnasium comes first,
and the engine's modules do not pay for importing Gymnasium."""

import subprocess
import sys

import pytest

CHECK = "print('acgpr/Survey-v0' in gym.registry, 'gymnasium' in sys.modules)"


@pytest.mark.parametrize("imports", [
    "import gymnasium as gym, pipelines",
    "import pipelines, gymnasium as gym",
    "import pipelines.physics.simulate; import gymnasium as gym",
    # a library asking whether Gymnasium is installed, without importing it, spends nothing
    "import importlib.util, pipelines; importlib.util.find_spec('gymnasium'); import gymnasium as gym",
])
def test_the_id_is_registered_in_either_import_order(imports):
    out = subprocess.run([sys.executable, "-c", f"import sys; {imports}; {CHECK}"],
                         capture_output=True, text=True, check=True).stdout.split()
    assert out == ["True", "True"]


def test_the_engine_does_not_import_gymnasium():
    code = "import sys, pipelines.physics.simulate, pipelines.config; print('gymnasium' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
