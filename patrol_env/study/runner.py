"""Run a study: every pending job on a local process pool or a Dask cluster, stored as it ends.

:func:`run_job` runs one :class:`~patrol_env.study.spec.Job` and never raises: a failing episode
comes back with ``status="failed"`` and its traceback.  :func:`run_study` validates the whole
study first (nothing runs when anything is wrong), skips the jobs already stored, dispatches the
rest and writes each result from this process as soon as it arrives (one commit per run)::

    run_study(spec, "results/x.sqlite", workers=2)                       # process pool
    run_study(spec, "results/x.sqlite", executor="dask", scheduler="tcp://host:8786")

A job's metrics depend only on the job (seeded env and policy), never on the executor, worker or
order, so a resumed or distributed study gives the same numbers as a fresh local one.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, as_completed, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from patrol_env import validate
from patrol_env.study.series import idleness_series
from patrol_env.study.spec import Job, StudySpec
from patrol_env.study.store import ResultStore, encode_array

#: longest system-error series stored as is; longer ones are resampled (sample-and-hold)
MAX_SERIES_POINTS = 5000
EXECUTORS = ("local", "dask")


def compact_series(rows: list, max_points: int = MAX_SERIES_POINTS, width: int = 3) -> np.ndarray:
    """(t, system error, robots in consensus) rows (or any ``width`` columns led by t) as a
    (k, width) array of at most ``max_points`` rows: longer series are resampled on a uniform
    time grid, each sample holding the last value at or before its time (the series is
    piecewise constant between events)."""
    a = np.asarray(rows, dtype=np.float64).reshape(-1, width)
    if len(a) <= max_points:
        return a
    ts = np.linspace(a[0, 0], a[-1, 0], max_points)
    idx = np.searchsorted(a[:, 0], ts, side="right") - 1
    out = a[np.clip(idx, 0, len(a) - 1)].copy()
    out[:, 0] = ts
    out[-1] = a[-1]
    return out


def execute(job: Job) -> tuple[dict[str, Any], dict[str, bytes]]:
    """Run the episode of ``job``: its summary and its encoded series (may raise)."""
    from patrol_env.env import make
    from patrol_env.policies import resolve_policy
    from patrol_env.rollout import rollout

    policy = resolve_policy(job.algorithm, **job.params)
    options = {k: v for k, v in job.config.items() if k != "map"}
    options.update(record_series=True, record_trajectories=bool(job.record_routes))
    env = make(job.map, **options)
    summary = rollout(env, policy, seed=job.seed)
    rec = env.unwrapped.record()
    series = {
        "series": encode_array(compact_series(rec["series"])),
        "f_score": encode_array(compact_series(rec["f_score"], width=2)),
        "exchanges": encode_array(np.asarray(rec["exchanges"]).reshape(-1, 3)),
    }
    series["idleness"] = encode_array(
        idleness_series(
            rec["visits"], env.unwrapped.n_vertices, env.unwrapped.config.world.duration
        )
    )
    if job.record_routes:
        series["routes"] = encode_array(np.asarray(rec["routes"]).reshape(-1, 3))
    env.close()
    return summary, series


#: the id of the job this process is running (None between jobs); read by the stall watchdog
_RUNNING: list[str | None] = [None]
#: a pool worker's (shared job-id array, slot): where the parent reads the job it is running
_SHARED: list[Any] = [None]
JOB_ID_BYTES = 20


def _mark(job_id: str | None) -> None:
    """Record the job this process runs (None: none), here and for the parent."""
    _RUNNING[0] = job_id
    shared = _SHARED[0]
    if shared is not None:
        current, slot = shared
        at = slot * JOB_ID_BYTES
        current[at : at + JOB_ID_BYTES] = (job_id or "").encode().ljust(JOB_ID_BYTES, b"\0")


def run_job(job: Job) -> dict[str, Any]:
    """Run ``job`` and return a result dict (``status`` "done" or "failed" with ``error``)."""
    import patrol_env

    started, cpu0 = time.time(), time.process_time()
    out: dict[str, Any] = {
        "job_id": job.job_id,
        "started": started,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        "version": patrol_env.__version__,
    }
    _mark(job.job_id)
    try:
        summary, series = execute(job)
        out.update(
            status="done", summary=summary, series=series, wall_time=summary.get("wall_time")
        )
    except Exception:  # the study goes on; the traceback is stored
        out.update(status="failed", error=traceback.format_exc(), summary=None, series={})
    finally:
        _mark(None)
    out["finished"] = time.time()
    out["cpu_time"] = time.process_time() - cpu0
    if out.get("wall_time") is None:
        out["wall_time"] = out["finished"] - started
    return out


@dataclass
class StudyRun:
    """What :func:`run_study` did: totals and this invocation's counts."""

    name: str
    db: Path
    total: int
    skipped: int
    ran: int = 0
    done: int = 0
    failed: int = 0
    wall_time: float = 0.0
    interrupted: bool = False

    def line(self) -> str:
        """A one-line account for the terminal."""
        state = "interrupted" if self.interrupted else "finished"
        return (
            f"study {self.name!r} {state}: {self.ran} run(s) this time ({self.done} done, "
            f"{self.failed} failed) in {self.wall_time:.1f} s; {self.skipped} already "
            f"stored; {self.total} jobs in all -> {self.db}"
        )


def default_workers() -> int:
    """Every core available to this process."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _single_threaded_torch() -> None:
    """Run torch on one thread in this (forked) worker before it runs any torch operation.

    A worker is forked from the study process, which may already have run torch on several
    OpenMP threads (building each learned policy to validate the study does).  GNU OpenMP's
    thread team does not survive ``fork``: the child keeps the team's bookkeeping without its
    threads, so its first parallel region (e.g. the orthogonal initialisation inside
    ``MaskablePPO.load``) waits at a barrier for ever.  With one thread torch enters no
    parallel region (torch's own DataLoader workers do the same), and one thread per worker
    process is also the right share of the cores."""
    torch = sys.modules.get("torch")  # not imported in the parent: the child starts fresh
    if torch is not None:
        torch.set_num_threads(1)


#: A pool worker whose job runs no CPU time on the worker's main thread for this many seconds
#: has stopped making progress (a deadlock, a wait that never ends): the worker reports where
#: the job is stuck and exits, and the job is handled like one whose worker died (rerun alone,
#: stored as failed after MAX_WORKER_DEATHS; docs/robustness.md).  An episode is CPU-bound:
#: a live one always runs.
STALL_SECONDS = 120.0
#: exit status of a worker ended by its stall watchdog
STALL_EXIT = 75


def _watch_stalls(seconds: float, reports: Any, beat: Callable[[], None]) -> None:
    """Start this worker's stall watchdog: a thread that calls ``beat`` (the heartbeat the
    parent watches) and samples the main thread's CPU clock every tick and, when a job has run
    none for ``seconds``, puts ``(job id, seconds, stack)`` on ``reports`` and ends the process
    (the pool then sees a dead worker)."""
    main = threading.get_ident()
    clock = time.pthread_getcpuclockid(main)
    tick = _tick(seconds)

    def watch() -> None:
        job, cpu, since = None, time.clock_gettime(clock), time.monotonic()
        while True:
            time.sleep(tick)
            beat()
            now_cpu, now, current = time.clock_gettime(clock), time.monotonic(), _RUNNING[0]
            if current is None or current != job or now_cpu != cpu:
                job, cpu, since = current, now_cpu, now
                continue
            if now - since >= seconds:
                frame = sys._current_frames().get(main)
                where = "".join(traceback.format_stack(frame)[-8:]) if frame else "?\n"
                if reports is not None:
                    reports.put((job, seconds, where))
                os._exit(STALL_EXIT)

    threading.Thread(target=watch, name="stall-watch", daemon=True).start()


def _tick(stall_seconds: float) -> float:
    """The watchdog's sampling period (and the parent's heartbeat check period)."""
    return min(1.0, stall_seconds / 4)


def _worker_init(stall_seconds: float | None = None, watch: Any = None) -> None:
    """Pool worker setup: Ctrl-C is the parent's business, a worker whose parent died
    (kill -9) exits instead of lingering (its siblings keep the task pipe open), torch runs on
    one thread (:func:`_single_threaded_torch`), and with ``stall_seconds`` a watchdog ends a
    worker whose job stopped making progress (:func:`_watch_stalls`) and beats a heartbeat
    that the parent checks (:class:`_Heartbeats`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _single_threaded_torch()
    if stall_seconds is not None and watch is not None:
        reports, hearts = watch
        slot = hearts.join()
        _SHARED[0] = (hearts.current, slot)
        _watch_stalls(float(stall_seconds), reports, lambda: hearts.beat(slot))
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


#: A job whose worker process dies this many times while running alone in its pool is stored
#: as failed (docs/study.md).  Worker deaths in the shared pool only make the jobs in flight
#: suspects: each is rerun alone, so a job that kills its worker is told apart from the
#: innocent jobs that were running beside it.
MAX_WORKER_DEATHS = 2


def _worker_died(job: Job, deaths: int, stall: str | None = None) -> dict[str, Any]:
    """The stored result of a job whose worker process kept dying (signal, os._exit, OOM) or
    stalling (``stall``: the watchdog's account of the last stall)."""
    import patrol_env

    now = time.time()
    if stall is not None:
        error = (
            f"WorkerStalled: the job stopped making progress {deaths} times while running "
            f"alone ({stall}); stored as failed after MAX_WORKER_DEATHS = {MAX_WORKER_DEATHS}"
        )
    else:
        error = (
            f"WorkerDied: the worker process running this job died {deaths} times "
            f"while running it alone (killed by a signal, os._exit or out of memory); "
            f"stored as failed after MAX_WORKER_DEATHS = {MAX_WORKER_DEATHS}"
        )
    return {
        "job_id": job.job_id,
        "status": "failed",
        "summary": None,
        "series": {},
        "error": error,
        "started": None,
        "finished": now,
        "wall_time": None,
        "cpu_time": None,
        "worker": f"{socket.gethostname()}:pool",
        "version": patrol_env.__version__,
    }


class _Heartbeats:
    """Shared memory between a pool and its parent: per worker slot the pid, the time of the
    watchdog's last beat (``time.monotonic``, system-wide on Linux) and the id of the job it
    runs.  A worker whose beats stop (stopped by a signal, or blocked holding the GIL, so that
    its own watchdog cannot run) is killed by the parent."""

    def __init__(self, ctx: Any, workers: int) -> None:
        self.next = ctx.Value("i", 0)
        self.pids = ctx.Array("q", workers, lock=False)
        self.beats = ctx.Array("d", workers, lock=False)
        self.current = ctx.Array("c", workers * JOB_ID_BYTES, lock=False)

    def join(self) -> int:
        """A worker's slot (called once in each worker)."""
        with self.next.get_lock():
            slot = self.next.value
            self.next.value += 1
        if slot < len(self.pids):
            self.pids[slot] = os.getpid()
            self.beats[slot] = time.monotonic()
        return slot

    def beat(self, slot: int) -> None:
        if slot < len(self.beats):
            self.beats[slot] = time.monotonic()

    def kill_silent(self, seconds: float) -> list[str]:
        """Kill every worker whose last beat is older than ``seconds``; the ids of the jobs
        they were running."""
        now, jobs = time.monotonic(), []
        for slot, pid in enumerate(self.pids):
            if pid and now - self.beats[slot] > seconds:
                at = slot * JOB_ID_BYTES
                jid = bytes(self.current[at : at + JOB_ID_BYTES]).rstrip(b"\0").decode()
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.pids[slot] = 0
                if jid:
                    jobs.append(jid)
        return jobs


def _pool_pass(
    queue: deque[Job],
    workers: int,
    on_result: Callable[[Job, dict], None],
    stall_seconds: float | None = STALL_SECONDS,
    stalled: dict[str, str] | None = None,
) -> list[Job]:
    """Run jobs from ``queue`` on one process pool until the queue is empty (return []) or a
    worker dies or stalls (return the jobs that were in flight without a result; the rest stay
    queued; ``stalled`` gets job id -> the watchdog's account for each stalled job)."""
    ctx = multiprocessing.get_context()
    reports = ctx.SimpleQueue()
    hearts = _Heartbeats(ctx, workers)
    frozen: list[str] = []
    tick = None if stall_seconds is None else _tick(stall_seconds)
    with ProcessPoolExecutor(
        max_workers=workers,
        mp_context=ctx,
        initializer=_worker_init,
        initargs=(stall_seconds, (reports, hearts)),
    ) as pool:
        inflight: dict[Any, Job] = {}

        def fill() -> None:
            while len(inflight) < 2 * workers and queue:
                job = queue.popleft()
                try:
                    inflight[pool.submit(run_job, job)] = job
                except BrokenProcessPool:
                    queue.appendleft(job)
                    raise

        try:
            fill()
            while inflight:
                finished, _ = wait(list(inflight), timeout=tick, return_when=FIRST_COMPLETED)
                if stall_seconds is not None:
                    frozen += hearts.kill_silent(stall_seconds)
                for fut in finished:
                    result = fut.result()  # BrokenProcessPool when a worker died
                    on_result(inflight.pop(fut), result)
                fill()
        except BrokenProcessPool:
            suspects = []
            for fut, job in inflight.items():
                if fut.done() and not fut.cancelled() and fut.exception() is None:
                    on_result(job, fut.result())  # finished before the pool broke
                else:
                    suspects.append(job)
            while not reports.empty():
                jid, secs, where = reports.get()
                if stalled is not None:
                    stalled[jid] = (
                        f"its process ran no CPU time for {secs:g} s "
                        f"(stall_seconds), stuck at:\n{where.rstrip()}"
                    )
            for jid in frozen:
                if stalled is not None:
                    stalled[jid] = (
                        f"its worker process stopped altogether (no heartbeat for "
                        f"{stall_seconds:g} s: stopped by a signal, or blocked holding the "
                        f"GIL) and was killed"
                    )
            return suspects
        except KeyboardInterrupt:
            # drop the jobs not started; keep the ones running (a second Ctrl-C abandons them)
            running = [f for f in inflight if not f.cancel()]
            try:
                for fut in as_completed(running):
                    if fut.exception() is None:
                        on_result(inflight[fut], fut.result())
            except KeyboardInterrupt:
                pass
            raise
        except BaseException:
            for fut in inflight:
                fut.cancel()
            raise
    return []


def _run_local(
    jobs: list[Job],
    workers: int,
    on_result: Callable[[Job, dict], None],
    stall_seconds: float | None = STALL_SECONDS,
) -> None:
    """Run ``jobs`` with ``workers`` processes (1: in this process, no protection against a
    job that kills or blocks its process).  When a worker dies, or stalls (no progress for
    ``stall_seconds``), the pool is replaced; the jobs that were in flight are rerun one at a
    time on a one-worker pool, and a job whose worker dies or stalls ``MAX_WORKER_DEATHS``
    times there is stored as failed while the other runs go on."""
    if workers <= 1:
        for job in jobs:
            on_result(job, run_job(job))
        return
    queue = deque(jobs)
    while queue:
        for job in _pool_pass(queue, workers, on_result, stall_seconds):
            deaths, stalled = 0, {}
            while _pool_pass(deque([job]), 1, on_result, stall_seconds, stalled):
                deaths += 1
                if deaths >= MAX_WORKER_DEATHS:
                    on_result(job, _worker_died(job, deaths, stalled.get(job.job_id)))
                    break


def _run_dask(jobs: list[Job], scheduler: Any, on_result: Callable[[Job, dict], None]) -> None:
    from distributed import Client, as_completed

    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    futures = []
    try:
        by_key = {}
        for job in jobs:
            fut = client.submit(run_job, job, key=f"patrol-run-{job.job_id}", pure=False)
            by_key[fut.key] = job
            futures.append(fut)
        for fut in as_completed(futures):
            job = by_key[fut.key]
            if fut.status == "error":  # e.g. the task killed its workers
                exc = fut.exception()
                res = {
                    "job_id": job.job_id,
                    "status": "failed",
                    "summary": None,
                    "series": {},
                    "error": "".join(traceback.format_exception(exc)),
                    "started": None,
                    "finished": time.time(),
                    "worker": "dask",
                }
            else:
                res = fut.result()
            on_result(job, res)
            fut.release()
    except BaseException:
        client.cancel(futures)
        raise
    finally:
        if own:
            client.close()


def pending_jobs(
    jobs: Iterable[Job], statuses: dict[str, str], retry_failed: bool = False
) -> list[Job]:
    """The jobs with no stored result (failed ones too when ``retry_failed``), deduplicated."""
    keep = ("failed",) if retry_failed else ()
    seen, out = set(), []
    for job in jobs:
        jid = job.job_id
        if jid in seen or (jid in statuses and statuses[jid] not in keep):
            continue
        seen.add(jid)
        out.append(job)
    return out


def run_study(
    spec: StudySpec,
    db: str | Path,
    workers: int | None = None,
    executor: str = "local",
    scheduler: Any = None,
    quiet: bool = False,
    retry_failed: bool = False,
    limit: int | None = None,
    stall_seconds: float | None = STALL_SECONDS,
) -> StudyRun:
    """Validate ``spec``, then run every job not yet stored in ``db`` and store each result.

    ``workers``: local processes (default all cores; 1 runs in this process).  ``executor``
    "dask" sends the jobs to ``scheduler`` (an address, a ``distributed.Client`` or a
    cluster).  ``limit`` runs at most that many of the pending jobs (in job order: seeds
    outermost, so a prefix covers every algorithm and grid point; for benchmarks and smoke
    tests).  A KeyboardInterrupt stops the study after storing what has finished (the
    returned :class:`StudyRun` has ``interrupted=True``); re-running resumes.  A local worker
    process that dies is replaced and its job retried (:data:`MAX_WORKER_DEATHS`); so is one
    whose job runs no CPU time for ``stall_seconds`` (:data:`STALL_SECONDS`; None: no
    watchdog).
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor {executor!r}: must be one of {EXECUTORS}")
    if executor == "dask" and scheduler is None:
        raise ValueError("the dask executor needs a scheduler address (--scheduler tcp://...)")
    jobs = spec.jobs()  # raises StudyError before anything runs
    workers = default_workers() if workers is None else validate.count(workers, "workers", 1, 1024)
    if limit is not None:
        limit = validate.count(limit, "limit", 0, validate.MAX_JOBS)
    if stall_seconds is not None and not (
        isinstance(stall_seconds, (int, float))
        and not isinstance(stall_seconds, bool)
        and 0 < stall_seconds < float("inf")
    ):
        raise ValueError(f"stall_seconds = {stall_seconds!r}: must be None or a number > 0")
    store = ResultStore(db)
    try:
        store.register_study(spec.name, spec.to_dict(), [j.job_id for j in jobs])
        statuses = store.statuses()
        todo = pending_jobs(jobs, statuses, retry_failed)
        if limit is not None:
            todo = todo[:limit]
        n_unique = len({j.job_id for j in jobs})
        n_stored = sum(
            1
            for j in {j.job_id for j in jobs}
            if j in statuses and (statuses[j] == "done" or not retry_failed)
        )
        run = StudyRun(spec.name, Path(db), n_unique, n_stored)
        bar = _progress(len(todo), spec.name, quiet)
        if not quiet:
            where = f"dask {scheduler}" if executor == "dask" else f"{workers} worker(s)"
            old_failed = sum(1 for j in jobs if statuses.get(j.job_id) == "failed")
            extra = (
                f"; {old_failed} failed earlier (--retry-failed reruns them)"
                if old_failed and not retry_failed
                else ""
            )
            bar.write(
                f"study {spec.name!r}: {n_unique} jobs, {run.skipped} already stored"
                f"{extra}; running {len(todo)} on {where}"
            )

        def on_result(job: Job, result: dict) -> None:
            store.write(job, result)
            run.ran += 1
            if result["status"] == "done":
                run.done += 1
            else:
                run.failed += 1
                if not quiet:
                    last = (result.get("error") or "").strip().splitlines()[-1:]
                    bar.write(
                        f"run failed: {job.algorithm} seed {job.seed} ({job.job_id}): "
                        f"{last[0] if last else '?'}"
                    )
            bar.update(1)
            bar.set_postfix(failed=run.failed, refresh=False)

        t0 = time.perf_counter()
        try:
            if executor == "dask":
                _run_dask(todo, scheduler, on_result)
            else:
                _run_local(todo, workers, on_result, stall_seconds)
        except KeyboardInterrupt:
            run.interrupted = True
        finally:
            run.wall_time = time.perf_counter() - t0
            bar.close()
    finally:
        store.close()
    return run


def _progress(total: int, name: str, quiet: bool):
    from tqdm import tqdm

    return tqdm(
        total=total, desc=name, unit="run", disable=quiet, dynamic_ncols=True, leave=not quiet
    )
