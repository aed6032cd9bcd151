"""Running the episodes of an evaluation on a ``dask.distributed`` cluster.

This module owns :class:`DaskBackend`, the :class:`~riskltl.experiments.evaluation.runner.EpisodeBackend`
of ``riskltl evaluate --scheduler ADDRESS``: every episode is one task submitted to the scheduler
at ``ADDRESS`` (``tcp://host:8786``), or to a :class:`distributed.LocalCluster` started for the
run (``"local"``: ``jobs`` worker processes of one thread each, no dashboard, loopback only) and
closed after it. Each task runs the same :func:`~riskltl.experiments.evaluation.runner._run_one`
as the local pool, so the records are the same; they come back in completion order (the journal)
and :func:`~riskltl.experiments.evaluation.runner.run_episodes` puts them in task order.

Failures:

- an exception of the episode is an error record made on the worker, as in the pool;
- a worker process that dies while running an episode makes the scheduler run the episode again
  elsewhere; when it has killed ``distributed.scheduler.allowed-failures + 1`` workers (4 by
  default) the scheduler gives up on it (``KilledWorker``) and it becomes an error record;
- any other failure of a task (e.g. a result that cannot be sent back) is an error record;
- a lost scheduler (the futures cancelled under us) is a :class:`~riskltl.errors.RiskLTLError`:
  the finished episodes are in the journal and ``--append`` runs the others later (they are not
  recorded as errors, which would count as recorded);
- closing the iterator early (Ctrl-C, SIGTERM, ``on_record`` raising) cancels every future that
  has not finished; leaving the ``with`` block closes the client and the local cluster.

``dask`` and ``distributed`` are imported only when a backend connects: without them that is a
:class:`~riskltl.errors.MissingExtraError` naming ``pip install 'riskltl[cluster]'``.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import uuid
from typing import Any, Callable, Iterator, Sequence

from riskltl.errors import MissingExtraError, RiskLTLError, ScenarioError
from riskltl.experiments.evaluation.runner import _check_jobs, _run_one
from riskltl.experiments.evaluation.tasks import EpisodeTask, error_record

__all__ = ["DaskBackend", "LOCAL", "CONNECT_TIMEOUT_S"]

log = logging.getLogger("riskltl.experiments.evaluation")

#: The scheduler address that starts a LocalCluster for the run.
LOCAL = "local"

#: Seconds to wait for the scheduler before giving up (distributed's connect timeout).
CONNECT_TIMEOUT_S = 10.0


def _distributed() -> Any:
    """Import ``distributed`` or raise :class:`MissingExtraError`."""
    try:
        import dask  # noqa: F401
        import distributed
    except ImportError as exc:
        raise MissingExtraError(
            f"dask.distributed is not installed ({exc}); install the extra: pip install 'riskltl[cluster]'"
        ) from None
    return distributed


def _probe(distributed: Any, address: str, timeout: float) -> None:
    """Open and close one connection to ``address`` (raises OSError, TimeoutError or ValueError).

    In a thread of its own, so that it works when the caller runs an event loop (a notebook).
    """
    async def probe() -> None:
        comm = await distributed.comm.connect(address, timeout=timeout)
        await comm.close()

    with concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="riskltl-dask-probe") as pool:
        pool.submit(asyncio.run, probe()).result()


class DaskBackend:
    """Episodes as tasks of a ``dask.distributed`` scheduler; a context manager.

    Parameters
    ----------
    address
        The scheduler (``tcp://host:8786``, any address :class:`distributed.Client` takes), or
        ``"local"`` for a :class:`distributed.LocalCluster` of ``jobs`` worker processes started
        on entering and closed on leaving.
    jobs
        Workers of the local cluster (an integer >= 1); a remote cluster has its own workers.
    connect_timeout
        Seconds to wait for the scheduler (default :data:`CONNECT_TIMEOUT_S`).
    processes
        Local cluster only: worker processes (True, the default) or threads of this process.

    Raises
    ------
    MissingExtraError
        ``dask[distributed]`` is not installed (on entering).
    RiskLTLError
        The scheduler cannot be reached within ``connect_timeout`` (the message names the address),
        or the local cluster cannot start.
    """

    def __init__(self, address: str, jobs: int = 1, connect_timeout: float | None = None,
                 processes: bool = True) -> None:
        if not isinstance(address, str) or not address.strip():
            raise ScenarioError(f"the dask scheduler address must be a non-empty string, got {address!r}")
        self.address = address.strip()
        self.jobs = _check_jobs(jobs)
        self.connect_timeout = float(CONNECT_TIMEOUT_S if connect_timeout is None else connect_timeout)
        self.processes = bool(processes)
        self.client: Any = None
        self.cluster: Any = None

    # ------------------------------------------------------------ lifetime
    def open(self) -> "DaskBackend":
        """Connect to the scheduler (start the local cluster first); a second call does nothing."""
        if self.client is not None:
            return self
        distributed = _distributed()
        try:
            if self.address == LOCAL:
                import dask

                # saturation 1: a worker holds only the episode it runs, so a crash blames no other
                with dask.config.set({"distributed.scheduler.worker-saturation": 1.0}):
                    self.cluster = distributed.LocalCluster(
                        n_workers=self.jobs, threads_per_worker=1, processes=self.processes, host="127.0.0.1",
                        scheduler_port=0, dashboard_address=None, silence_logs=logging.CRITICAL)
                self.client = distributed.Client(self.cluster, timeout=self.connect_timeout, set_as_default=False)
            else:
                _probe(distributed, self.address, self.connect_timeout)  # a Client that fails to connect lingers
                self.client = distributed.Client(self.address, timeout=self.connect_timeout, set_as_default=False)
        except BaseException as exc:
            self.close()
            if not isinstance(exc, (OSError, TimeoutError, ValueError, RuntimeError)):
                raise
            where = ("start a local dask cluster (--scheduler local)" if self.address == LOCAL
                     else f"reach the dask scheduler at {self.address} within {self.connect_timeout:g} s")
            raise RiskLTLError(f"cannot {where}: {type(exc).__name__}: {exc}; check that `dask scheduler` "
                               "runs there and that this machine can connect to it") from None
        return self

    def close(self) -> None:
        """Close the client, then the local cluster (its workers end); safe to call twice."""
        client, cluster, self.client, self.cluster = self.client, self.cluster, None, None
        for thing in (client, cluster):
            if thing is not None:
                try:
                    thing.close()
                except Exception as exc:  # noqa: BLE001 - closing must not hide what ended the run
                    log.debug("closing %r: %s", thing, exc)

    def __enter__(self) -> "DaskBackend":
        return self.open()

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # --------------------------------------------------------------- running
    def run(self, items: Sequence[tuple[int, EpisodeTask]],
            episode_fn: Callable[[EpisodeTask], dict]) -> Iterator[tuple[int, dict[str, Any]]]:
        """Submit every item; yield ``(index, record)`` as each finishes (connects first if needed)."""
        self.open()
        return self._stream(list(items), episode_fn)

    def _stream(self, items: list[tuple[int, EpisodeTask]],
                episode_fn: Callable[[EpisodeTask], dict]) -> Iterator[tuple[int, dict[str, Any]]]:
        import dask

        distributed = _distributed()
        client = self.client
        run_id = uuid.uuid4().hex[:12]
        owner: dict[str, tuple[int, EpisodeTask]] = {}
        retried: set[int] = set()
        live: dict[str, Any] = {}

        def submit(index: int, task: EpisodeTask, tag: str = "") -> Any:
            fut = client.submit(_run_one, episode_fn, task, key=f"riskltl-episode-{run_id}-{index}{tag}", pure=False)
            owner[fut.key], live[fut.key] = (index, task), fut
            return fut

        ok = False
        # a dead worker's results are fetched again elsewhere: do not wait distributed's 30 s for it
        with dask.config.set({"distributed.comm.timeouts.connect": f"{self.connect_timeout:g}s"}):
            try:
                suspects: list[tuple[int, EpisodeTask]] = []
                waves = [[submit(i, t) for i, t in items]]
                while waves:
                    for fut, result in distributed.as_completed(waves.pop(0), loop=client.loop, with_results=True,
                                                                raise_errors=False):
                        index, task = owner.pop(fut.key)
                        live.pop(fut.key, None)
                        if _killed_worker(result) and index not in retried:
                            # blamed for a worker's death, maybe only queued there: run it again alone
                            retried.add(index)
                            suspects.append((index, task))
                            continue
                        yield index, _record_of(fut, result, task, self.address)
                        fut.release()  # the worker may forget the result
                    if suspects:  # one at a time, so that a crash blames only the episode that caused it
                        index, task = suspects.pop(0)
                        waves.append([submit(index, task, "-alone")])
                ok = True
            finally:
                if not ok:  # interrupted: drop what has not run, stop what runs
                    try:
                        client.cancel(list(live.values()), force=True)
                    except Exception as exc:  # noqa: BLE001
                        log.debug("cancelling the episodes: %s", exc)


def _killed_worker(result: Any) -> bool:
    exc = result[1] if isinstance(result, tuple) and len(result) == 3 else result
    return type(exc).__name__ == "KilledWorker"


def _record_of(fut: Any, result: Any, task: EpisodeTask, address: str) -> dict[str, Any]:
    """The record a finished future brings: its result, or an error record for a failed task."""
    if isinstance(result, dict):  # a record: the task ran to its end on some worker (the future's status
        return result             # may already read otherwise while a crashed worker's tasks are moved)
    if fut.status == "cancelled" or type(result).__name__ == "CancelledError":
        raise RiskLTLError(
            f"the dask scheduler at {address} cancelled the episodes (lost connection or scheduler shut "
            "down); the finished episodes are in records.jsonl: the same command with --append runs the others")
    if isinstance(result, tuple) and len(result) == 3 and isinstance(result[1], BaseException):
        result = result[1]  # (type, exception, traceback) of a task that raised
    if isinstance(result, BaseException):
        text = f"{type(result).__name__}: {result}"
        if type(result).__name__ == "KilledWorker":
            text = f"KilledWorker: the dask worker process died while running this episode ({result})"
        return error_record(task, text)
    return error_record(task, f"TypeError: the dask task returned {type(result).__name__}, not a record")
