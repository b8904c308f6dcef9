"""Runs of an experiment as tasks on a Dask distributed cluster (``--scheduler``).

:class:`DaskExecutor` is an executor like :class:`~rant.experiments.runner.SubprocessExecutor`
(a callable ``(spec, run_dir) -> results``), so records, failures, ``--retry-failed`` and
reports are the local runner's. Each run is one task, :func:`run_task`, which on its
worker's host runs the same ``SubprocessExecutor`` into a scratch folder there (the mission's
processes in their own process groups, the wall-clock timeout, SIGTERM then SIGKILL) and
returns the results, the error if any, and the run folder packed as a gzipped tar. The
client unpacks it into ``OUT/runs/<name>``: workers need no shared file system, and the
experiment folder is complete on the machine that asked.

Failures are data, as locally: a run that fails comes back as its error, not as a raised
task, so Dask never retries a bad run. A worker that is lost (killed, its host down) is
Dask's business: the scheduler gives its task to another worker (up to
``distributed.scheduler.allowed-failures`` times, then the run is recorded failed with
``KilledWorker``); the mission's processes on the lost host stop themselves when their
parent goes (:mod:`rant.experiments.worker`). Ctrl-C on the client sets a Dask ``Event``
that every task polls, so the runs in progress stop on their hosts too.

One mission per worker thread: start workers with ``--nthreads 1``, or give them a
``mission`` resource (``dask worker ... --resources mission=1``); when every worker has
one, tasks ask for it. DESIGN.md section 8: daemonic workers may start processes with
``subprocess``; a killed task leaves its children unless they have their own group.
"""

from __future__ import annotations

import io
import shutil
import socket
import sys
import tarfile
import tempfile
import threading
import uuid
from pathlib import Path
from typing import Any

from rant.experiments.definitions import RunSpec
from rant.experiments.runner import RunError, SubprocessExecutor
from rant.experiments.worker import DEFAULT_RUN_FN

CONNECT_TIMEOUT_S = 30.0  # s (wall): reaching the scheduler and seeing a first worker
CANCEL_POLL_S = 2.0  # s (wall): how often a task looks whether the client cancelled
RESOURCE = "mission"  # worker resource that, when every worker has it, paces the runs


class ClusterError(RuntimeError):
    """The cluster cannot be used (no distributed, no scheduler, no worker)."""


def _pack(folder: Path) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz", compresslevel=1) as tar:
        if folder.exists():
            for p in sorted(folder.iterdir()):
                tar.add(p, arcname=p.name)
    return buf.getvalue()


def _unpack(archive: bytes, folder: Path) -> None:
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    with tarfile.open(fileobj=io.BytesIO(archive), mode="r:gz") as tar:
        tar.extractall(folder, filter="data")


def _watch_cancel(event: Any, executor: SubprocessExecutor, done: threading.Event) -> None:
    """Stop the run when the client sets ``event`` (Ctrl-C there)."""
    while not done.wait(CANCEL_POLL_S):
        try:
            if event.is_set():
                executor.cancel()
                return
        except Exception:  # scheduler gone: the run's own timeout still bounds it
            return


def run_task(job: dict[str, Any]) -> dict[str, Any]:
    """On a worker: run ``job["spec"]`` in a scratch folder; results, error, folder (tar.gz)."""
    spec: RunSpec = job["spec"]
    scratch = Path(tempfile.mkdtemp(prefix=f"rant-{spec.name}-"))
    try:
        config = None
        if job.get("config_text") is not None:
            config = scratch / "base.toml"
            config.write_text(job["config_text"], encoding="utf-8")
        run_dir = scratch / spec.name
        executor = SubprocessExecutor(job["run_fn"], config=None if config is None else
                                      str(config), timeout_s=job["timeout_s"], tag=job["tag"],
                                      preset=job.get("preset"))
        done = threading.Event()
        cancel = None
        try:
            from distributed import Event

            cancel = Event(job["cancel_event"])  # made here: it needs this task's client
        except Exception:  # not on a worker (tests call run_task directly)
            pass
        if cancel is not None:
            threading.Thread(target=_watch_cancel, args=(cancel, executor, done),
                             daemon=True).start()
        results, error = None, None
        try:
            results = executor(spec, run_dir)
        except RunError as exc:
            error = str(exc)
        except Exception as exc:  # a failed run is data, as with the local runner
            error = f"{type(exc).__name__}: {exc}"
        finally:
            done.set()
        return {"results": results, "error": error, "archive": _pack(run_dir),
                "host": socket.gethostname()}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _provenance() -> tuple[str, str | None]:
    from rant.provenance import git_commit, version

    return version(), git_commit()


class DaskExecutor:
    """Run each spec as a :func:`run_task` on the Dask cluster at ``scheduler``."""

    def __init__(self, scheduler: str | None = None, run_fn: str = DEFAULT_RUN_FN,
                 config: str | None = None, preset: str | None = None,
                 timeout_s: float | None = None, tag: str | None = None,
                 client: Any = None) -> None:
        try:
            from distributed import Client
        except ImportError as exc:
            raise ClusterError("needs dask distributed: pip install 'dask[distributed]'"
                               ) from exc
        self.run_fn, self.preset, self.timeout_s = run_fn, preset, timeout_s
        self.config_text = None if config is None else Path(config).read_text(encoding="utf-8")
        self.tag = tag or uuid.uuid4().hex[:6]
        self.cancel_event = f"rant-cancel-{self.tag}"
        self._own = client is None
        try:
            self.client = client or Client(scheduler, timeout=CONNECT_TIMEOUT_S,
                                           set_as_default=False)
            self.client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise ClusterError(f"no scheduler or no worker within {CONNECT_TIMEOUT_S:.0f} s "
                               f"({type(exc).__name__}: {exc})") from exc
        workers = self.client.scheduler_info()["workers"].values()
        self.resources = ({RESOURCE: 1} if all(RESOURCE in w.get("resources", {})
                                               for w in workers) else None)
        self._futures: set[Any] = set()
        self._lock = threading.Lock()
        self._check_versions()

    def slots(self) -> int:
        """Runs the cluster holds at once: its ``mission`` resources, else its threads."""
        workers = self.client.scheduler_info()["workers"].values()
        if self.resources:
            return int(sum(w["resources"][RESOURCE] for w in workers))
        return int(sum(w.get("nthreads", 1) for w in workers))

    def _check_versions(self) -> None:
        """Warn when a worker runs another rant than this client (results may differ)."""
        here = _provenance()
        for addr, there in self.client.run(_provenance).items():
            if tuple(there) != here:
                print(f"rant: warning: worker {addr} runs rant {there[0]} (commit {there[1]}),"
                      f" this client {here[0]} (commit {here[1]})", file=sys.stderr)

    def __call__(self, spec: RunSpec, run_dir: Path) -> dict[str, Any]:
        """Run ``spec`` on the cluster and unpack its folder into ``run_dir``; its results."""
        job = {"spec": spec, "run_fn": self.run_fn, "config_text": self.config_text,
               "preset": self.preset, "timeout_s": self.timeout_s, "tag": self.tag,
               "cancel_event": self.cancel_event}
        fut = self.client.submit(run_task, job, key=f"rant-{spec.name}-{self.tag}",
                                 pure=False, resources=self.resources)
        with self._lock:
            self._futures.add(fut)
        try:
            out = fut.result()
        except Exception as exc:  # KilledWorker after repeated losses, cancelled, ...
            raise RunError(f"dask: {type(exc).__name__}: {exc}") from exc
        finally:
            with self._lock:
                self._futures.discard(fut)
        _unpack(out["archive"], run_dir)
        if out["error"] is not None:
            raise RunError(f"{out['error']} (on {out['host']})")
        return dict(out["results"])

    def cancel(self) -> None:
        """Stop every run in progress (on its host) and drop the ones not started."""
        from distributed import Event

        Event(self.cancel_event, client=self.client).set()
        with self._lock:
            futures = list(self._futures)
        self.client.cancel(futures)

    def close(self) -> None:
        """Close the client if this executor opened it."""
        if self._own:
            self.client.close()
