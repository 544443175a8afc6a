"""Compile a C source of the package into a shared library with the system C compiler, once.

The library is built once per source, flags, compiler and CPU into the cache directory
($ACGPR_CACHE or ~/.cache/acgpr) and loaded with ctypes. :func:`load_library` returns None
when no compiler is available, the build fails, or $ACGPR_NO_NATIVE is set; every caller
then falls back to its own path (the Otsu search to NumPy, identical thresholds; the FDTD to
PyTorch, the same update).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

__all__ = ["cache_dir", "load_library"]


def cache_dir() -> Path:
    return Path(os.environ.get("ACGPR_CACHE", Path.home() / ".cache" / "acgpr"))


def _cpu_signature() -> str:
    try:
        text = Path("/proc/cpuinfo").read_text()
        flags = next((ln for ln in text.splitlines() if ln.startswith("flags")), "")
        model = next((ln for ln in text.splitlines() if ln.startswith("model name")), "")
        return model + flags
    except OSError:
        return platform.processor()


def _compiler() -> str | None:
    for cc in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cc and shutil.which(cc):
            return cc
    return None


def load_library(source: Path, flags: list[str]) -> ctypes.CDLL | None:
    """``source`` (a .c file) built with ``flags`` (plus ``-shared -fPIC``) and loaded, or None."""
    if os.environ.get("ACGPR_NO_NATIVE"):
        return None
    cc = _compiler()
    if cc is None:
        return None
    flags = [*flags, "-shared", "-fPIC"]
    key = hashlib.sha256(source.read_bytes() + " ".join([cc] + flags).encode()
                         + _cpu_signature().encode()).hexdigest()[:16]
    lib_path = cache_dir() / f"{source.stem}-{key}.so"
    if not lib_path.exists():
        try:
            lib_path.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=lib_path.parent) as tmp:
                tmp_lib = Path(tmp) / lib_path.name
                subprocess.run([cc, *flags, str(source), "-o", str(tmp_lib)], check=True,
                               capture_output=True, timeout=120)
                os.replace(tmp_lib, lib_path)
        except (OSError, subprocess.SubprocessError):
            return None
    try:
        return ctypes.CDLL(str(lib_path))
    except OSError:
        return None
