"""Issue 28's "install to first result": how long a new user waits, cold and warm.

    python experiments/first_result/run.py --out experiments/first_result [--install]

Runs the quick start's ``hneuro run`` as a user would, each in an empty working folder, with a
compile cache of its own (``HNEURO_CACHE_DIR``, so the machine's cache is not touched):

1. ``cold``: an empty cache, the default mode (the derivatives compile in the background while
   the swing runs uncompiled);
2. ``warm``: the same command again once that compile is done;
3. ``new_subject``: a subject file never seen (the example with 1 kg more), same warm cache;
4. ``uncompiled``: ``HNEURO_CODEGEN=0``;
5. ``cold_wait``: an empty cache with ``HNEURO_CODEGEN=wait``, the compile paid up front (what
   every new subject cost before the derivatives took the subject's numbers as inputs).

``--install`` also times a wheel build and ``pip install`` into a fresh virtual environment (the
downloads dominate; pip's own cache is left as it is, and said so in the table). Writes
``timings.json`` and ``report.md``; ``report(path)`` regenerates the report from the JSON
(tests/test_experiments.py does).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HNEURO = Path(sys.executable).with_name("hneuro")
COMMAND = ["run", "example", "--out", "first"]  # the quick start's run, from an empty folder
STEPS = ("cold", "warm", "new_subject", "uncompiled", "cold_wait")
MEANING = {
    "cold": "empty cache (compiles in the background, swing uncompiled)",
    "warm": "same command again, compile done",
    "new_subject": "a new subject file (example + 1 kg), warm cache",
    "uncompiled": "HNEURO_CODEGEN=0",
    "cold_wait": "empty cache, HNEURO_CODEGEN=wait (compile first)",
    "install": "wheel build + pip install into a fresh venv",
}


def _timed(args: list[str], cwd: Path, env: dict[str, str]) -> tuple[float, str]:
    start = time.perf_counter()
    proc = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed ({proc.returncode}):\n{proc.stderr}")
    return wall, proc.stderr


def _wait_for_compiles(cache: Path, limit_s: float = 900.0) -> float:
    start = time.perf_counter()
    while list(cache.glob("*.lock")) and time.perf_counter() - start < limit_s:
        time.sleep(1.0)
    return time.perf_counter() - start


def _heavier_subject(folder: Path) -> Path:
    """The bundled example with 1 kg more body mass: a subject no cache has seen."""
    from hneuro.io.bundled import subject_path

    text = subject_path("example").read_text()
    lines = []
    for line in text.splitlines():
        key, sep, value = line.partition("=")
        if sep and key.strip() == "mass_kg":
            line = f"mass_kg = {float(value.split('#')[0]) + 1.0}"
        elif sep and key.strip() == "name":
            line = 'name = "heavier"'
        lines.append(line)
    path = folder / "heavier.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def measure(install: bool) -> dict:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)

        def run(step: str, cache: Path, mode: str | None, subject: str = "example") -> None:
            work = base / step
            work.mkdir()
            env = dict(os.environ, HNEURO_CACHE_DIR=str(cache))
            env.pop("HNEURO_CODEGEN", None)
            if mode is not None:
                env["HNEURO_CODEGEN"] = mode
            args = [str(HNEURO), *COMMAND]
            args[2] = subject
            wall, err = _timed(args, work, env)
            produced = sorted(p.name for p in (work / "first").iterdir())
            rows.append({"step": step, "wall_s": round(wall, 2), "codegen": mode or "default",
                         "stderr": err.strip().splitlines()[:3], "files": produced})
            print(f"{step:<12} {wall:6.1f} s  {MEANING[step]}", flush=True)

        cache = base / "cache"
        run("cold", cache, None)
        compile_s = _wait_for_compiles(cache)
        run("warm", cache, None)
        run("new_subject", cache, None, str(_heavier_subject(base)))
        run("uncompiled", base / "cache_off", "0")
        run("cold_wait", base / "cache_wait", "wait")
        if install:
            rows.append(_install(base))
    return {"command": "hneuro " + " ".join(COMMAND), "rows": rows,
            "background_compile_wait_s": round(compile_s, 1),
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                        "when": datetime.now(UTC).isoformat(timespec="seconds")}}


def _install(base: Path) -> dict:
    src = base / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", "out", "build", "*.egg-info", "__pycache__", ".pytest_cache"))
    venv = base / "venv"
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = str(venv / "bin" / "python")
    subprocess.run([py, "-m", "pip", "install", "--quiet", "--upgrade", "pip"], check=True)
    subprocess.run([py, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", str(base / "dist"),
                    str(src)], check=True)
    wheel = next((base / "dist").glob("hneuro-*.whl"))
    subprocess.run([py, "-m", "pip", "install", "--quiet", str(wheel)], check=True)
    wall = time.perf_counter() - start
    print(f"{'install':<12} {wall:6.1f} s  {MEANING['install']}", flush=True)
    return {"step": "install", "wall_s": round(wall, 2), "codegen": "-",
            "stderr": ["pip's download cache as this machine had it"], "files": []}


def report(path: Path) -> str:
    data = json.loads(Path(path).read_text())
    rows = {r["step"]: r for r in data["rows"]}
    lines = ["# First result: install and the quick start's first run", "",
             "Generated by `experiments/first_result/run.py` from `timings.json`; do not edit "
             "(prose goes in notes.md).", "",
             f"Command: `{data['command']}`, each from an empty folder with a compile cache of "
             f"its own; {data['machine']['cpus']} CPUs, Python {data['machine']['python']}, "
             f"{data['machine']['when']}.", "",
             "| step | what | wall time [s] | files written |", "|---|---|---|---|"]
    for step in (*STEPS, "install"):
        if step in rows:
            r = rows[step]
            files = ", ".join(r["files"]) if r["files"] else "—"
            lines.append(f"| {step} | {MEANING[step]} | {r['wall_s']:.1f} | {files} |")
    if "cold" in rows and "warm" in rows:
        ratio = rows["cold"]["wall_s"] / rows["warm"]["wall_s"]
        lines += ["", f"Cold over warm: {ratio:.2f} (the issue asks for at most 2). The "
                  f"background compile finished {data['background_compile_wait_s']:.0f} s "
                  "after the cold run ended."]
    lines += ["", "What the cold run printed on stderr (first lines):", ""]
    lines += [f"    {ln}" for ln in rows.get("cold", {}).get("stderr", [])] or ["    (nothing)"]
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="folder for timings.json, report.md")
    ap.add_argument("--install", action="store_true", help="also time a fresh wheel install")
    ap.add_argument("--report-only", action="store_true", help="regenerate report.md only")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    source = args.out / "timings.json"
    if not args.report_only:
        source.write_text(json.dumps(measure(args.install), indent=1) + "\n")
    (args.out / "report.md").write_text(report(source))
    print(f"wrote {args.out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
