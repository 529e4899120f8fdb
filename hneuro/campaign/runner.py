"""Running a campaign's trials on Dask (``dask.distributed``), losing none of them.

:func:`run_campaign` submits every (trial, variant) not yet in ``DIR/trials.csv`` to a Dask
cluster — a :class:`~distributed.LocalCluster` of worker processes by default, or any scheduler
by address — and appends each result the moment it arrives
(:class:`~hneuro.campaign.table.TrialStore`).
A trial that raises, or whose worker process dies, is submitted once more; if that fails too it
is recorded as an ``error`` row with its message. Nothing stops the campaign but the caller.

On the local cluster the scheduler's own retry of tasks on dead workers is switched off
(``allowed-failures = 0``) so both kinds of failure get the same single retry, and each worker
holds one task at a time so a dying worker takes no bystander with it; an external scheduler
keeps its own settings, and its retries come on top of ours.
"""

from __future__ import annotations

import json
import logging
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from hneuro.campaign.spec import CampaignSpec, sample_trial, trial_keys, variant_by_name
from hneuro.campaign.table import TrialStore, columns, error_row
from hneuro.campaign.trial import run_trial
from hneuro.io.atomic import write_text_atomic
from hneuro.io.errors import ConfigError

MAX_ATTEMPTS = 2  # the first run and one retry


@dataclass
class CampaignOutcome:
    """What a call to :func:`run_campaign` did."""

    out_dir: Path
    total: int  # (trial, variant) pairs in the spec
    skipped: int  # already in trials.csv when it started (resume)
    ran: int  # finished in this call
    errors: int  # of those, recorded as errors
    retried: int  # submissions that were a retry
    dropped_lines: int  # torn or repeated lines found in trials.csv
    wall_time_s: float
    workers: int


@contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None):
    """A connected :class:`distributed.Client`: to ``scheduler`` if given, else to a new local
    cluster of ``workers`` single-threaded processes (default: the CPU count)."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="5s")
        except (OSError, TimeoutError) as exc:
            raise ConfigError(None, "--scheduler", f"cannot reach {scheduler}: {exc}") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    # One task per worker at a time (saturation 1.0): a worker that dies then takes only the
    # trial that killed it, not the next one already queued on it.
    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.scheduler.worker-saturation": 1.0}):
        # Failed tasks are recorded in trials.csv; the workers' own error logs would only
        # repeat them on the terminal.
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.CRITICAL)
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
            cluster.close()


def _describe(exc: BaseException) -> str:
    from distributed import KilledWorker

    if isinstance(exc, KilledWorker):
        return ("KilledWorker: the worker process died while running this trial, on each of "
                f"its {MAX_ATTEMPTS} attempts")
    return f"{type(exc).__name__}: {exc}"


def _prepare_folder(spec: CampaignSpec, out: Path, resume: bool) -> None:
    meta, table = out / "campaign.json", out / "trials.csv"
    fingerprint = spec.fingerprint()
    if meta.exists() or table.exists():
        if not resume:
            raise ConfigError(out, None, "already holds a campaign; pass --resume to continue "
                              "it, or choose another --out (nothing was changed)")
        try:
            old = json.loads(meta.read_text())["fingerprint"]
        except (OSError, ValueError, KeyError, TypeError):
            raise ConfigError(meta, "fingerprint", "missing or unreadable; cannot tell whether "
                              "this folder's campaign is the one in the spec") from None
        if old != fingerprint:
            raise ConfigError(meta, "fingerprint", f"this folder's campaign was made from a "
                              f"different spec or subject files than {spec.file}; resume it "
                              "with the same files, or choose another --out")
        return
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(meta, json.dumps({
        "fingerprint": fingerprint, "spec": str(spec.file), "trials": spec.trials,
        "variants": [v.name for v in spec.variants]}, indent=2) + "\n")
    if spec.file is not None:
        write_text_atomic(out / "spec.toml", Path(spec.file).read_text())


def run_campaign(spec: CampaignSpec, out_dir: str | Path, *, workers: int | None = None,
                 scheduler: str | None = None, resume: bool = False,
                 progress: bool | None = None, log=print) -> CampaignOutcome:
    """Run (or, with ``resume``, continue) a campaign into ``out_dir``; see the module text."""
    from distributed import as_completed

    out = Path(out_dir)
    _prepare_folder(spec, out, resume)
    store = TrialStore(out / "trials.csv", columns(spec))
    store.load()
    order = trial_keys(spec)
    pending = [k for k in order if k not in store.rows]
    variants = variant_by_name(spec)
    skipped = len(order) - len(pending)
    if store.dropped:
        log(f"trials.csv: dropped {store.dropped} torn or repeated line(s); those trials run "
            "again")
    if skipped:
        log(f"resuming: {skipped} of {len(order)} trials already done")
    t0 = time.perf_counter()
    ran = errors = retried = 0
    n_workers = 0
    store.open()
    try:
        if pending:
            with dask_client(workers, scheduler) as client:
                n_workers = len(client.scheduler_info()["workers"])
                log(f"dask: {n_workers} worker(s) at {client.scheduler.address}; "
                    f"{len(pending)} trial(s) to run")
                attempt_of, key_of = {}, {}

                def submit(key, attempt):
                    i, name = key
                    fut = client.submit(run_trial, spec, variants[name], i, attempt, pure=False)
                    attempt_of[fut.key], key_of[fut.key] = attempt, key
                    return fut

                futures = as_completed([submit(k, 1) for k in pending])
                bar = tqdm(total=len(pending), desc="campaign", unit="trial",
                           disable=None if progress is None else not progress)
                for fut in futures:
                    key, attempt = key_of.pop(fut.key), attempt_of.pop(fut.key)
                    if fut.status == "finished":
                        row = fut.result()
                    elif attempt < MAX_ATTEMPTS:
                        retried += 1
                        futures.add(submit(key, attempt + 1))
                        fut.release()
                        continue
                    else:
                        message = _describe(fut.exception())
                        row = error_row(spec, variants[key[1]], sample_trial(spec, key[0]),
                                        message, attempt)
                        errors += 1
                    fut.release()
                    store.append(row)
                    ran += 1
                    bar.update(1)
                    bar.set_postfix(errors=errors, retried=retried)
                    if bar.disable and ran % max(1, len(pending) // 10) == 0:
                        # no terminal (a log file, CI): a line every tenth instead of a bar
                        log(f"campaign: {ran}/{len(pending)} trial(s) done, {errors} error(s), "
                            f"{time.perf_counter() - t0:.0f} s")
                bar.close()
    finally:
        store.close()
    store.finalize(order)
    return CampaignOutcome(out_dir=out, total=len(order), skipped=skipped, ran=ran,
                           errors=errors, retried=retried, dropped_lines=store.dropped,
                           wall_time_s=time.perf_counter() - t0, workers=n_workers)
