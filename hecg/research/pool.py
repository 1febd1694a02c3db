"""Where a sweep's episodes run: one interface, a local process pool or a Ray cluster.

A runner takes the jobs of a sweep (an episode's configuration, its key, its session file)
and yields one result row per episode as episodes finish, in whatever order they finish.
An episode is decided by its configuration alone, so the rows do not depend on which runner
ran them or on how it scheduled them (:func:`hecg.records.results.comparable` rows are equal).

>>> from hecg.episodes.episode import EpisodeConfig
>>> jobs = [job(EpisodeConfig("27_2", v, 1, 0.3)) for v in ("flat", "full")]
>>> rows = list(LocalPool(1).run(jobs))
>>> [r["variant"] for r in rows], rows[0]["key"] == jobs[0]["key"]
(['flat', 'full'], True)
"""

from __future__ import annotations

import atexit
import hashlib
import importlib.util
import logging
import multiprocessing as mp
import os
import shutil
import socket
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.exceptions import ConfigError, HECGError
from hecg.io.safeio import atomic_write
from hecg.records.results import episode_key

Job = dict[str, Any]   # {"config": EpisodeConfig.to_json(), "key": str, "session": str | None}

# a Ray head started here binds to the loopback interface only
LOOPBACK = "127.0.0.1"
_RAY_LOOPBACK_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"   # "0": the node IP stays 127.0.0.1


def job(cfg: EpisodeConfig, session: str | None = None) -> Job:
    """The job of one episode (plain data: it crosses process and machine boundaries)."""
    return {"config": cfg.to_json(), "key": episode_key(cfg), "session": session}


def run_job(j: Job) -> dict[str, Any]:
    """Run one episode; its result row, keyed."""
    cfg = EpisodeConfig.from_json(j["config"])
    session = j.get("session")
    res = run_episode(cfg, record=session is not None, session_path=session)
    row = res.to_json()
    row["threshold_scale"] = cfg.threshold_scale
    row["key"] = j["key"]
    return row


def run_chunk(jobs: Sequence[Job], experience: tuple[str, bytes] | None = None
              ) -> list[dict[str, Any]]:
    """Run a few episodes in a row (one task's episodes share its loaded scene).

    ``experience``: ``(sha256, content)`` of the sweep's experience snapshot, shipped to a
    worker on another machine; it is written once to a local file that the episodes read.
    """
    if experience is not None:
        local = local_snapshot(*experience)
        jobs = [{**j, "config": {**j["config"], "experience": local}}
                if j["config"].get("experience") else j for j in jobs]
    return [run_job(j) for j in jobs]


#: the experience snapshots this worker process wrote, by digest (each in a private folder)
_SNAPSHOTS: dict[str, Path] = {}


def local_snapshot(sha: str, content: bytes) -> str:
    """A local file holding ``content``, the experience snapshot of digest ``sha``.

    The file lives in a folder of its own, made by this process (``mkdtemp``: unique name,
    mode 0700), never at a name someone else could have put a file at first; it is reused
    by the worker's later chunks only while its content still has that digest, and removed
    at exit.
    """
    if hashlib.sha256(content).hexdigest() != sha:
        raise ConfigError("the experience snapshot shipped to this worker does not match its "
                          "digest")
    path = _SNAPSHOTS.get(sha)
    if path is not None and _digest(path) == sha:
        return str(path)
    from hecg.ccgr.store import suffix_of

    folder = Path(tempfile.mkdtemp(prefix="hecg-experience-"))
    atexit.register(shutil.rmtree, folder, True)
    path = folder / ("experience" + suffix_of(content))    # a store's snapshot: .sqlite
    atomic_write(path, content, error=ConfigError)
    _SNAPSHOTS[sha] = path
    return str(path)


def snapshot_of(sha: str) -> Path | None:
    """The file :func:`local_snapshot` wrote in this process for digest ``sha``, if any."""
    return _SNAPSHOTS.get(sha)


def _digest(path: Path) -> str | None:
    """The SHA-256 of a file's content (``None`` when it cannot be read)."""
    h = hashlib.sha256()
    from hecg.exceptions import HECGError
    from hecg.io import safeio

    try:
        with safeio.open_regular(path) as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except (OSError, HECGError):
        return None
    return h.hexdigest()


def _snapshot_payload(jobs: Sequence[Job]) -> tuple[str, bytes] | None:
    """The experience file the jobs read, as ``(sha256, content)`` (None if none)."""
    paths = {j["config"].get("experience") for j in jobs
             if j["config"].get("retrieval", "none") != "none" and j["config"].get("experience")}
    from hecg.exceptions import ConfigError
    from hecg.io import safeio

    if len(paths) != 1 or not safeio.is_regular(next(iter(paths))):
        return None
    path = paths.pop()
    content = safeio.read_bytes(path, kind="experience", error=ConfigError,
                                what=f"experience {path}")
    return hashlib.sha256(content).hexdigest(), content


def chunks(jobs: Sequence[Job], workers: int, size: int | None = None) -> list[list[Job]]:
    """The jobs in consecutive pieces, one message to a worker each, in job order.

    A piece holds one task's episodes (at most 16), so a worker loads a task's scene once
    and the other worker does not load it at all; the last ``8 * workers`` episodes go one
    by one, so that the workers finish together. ``size`` gives fixed-size pieces instead.
    """
    if size is not None:
        return [list(jobs[i:i + size]) for i in range(0, len(jobs), size)]
    pieces: list[list[Job]] = []
    for j in jobs:
        last = pieces[-1] if pieces else None
        if last and len(last) < 16 and last[-1]["config"]["task_id"] == j["config"]["task_id"]:
            last.append(j)
        else:
            pieces.append([j])
    tail: list[list[Job]] = []
    while pieces and sum(map(len, tail)) < 8 * max(workers, 1):
        tail.insert(0, pieces.pop())
    return pieces + [[j] for piece in tail for j in piece]


class Runner(Protocol):
    """Runs jobs; yields each episode's row as it finishes."""

    name: str

    def run(self, jobs: Sequence[Job]) -> Iterator[dict[str, Any]]: ...

    def close(self) -> None: ...


@runtime_checkable
class Describes(Protocol):
    """A runner that says where it runs in a phrase (``hecg bench`` writes it into its
    results' ``config.runner``; a runner without it is named by its ``name``)."""

    def describe(self) -> str: ...


def describe(runner: Runner) -> str:
    """The runner's :meth:`Describes.describe`, else its ``name``."""
    return runner.describe() if isinstance(runner, Describes) else runner.name


def share_cores(workers: int) -> None:
    """In a pool worker: give the embedded model this worker's share of the cores
    (``$HECG_LLM_THREADS``, unless it is set already). Without it every worker took all
    the cores when the sweep started on an idle machine, and the workers' threads then
    waited for each other: a Phi call took 40 to 85 s instead of 2 to 4 s (two workers, two
    cores).

    >>> import os
    >>> old = os.environ.pop("HECG_LLM_THREADS", None)
    >>> share_cores(64); os.environ["HECG_LLM_THREADS"]
    '1'
    >>> _ = os.environ.pop("HECG_LLM_THREADS"); os.environ.update({"HECG_LLM_THREADS": old} if old else {})
    """
    os.environ.setdefault("HECG_LLM_THREADS", str(max(1, (os.cpu_count() or 1) // max(1, workers))))


class LocalPool:
    """Episodes in this process (``workers=1``) or in a pool of forked worker processes.

    Parameters
    ----------
    workers : processes; 1 runs every episode here, one after another.
    chunk : episodes per message to a worker (default: see :func:`chunks`).
    """

    name = "local"

    def __init__(self, workers: int = 1, chunk: int | None = None):
        if workers < 1:
            raise ConfigError("--workers must be at least 1")
        self.workers = workers
        self.chunk = chunk

    def run(self, jobs: Sequence[Job]) -> Iterator[dict[str, Any]]:
        if self.workers == 1 or len(jobs) <= 1:
            for j in jobs:
                yield run_job(j)
            return
        parts = chunks(jobs, self.workers, self.chunk)
        n = min(self.workers, len(parts))
        pool = mp.get_context("fork").Pool(n, initializer=share_cores, initargs=(n,))
        try:
            for rows in pool.imap_unordered(run_chunk, parts):
                yield from rows
            pool.close()        # the workers finish and exit on their own
        except BaseException:   # an error, ^C, or the caller stopped reading
            pool.terminate()
            raise
        finally:
            pool.join()

    def close(self) -> None:
        pass

    def describe(self) -> str:
        return f"local pool, {self.workers} worker{'s' * (self.workers > 1)}"


class RayRunner:
    """Episodes as Ray tasks, a few per task, on a cluster.

    Parameters
    ----------
    address : ``None`` uses the Ray this process is already connected to (or starts a local
        one); ``"auto"`` finds a cluster on this machine or starts a local one (bound to
        127.0.0.1); ``"HOST:PORT"`` connects to that cluster's head.
    num_cpus : CPUs of a local cluster started here (default: all).
    chunk : episodes per Ray task (default: see :func:`chunks`).

    Ray is imported only when the first sweep runs.
    """

    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None,
                 chunk: int | None = None):
        if address is not None and address != "auto":
            _split_address(address)          # a bad address fails before any work
        self.address = address
        self.num_cpus = num_cpus
        self.chunk = chunk
        self._ray = None
        self._started = False

    def connect(self):
        """Import Ray and connect (or start a local cluster); returns the ``ray`` module."""
        if self._ray is None:
            self._ray, self._started = connect_ray(self.address, self.num_cpus)
        return self._ray

    def run(self, jobs: Sequence[Job]) -> Iterator[dict[str, Any]]:
        ray = self.connect()
        cpus = max(int(ray.cluster_resources().get("CPU", 1)), 1)
        task = ray.remote(num_cpus=1)(run_chunk)
        # the experience snapshot goes through the object store once: a worker on another
        # machine reads the same bytes, not a path that exists only here
        payload = _snapshot_payload(jobs)
        shipped = ray.put(payload) if payload is not None else None
        pending = [task.remote(part, shipped) for part in chunks(jobs, cpus, self.chunk)]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    yield from _ray_get(ray, ref)
        finally:
            for ref in pending:
                ray.cancel(ref)

    def close(self) -> None:
        """Disconnect; a cluster started here is shut down."""
        if self._ray is not None and self._started:
            self._ray.shutdown()
        self._ray, self._started = None, False

    def describe(self) -> str:
        return f"ray ({self.address or 'this process'})"

    def cluster(self) -> str:
        """Which Ray cluster runs the episodes, in a phrase: its head's address, its CPUs
        and how it was reached (connects first)."""
        ray = self.connect()
        try:
            head = ray.get_runtime_context().gcs_address
        except (AttributeError, RuntimeError):
            head = self.address or "?"
        cpus = int(ray.cluster_resources().get("CPU", 0))
        how = ("a local cluster started for this run, shut down afterwards" if self._started
               else "found on this machine" if self.address == "auto"
               else "the one this process was connected to" if self.address is None
               else "as given")
        return f"the Ray cluster at {head} ({how}), {cpus} CPUs"


def _ray_get(ray, ref) -> list[dict[str, Any]]:
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as exc:
        cause = getattr(exc, "cause", None)
        if isinstance(cause, HECGError):
            raise cause from None
        raise


def _split_address(address: str) -> tuple[str, int]:
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(f"--ray {address!r}: give auto or HOST:PORT of a Ray head "
                          "(e.g. 10.0.0.5:6379)")
    return host.strip("[]"), int(port)


def _answers_grpc(host: str, port: int, timeout: float = 5.0) -> bool:
    """Whether an HTTP/2 (gRPC) server listens there: it answers the client preface with
    its SETTINGS frame. Ray itself would retry a wrong address for minutes."""
    if os.environ.get("RAY_USE_TLS", "0") not in ("", "0"):
        socket.create_connection((host, port), timeout=timeout).close()
        return True
    with socket.create_connection((host, port), timeout=timeout) as s:
        s.settimeout(timeout)
        s.sendall(b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0]))
        head = b""
        try:
            while len(head) < 9:
                part = s.recv(9 - len(head))
                if not part:
                    break
                head += part
        except OSError:
            pass
    return len(head) == 9 and head[3] == 0x4     # frame type 4: SETTINGS


def _is_loopback(host: str) -> bool:
    return host in ("127.0.0.1", "localhost", "::1")


def connect_ray(address: str | None, num_cpus: int | None = None):
    """``(ray module, started here)``: connected to ``address`` (see :class:`RayRunner`).

    Raises
    ------
    ConfigError
        Ray is not installed, the address is malformed or does not answer, or Ray refuses
        the connection (one line).
    """
    if importlib.util.find_spec("ray") is None:
        raise ConfigError("--ray needs the ray package (pip install 'hecg-workbench[ray]')")
    host = None
    if address not in (None, "auto"):
        host, port = _split_address(address)
        try:
            speaks = _answers_grpc(host, port)
        except OSError as exc:
            raise ConfigError(f"the Ray head at {address} does not answer "
                              f"({exc.strerror or type(exc).__name__})") from None
        if not speaks:
            raise ConfigError(f"{address} answers, but not as a Ray head (no gRPC there)")
    if host is None or _is_loopback(host):
        os.environ.setdefault(_RAY_LOOPBACK_ENV, "0")
    import ray

    if ray.is_initialized():
        return ray, False
    quiet = {"log_to_driver": False, "logging_level": logging.WARNING}
    try:
        if host is not None:
            extra = {"_node_ip_address": LOOPBACK} if _is_loopback(host) else {}
            ray.init(address=address, **quiet, **extra)
            return ray, False
        found = _local_cluster() if address == "auto" else None
        if found is not None:
            # this machine's node: on 127.0.0.1 when started here, else on its own address
            host = _split_address(found)[0]
            ray.init(address=found, _node_ip_address=LOOPBACK if _is_loopback(host) else host,
                     **quiet)
            return ray, False
        ray.init(num_cpus=num_cpus, include_dashboard=False, _node_ip_address=LOOPBACK,
                 object_store_memory=200 * 2**20, **quiet)
        return ray, True
    except (ConnectionError, RuntimeError, ValueError, TimeoutError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise ConfigError(f"cannot connect to Ray at {address or 'a local head'}: "
                          f"{first}") from None


def _local_cluster() -> str | None:
    """The address of a Ray cluster running on this machine, if any."""
    try:
        from ray._private.services import get_ray_address_from_environment

        return get_ray_address_from_environment("auto", None)
    except (ConnectionError, ImportError, AttributeError):
        return None


def make_runner(workers: int = 1, ray: str | None = None) -> LocalPool | RayRunner:
    """The runner of ``--workers N`` or ``--ray ADDRESS``."""
    if ray is not None and workers != 1:
        raise ConfigError("--workers sizes the local pool; with --ray the cluster's CPUs "
                          "run the episodes (drop one of them)")
    return RayRunner(ray) if ray is not None else LocalPool(workers)


__all__ = ["Job", "job", "run_job", "run_chunk", "local_snapshot", "snapshot_of", "chunks",
           "Runner", "Describes", "describe", "LocalPool", "RayRunner", "connect_ray",
           "make_runner"]
