"""What the command line imports: `acgpr simulate` the engine and Typer, nothing heavy; `acgpr
--help` not even the engine. And acgpr_cli/coercion.py, which reads the options' values
without pydantic, gives every value what Typer's own (pydantic) coercion gives it.

Behavioural checks only (which modules a fresh interpreter loads; what a value becomes), no
timings.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "examples" / "cylinder_Bscan_2D.in"
#: libraries `acgpr simulate` has no use for (pydantic: Typer's value coercion, coercion.py)
HEAVY = ("torch", "matplotlib", "cv2", "scipy", "gymnasium", "pydantic", "rich", "sklearn", "skimage", "h5py")

_PROBE = """
import json, sys
from acgpr_cli.main import app
code = 0
try:
    app.main(args=sys.argv[1:], prog_name="acgpr")
except SystemExit as exc:
    code = exc.code
sys.stdout.flush()
print("\\nMODULES " + json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""


def loaded_by(*args: str, cwd: Path) -> tuple[int, set[str], str]:
    """(exit code, modules loaded, output) of ``acgpr ARGS`` in a fresh interpreter running this
    checkout."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    p = subprocess.run([sys.executable, "-c", _PROBE, *args], capture_output=True, text=True, cwd=cwd,
                       env=env, timeout=300)
    assert "MODULES " in p.stdout, p.stderr
    out, _, tail = p.stdout.rpartition("MODULES ")
    report = json.loads(tail)
    return report["code"], set(report["modules"]), out + p.stderr


def top_level(modules: set[str]) -> set[str]:
    return {m.split(".")[0] for m in modules}


def test_simulate_imports_the_engine_and_nothing_heavy(tmp_path):
    code, modules, out = loaded_by("simulate", str(MODEL), "-n", "2", "--out", str(tmp_path / "b.npz"),
                                   cwd=tmp_path)
    assert code == 0, out
    assert (tmp_path / "b.npz").is_file() and "2 trace(s)" in out
    assert "pipelines.physics.solver_native" in modules  # it did run the engine
    assert not top_level(modules) & set(HEAVY), sorted(top_level(modules) & set(HEAVY))
    assert "pipelines.config" not in modules  # the settings of the other stages (errors.py)


def test_simulate_errors_still_read_plainly_without_heavy_imports(tmp_path):
    code, modules, out = loaded_by("simulate", str(tmp_path / "missing.in"), cwd=tmp_path)
    assert code == 2 and "error: " in out and "model file not found" in out
    code, modules, out = loaded_by("simulate", str(MODEL), "-n", "abc", cwd=tmp_path)
    assert code == 2 and "Invalid value for '-n'" in out  # Typer's own message (pydantic's text)


def test_detect_on_a_picture_imports_neither_torch_nor_the_settings(tmp_path):
    """`acgpr detect` on a P-GPR image: the numpy network, cv2 for the picture, no torch, no
    matplotlib and no settings layer (whose import the 1 s budget of one detection cannot spare);
    a bad option still reads as one plain error."""
    image = ROOT / "tests" / "data" / "pgpr" / "IECAS_0090.png"
    code, modules, out = loaded_by("detect", str(image), "-o", str(tmp_path / "o.png"), cwd=tmp_path)
    assert code == 0 and "box(es)" in out and (tmp_path / "o.png").is_file(), out
    assert "pipelines.detector.numpy_net" in modules
    assert not top_level(modules) & {"torch", "matplotlib", "scipy", "gymnasium", "pydantic"}
    assert "pipelines.config" not in modules and "pipelines.physics.model" not in modules
    code, modules, out = loaded_by("detect", str(image), "--score-threshold", "2", cwd=tmp_path)
    assert code == 2 and "error: --score-threshold must lie in [0, 1]" in out and "Traceback" not in out


def test_help_imports_no_command(tmp_path):
    code, modules, out = loaded_by("--help", cwd=tmp_path)
    assert code == 0 and "simulate" in out
    assert not top_level(modules) & {"numpy", "pipelines", *HEAVY}


# ---- coercion.py against Typer's own coercion ------------------------------------------------

SAMPLES = {
    str: ["", "abc", " x ", "-", "1"],
    int: ["0", "7", "-3", "007", "+3", " 4 ", "1_000", "1.0", "1e3", "abc", "", "-", "99999999999999999999",
          "123456789012345678", 5, -2],
    float: ["0", "0.5", ".5", "5.", "-1e-3", "1E5", "1e+5", "inf", "nan", " 1 ", "1_0", "abc", "", ".", "-",
            2, 2.5],
    bool: [True, False, "true", "0", "", "maybe"],
}


def _outcome(fn):
    try:
        value = fn()
    except Exception as exc:  # noqa: BLE001 - the message is what is compared
        return ("error", type(exc).__name__, str(exc))
    if isinstance(value, float) and math.isnan(value):
        return ("nan",)
    return ("value", type(value).__name__, value)


def _commands():
    import typer._click as click

    from acgpr_cli.main import COMMANDS, app

    ctx = click.Context(app, info_name="acgpr")
    for name in COMMANDS:
        command = app.get_command(ctx, name)
        yield name, command, click.Context(command, info_name=name, parent=ctx)


def test_plain_coercion_gives_what_typer_gives(tmp_path):
    coercion = pytest.importorskip("acgpr_cli.coercion")
    if coercion.RuntimeParam is None:
        pytest.skip("this Typer coerces without pydantic; coercion.py does nothing")
    from typer._coercion import build_runtime_param

    a_file = tmp_path / "f.txt"
    a_file.write_text("x")
    paths = ["", ".", "a/b", "-", "~/x", str(tmp_path), str(a_file), str(tmp_path / "missing")]
    checked = 0
    for name, command, ctx in _commands():
        params = [*command.params, command.get_help_option(ctx)]
        for param in params:
            plain = param._runtime_param
            if not isinstance(plain, coercion.PlainRuntimeParam):
                continue
            typer_own = build_runtime_param(param.type_descriptor)
            samples = paths if plain.kind is Path else SAMPLES[plain.kind]
            if plain.is_list:
                samples = [tuple(samples[:3]), tuple(samples), (), samples[0]]
            for value in samples:
                ours = _outcome(lambda: plain.coerce(value, param=param, ctx=ctx))
                theirs = _outcome(lambda: typer_own.coerce(value, param=param, ctx=ctx))
                assert ours == theirs, (name, param.name, value)
                checked += 1
    assert checked > 300


def test_every_simulate_value_is_read_plainly():
    coercion = pytest.importorskip("acgpr_cli.coercion")
    if coercion.RuntimeParam is None:
        pytest.skip("this Typer coerces without pydantic; coercion.py does nothing")
    for name, command, ctx in _commands():
        if name == "simulate":
            for param in [*command.params, command.get_help_option(ctx)]:
                assert isinstance(param._runtime_param, coercion.PlainRuntimeParam), param.name


def test_a_terminated_command_stops_its_worker_processes(tmp_path):
    """SIGTERM to `acgpr generate --workers 2` while its pool runs: the workers are gone within a
    few seconds of the command's exit (143), and a second call resumes what was written."""
    import os
    import signal
    import subprocess
    import sys
    import time

    cmd = [sys.executable, "-c", "from acgpr_cli.main import app; app()", "generate", "--preset", "smoke", "--run", "s",
           "--data-dir", str(tmp_path), "--workers", "2", "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def children() -> set[int]:
        out = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout
        return {int(x) for x in out.split()}

    deadline, kids = time.time() + 60, set()
    while time.time() < deadline and len(kids) < 2 and proc.poll() is None:
        kids |= children()
        time.sleep(0.2)
    assert proc.poll() is None and len(kids) >= 2, "the pool never started"
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143 and "Traceback" not in err, err[-2000:]
    def running(pid: int) -> str:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                state = fh.read().rsplit(")", 1)[1].split()[0]
            with open(f"/proc/{pid}/cmdline") as fh:
                return "" if state == "Z" else fh.read().replace("\0", " ")[:120]
        except OSError:
            return ""

    deadline = time.time() + 10
    while time.time() < deadline and any(running(p) for p in kids):
        time.sleep(0.2)
    alive = {p: running(p) for p in kids if running(p)}
    assert not alive, f"orphaned workers {alive}"
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
