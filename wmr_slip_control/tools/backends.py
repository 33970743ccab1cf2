"""Where the runs of a sweep or a tuning study execute, and what each run gives back.

The seam is :func:`run_chunk`: a chunk of ``(run index, Scenario)`` in, one flat metrics row per
run out, computed as one vectorised batch (core/batch.py). Every backend calls it and nothing
else, so a run's row is the same wherever it runs and whatever chunk it is in:

``local``
    in this process (the default);
``process``
    a pool of spawned processes on this machine;
``ray``
    Ray tasks, one per chunk: on a local instance bound to 127.0.0.1 (no ``--address``), or on
    the cluster at ``--address`` (docs/sweeps.md).

A row holds ``run``, ``diverged`` (the loop diverged or a value became non-finite),
``saturated`` (some command sat at a limit), ``failure`` (why it diverged, else "") and the
metrics of :func:`~..core.evaluation.evaluate_run`, the evaluation ``wmr_evaluate`` and
``wmr_paper`` use, with the windows from the run's true slip, flattened by :func:`metric_columns`.
"""

from __future__ import annotations

import contextlib
import ipaddress
import multiprocessing
import os
import re
import signal
import socket
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, Protocol

import numpy as np

from ..core.batch import BatchRun, simulate_batch
from ..core.evaluation import SLIP_VARIABLES, TRACKING_VARIABLES
from ..core.metrics import ResponseMetrics
from ..core.simulator import Scenario

BACKENDS = ("local", "process", "ray")
RunItem = tuple[int, Scenario]
Row = dict[str, Any]
IN_FLIGHT_PER_WORKER = 2
"""Chunks queued per worker: enough to keep it busy, few enough that an interrupt loses little."""
LOOPBACK = "127.0.0.1"
REACH_TIMEOUT = 5.0
"""Seconds to wait for a TCP connection to a Ray ``--address``: Ray itself retries for minutes."""


class BackendError(RuntimeError):
    """A backend that cannot start (Ray missing, an unreachable address); one line."""


def run_chunk(chunk: Sequence[RunItem]) -> list[Row]:
    """The execution seam: the scenarios of ``chunk`` as one vectorised batch
    (:func:`~..core.batch.simulate_batch`; runs on the physics plant run on their own inside it),
    one row per run, in order. A run's row does not depend on the chunk it ran in."""
    with np.errstate(all="ignore"):
        runs = simulate_batch([scenario for _, scenario in chunk])
    return [_row(index, run) for (index, _), run in zip(chunk, runs, strict=True)]


def run_row(index: int, scenario: Scenario) -> Row:
    """One run's row, as a sweep records it: a divergence or a non-finite value is flagged in
    it, never raised."""
    return run_chunk([(index, scenario)])[0]


def _row(index: int, run: BatchRun) -> Row:
    failure = run.reason or ""
    if run.diverged_at is not None:
        failure = f"diverged at t={run.diverged_at:.3f} s: {failure}"
    row: Row = {"run": index, "diverged": run.diverged, "saturated": run.saturated, "failure": failure}
    if run.metrics is not None:
        row.update(metric_columns(run.metrics))
    return row


def metric_columns(evaluation: dict[str, Any]) -> dict[str, Any]:
    """The evaluation's JSON paths flattened with dots, the ``windows`` and the ``tracking`` or
    ``slip`` level left out (their variable names are distinct): ``after_onset.x_e.rmse``,
    ``after_onset.s_L.rmse``, ``transient.start``, ``slip_settling.s_L.0.settling_time``,
    ``chattering_index.left``, ``saturated_share``. ``None`` means "did not settle"."""
    columns: dict[str, Any] = {}
    for window, entry in evaluation["windows"].items():
        columns[f"{window}.start"] = entry["start"]
        columns[f"{window}.end"] = entry["end"]
        for group in ("tracking", "slip"):
            for variable, metrics in entry[group].items():
                for metric, value in metrics.items():
                    columns[f"{window}.{variable}.{metric}"] = value
    for variable, entries in evaluation.get("slip_settling", {}).items():
        for k, entry in enumerate(entries):
            for key, value in entry.items():
                columns[f"slip_settling.{variable}.{k}.{key}"] = value
    for side, value in (evaluation.get("chattering_index") or {}).items():
        columns[f"chattering_index.{side}"] = value
    columns["saturated_share"] = evaluation.get("saturated_share")
    return columns


WINDOW_PATTERN = r"(transient|after_onset|perturbation(_[0-9]+)?|change_[0-9]+|whole)"
"""The names :func:`~..core.evaluation.change_windows` gives windows."""
_METRIC_NAME = re.compile("|".join((
    rf"{WINDOW_PATTERN}\.(start|end)",
    rf"{WINDOW_PATTERN}\.({'|'.join(name for name, _unit, _floor in TRACKING_VARIABLES)})"
    rf"\.({'|'.join(ResponseMetrics._fields)})",
    rf"{WINDOW_PATTERN}\.({'|'.join(name for name, _unit in SLIP_VARIABLES)})\.(rmse|max)",
    rf"slip_settling\.({'|'.join(name for name, _unit in SLIP_VARIABLES)})\.[0-9]+"
    r"\.(change_at|settled_from|settling_time)",
    r"chattering_index\.(left|right)", r"saturated_share")))


def is_metric_name(name: str) -> bool:
    """Whether :func:`metric_columns` can give a column ``name`` (``test_sweep`` checks this
    against a real evaluation's columns)."""
    return _METRIC_NAME.fullmatch(name) is not None


class Backend(Protocol):
    workers: int

    def imap(self, chunks: Iterable[list[RunItem]]) -> Iterator[list[Row]]:
        """The rows of each chunk, as chunks finish (not necessarily in order)."""
        ...

    def close(self) -> None: ...


class LocalBackend:
    workers = 1

    def imap(self, chunks: Iterable[list[RunItem]]) -> Iterator[list[Row]]:
        for chunk in chunks:
            yield run_chunk(chunk)

    def close(self) -> None:
        pass


def _ignore_interrupts() -> None:
    # Ctrl-C reaches the whole process group; the parent decides what an interrupt stops.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _interrupts_held() -> Iterator[list[int]]:
    """SIGINT and SIGTERM wait until the block ends, then show in the yielded list: an interrupt
    inside ``ray.init`` leaves the processes it had started running, out of ``ray.shutdown``'s reach."""
    held: list[int] = []
    signals = (signal.SIGINT, signal.SIGTERM)
    previous = {sig: signal.signal(sig, lambda signum, _frame: held.append(signum)) for sig in signals}
    try:
        yield held
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def _ray_keeps_sigterm_handler(ray: Any) -> Iterator[None]:
    """``ray.init`` first installs a SIGTERM handler that exits at once, which would undo
    :func:`_interrupts_held` for SIGTERM; its hook (Ray 2.x, private) is a no-op meanwhile."""
    utils = getattr(getattr(ray, "_private", None), "utils", None)
    if not hasattr(utils, "set_sigterm_handler"):
        yield
        return
    original = utils.set_sigterm_handler
    utils.set_sigterm_handler = lambda _handler: None
    try:
        yield
    finally:
        utils.set_sigterm_handler = original


class ProcessBackend:
    def __init__(self, workers: int) -> None:
        self.workers = workers
        # Spawned, not forked, like wmr_paper's pool: a fork copies whatever threads the parent runs.
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=_ignore_interrupts)

    def imap(self, chunks: Iterable[list[RunItem]]) -> Iterator[list[Row]]:
        pending: set[Future[list[Row]]] = set()
        for chunk in chunks:
            pending.add(self._pool.submit(run_chunk, chunk))
            if len(pending) >= self.workers * IN_FLIGHT_PER_WORKER:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                yield from (future.result() for future in done)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            yield from (future.result() for future in done)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class RayBackend:
    """Chunks as Ray tasks. Without an address, a local instance that listens and connects on
    127.0.0.1 only, without dashboard or usage reporting; with a loopback address, a driver that
    stays on loopback too."""

    def __init__(self, workers: int | None, address: str | None) -> None:
        """``workers``: the local instance's CPUs; with ``address``, the chunks in flight (None:
        the cluster's CPUs)."""
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        # Ray's crash handler also prints a stack dump for a SIGTERM, which stops a sweep cleanly.
        os.environ.setdefault("RAY_DISABLE_FAILURE_SIGNAL_HANDLER", "1")
        # A Ray Client address (ray://) starts no node here: nothing to keep on loopback.
        loopback = address is None or "://" not in address and _is_loopback(address)
        if loopback:
            # Ray otherwise replaces a loopback node address by the machine's outward IP and
            # listens on every interface; this switch keeps the whole instance on loopback. It
            # is read when Ray is imported.
            os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
        if address is not None:
            check_reachable(address)
        try:
            import ray
        except ImportError as exc:
            raise BackendError("the ray backend needs Ray: pip install .[sweep]") from exc
        self._ray = ray
        self._started = not ray.is_initialized()
        if self._started:
            options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                       "logging_level": "WARNING"}
            if loopback:
                options["_node_ip_address"] = LOOPBACK
            if address is None:
                options["num_cpus"] = workers
            try:
                with _interrupts_held() as held, _ray_keeps_sigterm_handler(ray):
                    # "local" starts a new instance even where RAY_ADDRESS names a cluster.
                    ray.init(address=address or "local", **options)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise BackendError(f"cannot start or reach Ray at {address or 'a local instance'}: "
                                   f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from exc
            if held:
                ray.shutdown()
                raise KeyboardInterrupt
        if loopback and ray.util.get_node_ip_address() != LOOPBACK:
            self.close()
            raise BackendError("the Ray driver did not bind to 127.0.0.1; was Ray imported before "
                               "the backend was opened?")
        # On a cluster, --workers caps the chunks in flight; without it, the cluster's CPUs do.
        self.workers = max(1, workers or int(ray.cluster_resources().get("CPU", 1)))
        self._task = ray.remote(run_chunk)

    def imap(self, chunks: Iterable[list[RunItem]]) -> Iterator[list[Row]]:
        ray = self._ray
        pending: list[Any] = []
        for chunk in chunks:
            pending.append(self._task.remote(chunk))
            if len(pending) >= self.workers * IN_FLIGHT_PER_WORKER:
                done, pending = ray.wait(pending, num_returns=1)
                yield from ray.get(done)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield from ray.get(done)

    def close(self) -> None:
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()


def _host_port(address: str) -> tuple[str, int | None]:
    """The host and port of a Ray address (``host:port``, ``ray://host:port``, ``[v6]:port``)."""
    rest = address.split("://", 1)[-1].rstrip("/")
    if rest.startswith("["):
        host, _, port = rest[1:].partition("]")
        port = port.lstrip(":")
    else:
        host, _, port = rest.rpartition(":") if rest.count(":") == 1 else (rest, "", "")
    return host, int(port) if port.isdigit() else None


def _is_loopback(address: str) -> bool:
    host, _port = _host_port(address)
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_reachable(address: str) -> None:
    """Refuse in one line an address where nothing listens: ``ray.init`` would wait for minutes.
    ``auto`` (the cluster this machine belongs to) is left to Ray."""
    if address == "auto":
        return
    host, port = _host_port(address)
    if not host or port is None:
        raise BackendError(f"--address {address}: expected host:port or ray://host:port, or auto")
    try:
        socket.create_connection((host, port), timeout=REACH_TIMEOUT).close()
    except OSError as exc:
        reason = "timed out" if isinstance(exc, TimeoutError) else exc.strerror or type(exc).__name__
        raise BackendError(f"cannot reach Ray at {address}: {reason}") from None


def open_backend(kind: str, workers: int | None = None, address: str | None = None) -> Backend:
    """A backend by name; ``workers`` defaults to the CPU count (the cluster's for Ray with an address)."""
    count = max(1, workers or os.cpu_count() or 1)
    if kind == "local":
        return LocalBackend()
    if kind == "process":
        return ProcessBackend(count)
    if kind == "ray":
        return RayBackend(workers if address else count, address)
    raise BackendError(f"unknown backend {kind!r}; expected one of {', '.join(BACKENDS)}")


def chunked(items: Iterable[RunItem], size: int) -> Iterator[list[RunItem]]:
    """``items`` in lists of ``size`` (the last may be shorter), built lazily."""
    chunk: list[RunItem] = []
    for item in items:
        chunk.append(item)
        if len(chunk) == size:
            yield chunk
            chunk = []
    if chunk:
        yield chunk
