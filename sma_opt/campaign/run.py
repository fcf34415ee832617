"""Run a campaign: serially in this process, on an in-process LocalCluster, or on a running dask cluster.

:func:`run_campaign` skips the tasks the store already holds, runs the others, and writes each
result to the store the moment it arrives (the client writes; workers only compute). Three modes:

- ``workers=0`` (and no scheduler): serially, in this process, in the campaign's order;
- ``workers=N``: a :class:`distributed.LocalCluster` of N worker processes (one thread each),
  started here and closed at the end: nothing to set up;
- ``scheduler="tcp://HOST:8786"``: the workers of a running cluster (``dask scheduler``,
  ``dask worker tcp://HOST:8786`` on each machine; they need sma-opt installed, and the files the
  tasks name at the same paths).

Either way a task runs :func:`execute` on a task's JSON: the same code path, so a serial and a
distributed run of deterministic tasks give identical results. A task that raises becomes an error
record (key, label, the error and its traceback) and the others go on. A worker process that dies
mid-task (killed, out of memory) is replaced by its nanny and the scheduler reruns its task
elsewhere (up to ``distributed.scheduler.allowed-failures`` times, default 3; after that the task is
reported as an error). Results already in the store are never touched again.

Kernels are built once per worker (:mod:`sma_opt.campaign.cache`); the progress bar (tqdm) counts
tasks and estimates the time left.
"""

from __future__ import annotations

import copy
import json
import logging
import os
import socket
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from sma_opt.campaign.cache import build_counts
from sma_opt.campaign.spec import Campaign
from sma_opt.campaign.store import ResultStore
from sma_opt.campaign.tasks import CampaignError, deterministic, task_from_dict


def execute(task_data: dict[str, Any]) -> dict[str, Any]:
    """Run one task (given as its JSON) and return its record; runs on the worker.

    Returns
    -------
    dict
        ``key``, ``label``, ``task`` (the JSON), ``status`` (``"ok"`` or ``"error"``), ``result`` or
        ``error`` and ``traceback``, ``elapsed_s`` (s, in the task), ``cpu_s`` (CPU time of the thread that ran
        the task, s: against ``elapsed_s`` it tells a task starved of a core from one that costs more CPU),
        ``started`` and ``finished`` (Unix time, s), ``worker`` (``host:pid``) and ``worker_builds`` (what this worker's cache has built so far,
        :func:`~sma_opt.campaign.cache.build_counts`: a worker builds each kernel once).
    """
    task = task_from_dict(task_data, "task")
    record: dict[str, Any] = {"key": task.key, "label": task.label, "task": task_data,
                              "worker": f"{socket.gethostname()}:{os.getpid()}", "started": time.time()}
    begin, begin_cpu = time.perf_counter(), time.thread_time()
    try:
        result = task.run()
        json.dumps(result, allow_nan=True)  # a result the store cannot hold is the task's error, found here
        record.update(status="ok", result=result)
    except Exception as exc:  # noqa: BLE001 - every task error is reported, the campaign goes on
        record.update(status="error", error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc())
    record.update(elapsed_s=time.perf_counter() - begin, cpu_s=time.thread_time() - begin_cpu, finished=time.time(),
                  worker_builds=build_counts())
    return record


@dataclass(frozen=True)
class CampaignReport:
    """Outcome of :func:`run_campaign`.

    Attributes
    ----------
    name : str
        The campaign's name.
    keys : tuple of str
        Every task's key, in the campaign's order.
    results : dict
        Key -> record of every finished task (this run's and those the store already held).
    errors : dict
        Key -> error record of every task that failed in this run.
    executed : tuple of str
        Keys of the tasks run now (finished or failed), in the order they completed.
    skipped : tuple of str
        Keys of the tasks the store already held (not run).
    wall_s : float
        Wall time of the run (s), cluster start and stop included.
    mode : str
        ``serial``, ``local N workers`` or the scheduler's address.
    details : dict
        ``cluster_start_s`` (s to start the LocalCluster or connect), ``workers`` (worker addresses).
    """

    name: str
    keys: tuple[str, ...]
    results: dict[str, dict[str, Any]]
    errors: dict[str, dict[str, Any]]
    executed: tuple[str, ...]
    skipped: tuple[str, ...]
    wall_s: float
    mode: str
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        """Every task finished."""
        return len(self.results) == len(self.keys)

    def deterministic_results(self) -> dict[str, dict[str, Any]]:
        """Key -> result without its timing (what two runs of the same campaign must agree on)."""
        return {key: deterministic(self.results[key]["result"]) for key in self.keys if key in self.results}

    def summary(self) -> str:
        """A few lines: counts, then each failed task with its key and error."""
        lines = [f"campaign {self.name} ({self.mode}): {len(self.keys)} tasks, {len(self.skipped)} already in the "
                 f"store, {len(self.executed) - len(self.errors)} run now, {len(self.errors)} failed; "
                 f"{self.wall_s:.1f} s"]
        lines += [f"  failed {key} ({record['label']}): {record['error']}" for key, record in self.errors.items()]
        return "\n".join(lines)


def _error_record(task, task_data: dict[str, Any], error: BaseException) -> dict[str, Any]:
    """The record of a task the cluster could not run at all (its worker died too often, lost connection)."""
    return {"key": task.key, "label": task.label, "task": task_data, "status": "error",
            "error": f"{type(error).__name__}: {error}", "traceback": "".join(traceback.format_exception(error)),
            "worker": None, "started": None, "finished": time.time(), "elapsed_s": None, "cpu_s": None}


def _progress(total: int, name: str, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=f"campaign {name}", unit="task", disable=not enabled, smoothing=0.1)


def run_campaign(campaign: Campaign, store: ResultStore | str | os.PathLike[str] | None = None, workers: int = 0,
                 scheduler: str | None = None, progress: bool = True,
                 on_record: Callable[[dict[str, Any]], None] | None = None) -> CampaignReport:
    """Run the campaign's unfinished tasks and store each result as it completes.

    Parameters
    ----------
    campaign : Campaign
        The tasks (:func:`sma_opt.campaign.spec.load_campaign`).
    store : ResultStore or path, optional
        Where results go (and what is skipped); None keeps them in memory only (nothing to resume).
    workers : int
        0: serially in this process; N >= 1: an in-process LocalCluster of N worker processes.
    scheduler : str, optional
        The address of a running dask scheduler (``tcp://HOST:8786``); excludes ``workers``.
    progress : bool
        A tqdm bar over the tasks (with the time left).
    on_record : callable, optional
        Called with each record as it arrives (after it is stored).

    Returns
    -------
    CampaignReport
    """
    if not (isinstance(workers, int) and 0 <= workers <= 1024):
        raise CampaignError(f"workers must be an integer in [0, 1024] (0: serial), got {workers!r}")
    if scheduler is not None and workers:
        raise CampaignError("give either workers (a local cluster) or scheduler (a running one), not both")
    if scheduler is not None and not (isinstance(scheduler, str) and "://" in scheduler):
        raise CampaignError(f"scheduler must be an address like tcp://HOST:8786, got {scheduler!r}")
    begin = time.perf_counter()
    store = ResultStore(store) if store is not None and not isinstance(store, ResultStore) else store
    finished = store.finished() if store is not None else set()
    if store is not None:
        store.write_campaign(campaign.to_dict())
    pending = [task for task in campaign.tasks if task.key not in finished]
    skipped = tuple(task.key for task in campaign.tasks if task.key in finished)
    results: dict[str, dict[str, Any]] = {}
    errors: dict[str, dict[str, Any]] = {}
    executed: list[str] = []

    def accept(record: dict[str, Any]) -> None:
        executed.append(record["key"])
        if record["status"] == "ok":
            results[record["key"]] = record
            if store is not None:
                store.write_result(record)
        else:
            errors[record["key"]] = record
            if store is not None:
                store.write_error(record)
        if on_record is not None:
            on_record(record)

    details: dict[str, Any] = {}
    if scheduler is None and workers == 0:
        mode = "serial"
        with _progress(len(pending), campaign.name, progress) as bar:
            for task in pending:
                accept(execute(task.to_dict()))
                bar.update(1)
                bar.set_postfix(failed=len(errors), refresh=False)
    else:
        mode = scheduler or f"local {workers} workers"
        details = _run_distributed(campaign.name, pending, workers, scheduler, progress, accept)
    if store is not None:
        for key in skipped:
            results[key] = store.result(key)
    return CampaignReport(campaign.name, tuple(t.key for t in campaign.tasks), results, errors, tuple(executed), skipped,
                          time.perf_counter() - begin, mode, details)


#: Dask settings of the in-process LocalCluster (inherited by its workers): the workers' statistical profiler off.
#: It samples the task thread's stack every 10 ms, taking the GIL from the task each time: on the benchmark's
#: closed-loop tasks (one worker, a loaded machine) 0.22 s of CPU in the worker's other threads per 3.8 s task with
#: it, 0.15 s without; an A/B of two-worker campaigns on a quiet machine showed no difference in the tasks' wall
#: time beyond the run-to-run drift (3.5-4.1 s per task either way). Off: nothing of ours reads its profiles. A
#: cluster started with ``dask worker`` takes the same setting from ``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED``.
LOCAL_CLUSTER_CONFIG: dict[str, Any] = {"distributed.worker.profile.enabled": False}


def _run_distributed(name: str, pending: list, workers: int, scheduler: str | None, progress: bool,
                     accept: Callable[[dict[str, Any]], None]) -> dict[str, Any]:
    """Submit every pending task to dask and accept each record as it completes; returns timing details."""
    import dask
    from distributed import Client, LocalCluster, as_completed

    start = time.perf_counter()
    cluster = None
    if scheduler is None:
        # processes (CasADi and numpy hold the GIL), one thread each: a worker is one core, its caches its own
        # the nannies keep this (deep) copy for every worker they start, restarts after a killed worker included
        with dask.config.set(LOCAL_CLUSTER_CONFIG):
            worker_config = copy.deepcopy(dask.config.config)
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR, config=worker_config)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout=30)
        except OSError as exc:
            raise CampaignError(f"cannot reach the dask scheduler at {scheduler}: {exc}") from None
    details: dict[str, Any] = {"cluster_start_s": time.perf_counter() - start}
    try:
        details["workers"] = sorted(client.scheduler_info()["workers"])
        details["submitted"] = time.time()
        futures = {}
        for task in pending:
            data = task.to_dict()
            # pure=False and a per-run key: a rerun never picks up a result the scheduler still remembers
            future = client.submit(execute, data, key=f"{task.key}-{time.time_ns()}", pure=False)
            futures[future] = (task, data)
        with _progress(len(pending), name, progress) as bar:
            failed = 0
            for future in as_completed(futures):
                task, data = futures.pop(future)
                try:
                    record = future.result()
                except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: the task's workers died too often
                    record = _error_record(task, data, exc)
                future.release()
                accept(record)
                failed += record["status"] != "ok"
                bar.update(1)
                bar.set_postfix(failed=failed, refresh=False)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return details
