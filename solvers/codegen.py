"""Compile casadi Functions to C once and cache the shared objects by content.

The SX virtual machine evaluates a large derivative graph at a few ns per instruction; the same
graph compiled by gcc runs several times faster and without per-node interpretation. Compiling a
~200k-instruction function takes ~20 s at -O1, so the shared object is cached on disk keyed by
the SHA-256 of the generated C source (and the flags): the second process that needs the same
function loads it in milliseconds.

``HNEURO_CODEGEN`` says what happens when the object is not cached yet:

- ``background`` (the default): a detached process compiles it and the uncompiled Function is
  returned, with identical results. For one swing that is the faster choice (``hneuro run
  example`` took 6.3 s uncompiled, 6.6 s compiled and 35.1 s compiling first:
  experiments/first_result); the next process finds the object cached.
- ``wait``: compile now, saying so on stderr (benchmarks and campaigns, which run long enough
  to pay for it).
- ``0``: never compile.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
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


MODES = ("background", "wait", "0")
# A lock older than this belongs to a compile that died (gcc at -O3 took ~60 s for the largest).
STALE_LOCK_S = 900.0


def codegen_mode() -> str:
    """``$HNEURO_CODEGEN``: ``background`` (default; ``1`` is read as it), ``wait`` or ``0``."""
    mode = os.environ.get("HNEURO_CODEGEN", "background").strip().lower()
    mode = "background" if mode in ("", "1") else mode
    if mode not in MODES:
        raise ValueError(f"HNEURO_CODEGEN must be one of {', '.join(MODES)}, got {mode!r}")
    return mode


def codegen_enabled() -> bool:
    return codegen_mode() != "0" and shutil.which("gcc") is not None


@contextlib.contextmanager
def waiting() -> Iterator[None]:
    """Within: mode ``wait`` unless compilation is off — for work long enough to pay for a
    compile (campaigns, benchmarks), whose solvers are built once and then reused."""
    before = os.environ.get("HNEURO_CODEGEN")
    if codegen_mode() != "0":
        os.environ["HNEURO_CODEGEN"] = "wait"
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("HNEURO_CODEGEN", None)
        else:
            os.environ["HNEURO_CODEGEN"] = before


def _say(message: str) -> None:
    print(f"hneuro: {message}", file=sys.stderr, flush=True)


def compile_function(fn: cs.Function, flags: tuple[str, ...] = DEFAULT_FLAGS,
                     with_jacobian: bool = False,
                     parameters: tuple[int, ...] = ()) -> cs.Function:
    """``fn`` compiled to a cached shared object; ``fn`` itself if compilation is off or fails,
    or (mode ``background``) while the object is being compiled.

    ``with_jacobian`` also compiles ``fn``'s Jacobian into the same object, where casadi's
    ``external`` finds it (as ``jac_<name>``) when an MX graph around the call is
    differentiated. Its blocks for the inputs at ``parameters`` (indices) are structural zeros: the
    caller never differentiates by them, and a parameter vector that carries a model's numbers
    made those blocks cost twice the rest (Ipopt's stage residual: 19.5k instructions against
    6.9k with the numbers as constants).
    """
    if not codegen_enabled():
        return fn
    name = fn.name()
    with tempfile.TemporaryDirectory() as tmp:
        cg = cs.CodeGenerator(f"{name}.c", {"with_header": False})
        cg.add(fn)
        if with_jacobian:
            cg.add(_jacobian(fn, parameters))
        cg.generate(tmp + os.sep)
        text = (Path(tmp) / f"{name}.c").read_bytes()
    key = hashlib.sha256(text + " ".join(flags).encode() + cs.CasadiMeta.version().encode()
                         + _host_id().encode())
    target = cache_dir() / f"{name}_{key.hexdigest()[:20]}.so"
    if target.is_file():
        return cs.external(name, str(target))
    target.parent.mkdir(parents=True, exist_ok=True)
    if codegen_mode() == "background":
        _compile_in_background(name, text, flags, target)
        return fn
    start = time.perf_counter()
    _say(f"compiling {name} for this machine (once per model structure; about a minute)")
    if not _compile(text, flags, target):
        _say(f"could not compile {name}; it runs uncompiled, with the same results")
        return fn
    _say(f"compiled {name} in {time.perf_counter() - start:.0f} s")
    return cs.external(name, str(target))


def _jacobian(fn: cs.Function, parameters: tuple[int, ...]) -> cs.Function:
    """``fn.jacobian()`` (same name, inputs and outputs), with zero blocks for the inputs at
    ``parameters``."""
    full = fn.jacobian()
    if any(not 0 <= i < fn.n_in() for i in parameters):
        raise ValueError(f"{fn.name()} has {fn.n_in()} inputs, no {sorted(parameters)}")
    if not parameters:
        return full
    ins = [cs.SX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
    outs = fn.call(ins)
    nominal = [cs.SX.sym(full.name_in(fn.n_in() + k), full.sparsity_in(fn.n_in() + k))
               for k in range(fn.n_out())]
    blocks = [cs.SX(out.numel(), x.numel()) if i in parameters else cs.jacobian(out, x)
              for out in outs for i, x in enumerate(ins)]
    return cs.Function(full.name(), ins + nominal, blocks, full.name_in(), full.name_out())


def _compile(text: bytes, flags: tuple[str, ...], target: Path) -> bool:
    src = target.with_suffix(f".{os.getpid()}.c")
    partial = target.with_suffix(f".{os.getpid()}.tmp")
    src.write_bytes(text)
    try:
        proc = subprocess.run(["gcc", *flags, "-fPIC", "-shared", str(src), "-o", str(partial),
                               "-lm"], capture_output=True, text=True)
        if proc.returncode != 0:
            partial.unlink(missing_ok=True)
            return False
        os.replace(partial, target)  # atomic: concurrent processes never load half a file
        return True
    finally:
        src.unlink(missing_ok=True)


_announced: set[str] = set()


def _compile_in_background(name: str, text: bytes, flags: tuple[str, ...],
                           target: Path) -> None:
    """Start a detached ``gcc`` that outlives this process, unless another one is compiling
    the same object (its lock file is younger than :data:`STALE_LOCK_S`)."""
    lock = target.with_suffix(".lock")
    try:
        if lock.is_file() and time.time() - lock.stat().st_mtime > STALE_LOCK_S:
            lock.unlink(missing_ok=True)
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        os.close(fd)
    except FileExistsError:
        return  # someone else compiles it
    src = target.with_suffix(".c")
    partial = target.with_suffix(".tmp")
    src.write_bytes(text)
    q = shlex.quote
    gcc = " ".join(q(a) for a in ["gcc", *flags, "-fPIC", "-shared", str(src), "-o",
                                  str(partial), "-lm"])
    script = (f"{gcc} && mv -f {q(str(partial))} {q(str(target))}; "
              f"rm -f {q(str(partial))} {q(str(src))} {q(str(lock))}")
    subprocess.Popen(["sh", "-c", script], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                     stderr=subprocess.DEVNULL, start_new_session=True)
    if not _announced:
        _say("compiling the model's derivatives for this machine in the background (once per "
             "model structure, about a minute); until then they run uncompiled, with the "
             "same results")
    _announced.add(name)
