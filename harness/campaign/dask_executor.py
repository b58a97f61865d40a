"""Run campaign batches on Dask distributed (``robustray campaign --executor dask``).

The batch is the unit of work (docs/design.md section 7): the runner plans, keys and records
batches exactly as with the local pool; this module only changes *where* a job runs. A
:class:`DaskPool` has the interface of :class:`harness.campaign.pool.Pool` (``submit``,
``wait``, ``free``, ``busy``, ``close``), and the runner's ``executor`` hook builds one, so
the results directory, the resume rules and the summary are the runner's own.

Where a job runs
----------------
Each Dask task (:func:`run_job`) hands its job to an isolated harness worker process started
by that Dask worker (a one-process :class:`~harness.campaign.pool.Pool`, kept for the Dask
worker's life so loaded targets stay cached). Foreign code therefore never runs inside the
Dask worker: a segfault or a hang of a target is reported as the same ``died`` / ``timeout``
event as on the local pool and bisected by the runner in the same way, instead of killing
Dask workers until the scheduler gives up (``KilledWorker``). Targets and plugins are loaded
on the worker by their spec; a relative ``file.py:attr`` target or ``.py`` plugin is resolved
against the driver's working directory when that directory exists on the worker (always true
for a LocalCluster; on other machines use a shared filesystem or absolute paths).

Streaming and resume
--------------------
The driver tracks its futures with ``distributed.as_completed``; each finished batch is
returned to the runner at once, which appends it to ``results.jsonl`` (fsynced) before the
next one is taken. A Dask worker that dies mid-task loses nothing: the scheduler re-runs the
task on another worker, the job is deterministic (its seed is in the job), and the driver
receives exactly one answer per future, so nothing is counted twice. A task that fails for an
infrastructure reason (the scheduler gave up after repeated worker deaths, a lost
connection) is resubmitted up to ``retries`` times and then aborts the run with
:class:`CampaignError`; the batches not yet recorded are run on resume.

Answers cross as JSON text (the worker's reply re-serialised by :func:`jsonio.dumps`); the
driver never unpickles an object built by foreign code (docs/design.md section 9).
"""

from __future__ import annotations

import atexit
import json
import os
import shutil
import tempfile
import threading
import time
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from robustray.errors import InvalidArgument, describe

from .errors import CampaignError
from .jsonio import dumps
from .pool import Event, Pool
from .spec import CampaignSpec

__all__ = [
    "EXTRA_HINT",
    "SIZE_REFRESH",
    "WORKER_WAIT",
    "DaskPool",
    "dask_executor",
    "import_distributed",
    "run_job",
]

#: What a missing dask[distributed] error tells the user to do.
EXTRA_HINT = 'install the optional extra: pip install "robustray[dask]"'

#: Seconds a driver waits for a remote scheduler to have at least one worker.
WORKER_WAIT = 60.0
#: Seconds between refreshes of the cluster's thread count (workers may join or leave).
SIZE_REFRESH = 2.0


def import_distributed() -> Any:
    """``distributed``, or a :class:`CampaignError` naming the extra that provides it."""
    try:
        import distributed
    except ImportError as exc:
        raise CampaignError(
            f"the Dask executor needs dask.distributed, which cannot be imported ({exc}); "
            + EXTRA_HINT
        ) from exc
    return distributed


# -- worker side -----------------------------------------------------------------------------

_local = threading.local()
_all_pools: list[tuple[Pool, str]] = []
_all_lock = threading.Lock()


def _close_pools() -> None:
    with _all_lock:
        for pool, log_dir in _all_pools:
            pool.close()
            shutil.rmtree(log_dir, ignore_errors=True)
        _all_pools.clear()


atexit.register(_close_pools)


def _harness_pool(plugins: tuple[str, ...]) -> Pool:
    """This thread's one-process harness pool for ``plugins`` (started on first use)."""
    pools: dict[tuple[str, ...], Pool] = getattr(_local, "pools", None) or {}
    _local.pools = pools
    if plugins not in pools:
        log_dir = tempfile.mkdtemp(prefix="robustray-dask-worker-")
        pools[plugins] = Pool(1, list(plugins), Path(log_dir))
        with _all_lock:
            _all_pools.append((pools[plugins], log_dir))
    return pools[plugins]


def _on_worker(path: str, cwd: str) -> str:
    """A relative path resolved against the driver's directory when that exists here."""
    if os.path.isabs(path) or not os.path.isdir(cwd):
        return path
    full = os.path.join(cwd, path)
    return full if os.path.exists(full) else path


def _localize(job: dict[str, Any], cwd: str) -> dict[str, Any]:
    from harness.targets import parse_spec

    target = job.get("target")
    if not isinstance(target, str):
        return job
    try:
        kind, location, attr = parse_spec(target)
    except InvalidArgument:
        return job  # the worker reports the bad spec itself
    _, sep, query = target.partition("?")  # the parameters, kept as they are
    params = f"?{query}" if sep else ""
    if kind == "file":
        return {**job, "target": f"{_on_worker(location, cwd)}:{attr}{params}"}
    if kind == "c":
        return {**job, "target": f"c:{_on_worker(location, cwd)}{params}"}
    return job


def run_job(job_text: str, timeout: float, plugins: Sequence[str], cwd: str) -> str:
    """Run one campaign job on this Dask worker in an isolated harness process.

    Returns the :class:`~harness.campaign.pool.Event` as JSON text: ``{"kind": "ok" |
    "error" | "died" | "timeout", "reply", "exitcode", "log", "stage"}``, or ``{"fatal": message}``
    when the harness worker cannot start (a plugin fails to import): retrying cannot help.
    """
    job = _localize(json.loads(job_text), cwd)
    plugins = tuple(_on_worker(p, cwd) if p.endswith(".py") else p for p in plugins)
    pool = _harness_pool(plugins)
    try:
        pool.submit(0, job, timeout)
        events: list[Event] = []
        while not events:
            events = pool.wait(1.0)
    except CampaignError as exc:
        return dumps({"fatal": str(exc)})
    ev = events[0]
    return dumps(
        {
            "kind": ev.kind,
            "reply": ev.reply,
            "exitcode": ev.exitcode,
            "log": ev.log,
            "stage": ev.stage,
        }
    )


# -- driver side -----------------------------------------------------------------------------


class DaskPool:
    """The runner's job pool on a Dask cluster (the interface of :class:`Pool`).

    Parameters
    ----------
    client : distributed.Client
        A connected client.
    plugins : sequence of str
        The campaign's plugins (imported by every harness worker).
    size : int or None
        Jobs in flight at once; None follows the cluster's total thread count (refreshed
        every ``SIZE_REFRESH`` s), so every Dask thread has one job and no long queue builds
        up behind a slow one.
    retries : int
        Resubmissions of a task that failed for an infrastructure reason before the run is
        aborted (see the module docs).
    owns_client : bool
        Close ``client`` in :meth:`close` (it was opened for this campaign).
    cluster : object or None
        A cluster this pool owns (started by :func:`dask_executor`): closed after the client.
    """

    def __init__(
        self,
        client: Any,
        plugins: Sequence[str],
        *,
        size: int | None = None,
        retries: int = 3,
        owns_client: bool = False,
        cluster: Any = None,
    ) -> None:
        distributed = import_distributed()
        if size is not None and (isinstance(size, bool) or not isinstance(size, int) or size < 1):
            raise InvalidArgument(f"size={describe(size)} must be a positive int or None")
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise InvalidArgument(f"retries={describe(retries)} must be a non-negative int")
        self.client = client
        self.plugins = list(plugins)
        self.retries = retries
        self._fixed_size = size
        self._owns_client = owns_client or cluster is not None
        self._cluster = cluster
        self._cwd = os.getcwd()
        self._ac = distributed.as_completed(with_results=True, raise_errors=False)
        # future key -> (future, job id, job, timeout, attempts so far)
        self._running: dict[str, tuple[Any, Any, dict[str, Any], float, int]] = {}
        self._size = size or 1
        self._size_at = -float("inf")
        if size is None:
            self._refresh_size(wait_for_workers=True)

    # -- the Pool interface ---------------------------------------------------------------

    @property
    def size(self) -> int:
        """The cluster's thread count (refreshed every SIZE_REFRESH seconds unless fixed)."""
        if self._fixed_size is None and time.monotonic() - self._size_at > SIZE_REFRESH:
            self._refresh_size()
        return self._size

    @property
    def busy(self) -> int:
        """How many jobs are running."""
        return len(self._running)

    @property
    def free(self) -> int:
        """How many more jobs the cluster can take now."""
        return max(0, self.size - self.busy)

    def submit(self, job_id: Any, job: dict[str, Any], timeout: float) -> None:
        """Send ``job`` to the cluster; its end is an :class:`Event` of :meth:`wait`, as for
        :class:`~harness.campaign.pool.Pool`."""
        self._submit(job_id, job, timeout, 0)

    def wait(self, timeout: float) -> list[Event]:
        """Events of the jobs that finished within ``timeout`` seconds (maybe none)."""
        deadline = time.monotonic() + timeout
        while not self._ac.has_ready():
            left = deadline - time.monotonic()
            if left <= 0:
                break
            if not self._running:
                time.sleep(left)
                break
            with self._ac.thread_condition:
                self._ac.thread_condition.wait(min(left, 0.1))
        events = []
        for future, result in self._ac.next_batch(block=False):
            ev = self._event(future, result)
            if ev is not None:
                events.append(ev)
        return events

    def close(self) -> None:
        """Cancel the running jobs and close the client and cluster this pool started."""
        for future, *_ in self._running.values():
            future.cancel()
        self._running.clear()
        if self._owns_client:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()

    # -- internals --------------------------------------------------------------------------

    def _refresh_size(self, wait_for_workers: bool = False) -> None:
        if wait_for_workers:
            try:
                self.client.wait_for_workers(1, timeout=WORKER_WAIT)
            except TimeoutError as exc:
                raise CampaignError(
                    f"the Dask scheduler {self.client.scheduler.address} has no worker after "
                    f"{WORKER_WAIT:.0f} s; start some with `dask worker ADDRESS`"
                ) from exc
        self._size = max(1, sum(self.client.nthreads().values()))
        self._size_at = time.monotonic()

    def _submit(self, job_id: Any, job: dict[str, Any], timeout: float, attempts: int) -> None:
        # A unique key per submission: Dask must never merge two jobs (or two attempts) into
        # one cached result, and pure=False alone still lets a retried key collide.
        key = f"robustray-{job.get('op', 'job')}-{uuid.uuid4().hex}"
        future = self.client.submit(
            run_job, dumps(job), timeout, self.plugins, self._cwd, key=key, pure=False
        )
        self._running[key] = (future, job_id, job, timeout, attempts)
        self._ac.add(future)

    def _event(self, future: Any, result: Any) -> Event | None:
        entry = self._running.pop(future.key, None)
        if entry is None:
            return None  # cancelled by close()
        _, job_id, job, timeout, attempts = entry
        if future.status != "finished":
            exc = result[1] if isinstance(result, tuple) and len(result) == 3 else result
            if attempts >= self.retries:
                raise CampaignError(
                    f"the Dask task for job {job_id!r} failed {attempts + 1} times "
                    f"({type(exc).__name__}: {exc}); the recorded batches are kept: re-run "
                    "the same command to resume"
                )
            self._submit(job_id, job, timeout, attempts + 1)
            return None
        data = json.loads(result)
        if "fatal" in data:
            raise CampaignError(f"a harness worker could not start on Dask: {data['fatal']}")
        return Event(
            job_id, data["kind"], data["reply"], data["exitcode"], data["log"], data.get("stage")
        )


def dask_executor(
    scheduler: str | None = None,
    *,
    client: Any = None,
    n_workers: int | None = None,
    retries: int = 3,
    connect_timeout: float = 30.0,
) -> Any:
    """An ``executor`` for :func:`harness.campaign.run_campaign` that runs jobs on Dask.

    Parameters
    ----------
    scheduler : str or None
        Address of a running scheduler (``tcp://HOST:PORT``). None (and no ``client``) starts
        a LocalCluster of ``n_workers`` processes (default: the spec's worker count) with one
        thread each and its HTTP server on a free port (``":0"``: two campaigns never
        fight over 8787), closed when the campaign ends.
    client : distributed.Client or None
        An existing client to use instead (left open at the end).
    n_workers : int or None
        LocalCluster size; None is ``spec.n_workers``.
    retries : int
        See :class:`DaskPool`.
    connect_timeout : float
        Seconds to wait for the scheduler at ``scheduler`` to answer.
    """
    import_distributed()
    if scheduler is not None and client is not None:
        raise InvalidArgument("pass scheduler= or client=, not both")
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler):
        raise InvalidArgument(
            f"scheduler={describe(scheduler)} must be an address such as 'tcp://HOST:8786'"
        )

    def build(spec: CampaignSpec, log_dir: Path) -> DaskPool:
        distributed = import_distributed()
        if client is not None:
            return DaskPool(client, spec.plugins, retries=retries)
        if scheduler is not None:
            try:
                c = distributed.Client(scheduler, timeout=connect_timeout)
            except (OSError, TimeoutError) as exc:
                raise CampaignError(
                    f"cannot connect to the Dask scheduler {scheduler!r}: {exc}"
                ) from exc
            return DaskPool(c, spec.plugins, retries=retries, owns_client=True)
        cluster = distributed.LocalCluster(
            n_workers=n_workers or spec.n_workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
        )
        return DaskPool(distributed.Client(cluster), spec.plugins, retries=retries, cluster=cluster)

    return build
