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
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as cs

# -O3 with the host's instruction set ran the leg model's linearization 3x faster than -O1
# (0.66 vs 2.0 ms for 20 intervals) at ~30 s of one-off compilation; the cache key includes the
# CPU model and its flags so a copied cache never runs foreign instructions.
DEFAULT_FLAGS = ("-O3", "-march=native")


def cache_dir() -> Path:
    """``$HNEURO_CACHE_DIR``, else ``$XDG_CACHE_HOME/hneuro``, else ``~/.cache/hneuro``."""
    env = os.environ.get("HNEURO_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "hneuro"


def _host_id() -> str:
    """Architecture, CPU model and instruction-set flags (part of the cache key: -march=native
    code is host-specific). Virtual machines may name only the family ("AMD EPYC") for CPUs of
    different generations; the flags tell their instruction sets apart."""
    model = platform.machine()
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return model + platform.processor()
    first = {k.strip(): v for k, _, v in (ln.partition(":") for ln in lines[:40])}
    return model + first.get("model name", platform.processor()) + first.get("flags", "")


def codegen_enabled() -> bool:
    return os.environ.get("HNEURO_CODEGEN", "1") != "0" and shutil.which("gcc") is not None


def compile_function(fn: cs.Function, flags: tuple[str, ...] = DEFAULT_FLAGS,
                     with_jacobian: bool = False) -> cs.Function:
    """``fn`` compiled to a cached shared object, or ``fn`` itself if compilation is off/fails.

    ``with_jacobian`` also compiles ``fn.jacobian()`` into the same object, where casadi's
    ``external`` finds it (as ``jac_<name>``) when an MX graph around the call is differentiated.
    """
    if not codegen_enabled():
        return fn
    name = fn.name()
    with tempfile.TemporaryDirectory() as tmp:
        cg = cs.CodeGenerator(f"{name}.c", {"with_header": False})
        cg.add(fn)
        if with_jacobian:
            cg.add(fn.jacobian())
        cg.generate(tmp + os.sep)
        src = Path(tmp) / f"{name}.c"
        text = src.read_bytes()
        key = hashlib.sha256(text + " ".join(flags).encode() + cs.CasadiMeta.version().encode()
                             + _host_id().encode())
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
