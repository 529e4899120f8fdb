"""Compile casadi Functions to C once and cache the shared objects by content.

The SX virtual machine evaluates a large derivative graph at a few ns per instruction; the same
graph compiled by gcc runs several times faster and without per-node interpretation. Compiling a
~200k-instruction function takes ~20 s at -O1, so the shared object is cached on disk keyed by
the SHA-256 of the generated C source (and the flags): the second process that needs the same
function loads it in milliseconds. Set ``HNEURO_CODEGEN=0`` to disable compilation (the
uncompiled Function is returned, with identical results).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as cs

DEFAULT_FLAGS = ("-O1",)


def cache_dir() -> Path:
    """``$HNEURO_CACHE_DIR``, else ``$XDG_CACHE_HOME/hneuro``, else ``~/.cache/hneuro``."""
    env = os.environ.get("HNEURO_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "hneuro"


def codegen_enabled() -> bool:
    return os.environ.get("HNEURO_CODEGEN", "1") != "0" and shutil.which("gcc") is not None


def compile_function(fn: cs.Function, flags: tuple[str, ...] = DEFAULT_FLAGS) -> cs.Function:
    """``fn`` compiled to a cached shared object, or ``fn`` itself if compilation is off/fails."""
    if not codegen_enabled():
        return fn
    name = fn.name()
    with tempfile.TemporaryDirectory() as tmp:
        cg = cs.CodeGenerator(f"{name}.c", {"with_header": False})
        cg.add(fn)
        cg.generate(tmp + os.sep)
        src = Path(tmp) / f"{name}.c"
        text = src.read_bytes()
        key = hashlib.sha256(text + " ".join(flags).encode() + cs.__version__.encode())
        target = cache_dir() / f"{name}_{key.hexdigest()[:20]}.so"
        if not target.is_file():
            target.parent.mkdir(parents=True, exist_ok=True)
            partial = target.with_suffix(f".{os.getpid()}.tmp")
            proc = subprocess.run(
                ["gcc", *flags, "-fPIC", "-shared", str(src), "-o", str(partial), "-lm"],
                capture_output=True,
                text=True,
            )
            if proc.returncode != 0:
                partial.unlink(missing_ok=True)
                return fn
            os.replace(partial, target)  # atomic: concurrent processes never load half a file
    return cs.external(name, str(target))
