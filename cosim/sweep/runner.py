"""Run a sweep on Dask distributed: an embedded LocalCluster or an existing scheduler.

By default an embedded ``LocalCluster`` with one single-threaded worker process per core
(``n_workers = os.cpu_count()``, ``threads_per_worker = 1``, ``processes = True``): the FMUs
are C libraries that keep the GIL while stepping, so processes, not threads, scale.
``scheduler="tcp://host:8786"`` uses an existing cluster instead (the FMU folder must be
visible at the same path on every worker); a scheduler that does not answer within
``connect_timeout`` seconds is a :class:`SchedulerError`.

Every run is one Dask task (:func:`cosim.sweep.worker.run_task`); rows are written as they
complete (:class:`cosim.sweep.table.SweepTable`). A worker process that dies has its tasks
rescheduled by the scheduler on another worker (up to ``distributed.scheduler.
allowed-failures`` times, default 3); a task that exhausts them is a row with status
``worker_lost``. Ctrl-C flushes every finished row before it stops the cluster;
``resume=True`` runs only what the results folder does not hold yet.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import signal
import threading
import time
import uuid
from pathlib import Path

from ..progress import Progress
from .spec import SweepSpec
from .table import SweepTable, schema
from .worker import is_success, run_task


class SchedulerError(RuntimeError):
    """The Dask scheduler given with --scheduler does not answer."""


class SweepInterrupted(KeyboardInterrupt):
    def __init__(self, out_dir: Path, done: int, total: int):
        self.out_dir, self.done, self.total = out_dir, done, total
        super().__init__(f"interrupted: {done} of {total} runs kept in {out_dir}")


def default_out_dir(spec: SweepSpec, root: str | Path = "results/sweeps") -> Path:
    return Path(root) / spec.name


def connect(scheduler: str | None, n_workers: int | None, connect_timeout: float = 3.0):
    """(client, cluster or None)."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout=f"{connect_timeout}s")
        except (OSError, TimeoutError) as e:
            raise SchedulerError(f"no Dask scheduler answers at {scheduler} within "
                                 f"{connect_timeout:g} s ({type(e).__name__}: {e}); start one "
                                 "with `dask scheduler` or leave out --scheduler for a local "
                                 "cluster") from None
        return client, None
    n = n_workers or os.cpu_count() or 1
    # the worker processes start with SIGINT ignored (Python keeps an inherited SIG_IGN):
    # Ctrl-C in a terminal reaches the whole process group, but only this process should
    # stop (keeping every finished row) and then close the cluster
    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0",
                               # failures are rows; Dask's own tracebacks (a worker lost, a
                               # stream closed at Ctrl-C) would only be noise
                               silence_logs=logging.CRITICAL)
    finally:
        if old is not None:
            signal.signal(signal.SIGINT, old)
    return Client(cluster), cluster


def _tasks(spec: SweepSpec, runs):
    by_name = {v.name: v for v in spec.variants}
    out = []
    for r in runs:
        v = by_name[r.variant]
        out.append({"run_id": r.run_id, "variant": r.variant, "variant_index": r.variant_index,
                    "sample": r.sample, "seed": spec.seed, "params": r.params,
                    "variant_key": f"{spec.digest}:{r.variant_index}", "scenario": v.scenario,
                    "fmu_dir": spec.fmu_dir})
    return out


def _lost_row(task: dict, e: BaseException) -> dict:
    return {k: task[k] for k in ("run_id", "variant", "variant_index", "sample", "seed",
                                 "params")} | {
        "status": "worker_lost", "error": f"{type(e).__name__}: {e}"[:500]}


def run_sweep(spec: SweepSpec, out_dir: str | Path | None = None, *, scheduler: str | None = None,
              n_workers: int | None = None, resume: bool = False, overwrite: bool = False,
              quiet: bool = False, client=None, connect_timeout: float = 3.0,
              on_row=None) -> Path:
    """Run every run of ``spec`` not yet in ``out_dir``; returns the results folder.

    ``client``: an existing ``distributed.Client`` (tests, benchmarks); else one is made
    (:func:`connect`) and closed at the end. ``on_row(row)`` is called for every finished row.
    """
    out = Path(out_dir) if out_dir is not None else default_out_dir(spec)
    manifest = out / "sweep.json"
    if out.exists() and any(out.iterdir()):
        if overwrite:
            shutil.rmtree(out)
        elif not resume:
            raise FileExistsError(f"{out} holds an earlier sweep: --resume continues it, "
                                  "--overwrite starts again, --out chooses another folder")
        elif manifest.is_file():
            old = json.loads(manifest.read_text())
            if old.get("digest") != spec.digest:
                raise FileExistsError(f"{out} holds a sweep of a different spec (digest "
                                      f"{old.get('digest')} != {spec.digest}); --overwrite "
                                      "starts again")
    out.mkdir(parents=True, exist_ok=True)
    (out / "spec.toml").write_text(spec.text)
    tmp = manifest.with_name(".sweep.json.tmp")
    tmp.write_text(json.dumps({"name": spec.name, "source": spec.source, "digest": spec.digest,
                               "runs": len(spec.expand())}, indent=1) + "\n")
    os.replace(tmp, manifest)

    table = SweepTable(out, schema(spec.axes))
    runs = spec.expand()
    done = table.done_ids() if resume else set()
    todo = [r for r in runs if r.run_id not in done]
    total = len(runs)
    progress = Progress(total, spec.name, quiet=quiet)
    n_done, n_failed = len(done), 0
    if todo:
        from . import worker as _w  # noqa: F401  (the kernel is compiled once, here)
        from ..fastloop import load

        load()
        own = client is None
        cluster = None
        if own:
            client, cluster = connect(scheduler, n_workers, connect_timeout)
        futures = []
        try:
            from distributed import as_completed

            tasks = _tasks(spec, todo)
            # a key is unique to this call: the futures an interrupted call cancelled are
            # forgotten by the scheduler only later, and a resumed call (or a second sweep of
            # the same spec on a shared cluster) that reused their keys would get them
            # cancelled too, or share another client's tasks
            call = uuid.uuid4().hex[:12]
            futures = client.map(run_task, tasks, pure=False,
                                 key=[f"cosim-run-{spec.digest}-{call}-{t['run_id']}"
                                      for t in tasks])
            by_key = {f.key: t for f, t in zip(futures, tasks)}
            t0 = time.perf_counter()
            for fut in as_completed(futures):
                task = by_key[fut.key]
                if fut.status == "error":
                    exc = fut.exception()
                    if isinstance(exc, KeyboardInterrupt):  # Ctrl-C reached the worker too:
                        raise KeyboardInterrupt             # not a failed run, run it again
                    row = _lost_row(task, exc)
                else:
                    row = fut.result()
                fut.release()
                row["success"] = is_success(row, spec.success)
                table.append(row)
                n_done += 1
                n_failed += row["status"] != "ok"
                if on_row is not None:
                    on_row(row)
                el = time.perf_counter() - t0
                new = n_done - len(done)
                eta = el / new * (total - n_done) if new else 0.0
                progress.update(n_done, f"{n_done}/{total} runs, {n_failed} failed, "
                                f"ETA {eta:.0f} s")
        except KeyboardInterrupt:
            table.flush()
            progress.close()
            logging.getLogger("distributed").setLevel(logging.CRITICAL)  # quiet shutdown
            for f in futures:
                f.cancel()
            raise SweepInterrupted(out, len(table.done_ids()), total) from None
        finally:
            table.flush()
            if own:
                client.close()
                if cluster is not None:
                    cluster.close()
    progress.close(f"{spec.name}: {n_done} runs, {n_failed} failed" if todo else "")
    table.finalize()
    return out
