"""Execute run specs in parallel, record every run (failed ones too), show progress.

Each run is one full multi-process mission in its own process group, so a crash, hang or
leaked thread in one run cannot take the experiment down: a wall-clock timeout kills that
run's process group and the run is recorded as failed with its error. Its worker is a
fresh interpreter (:class:`SubprocessExecutor`) or, the command line's default, a fork of
a warm server that has the mission's imports done (:class:`WarmExecutor`, same results).
Any callable ``(spec, run_dir) -> results`` can be injected instead (tests, or
:class:`InProcessExecutor` for debugging with a debugger).
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from rant.analysis.rundata import load_run, mode_fraction
from rant.experiments.definitions import Experiment, RunSpec
from rant.experiments.records import make_record, write_csv
from rant.experiments.worker import DEFAULT_RUN_FN, resolve

if TYPE_CHECKING:
    from rant.experiments.hypotheses import Analysis

Execute = Callable[[RunSpec, Path], dict[str, Any]]
KILL_GRACE_S = 20.0  # s (wall) a timed-out run gets to stop its processes before SIGKILL


class RunError(RuntimeError):
    """A run did not produce results; the message is what the record keeps."""


def run_overrides(spec: RunSpec, run_dir: Path, tag: str) -> list[str]:
    """The spec's overrides plus the per-run output folder and a unique run id."""
    rid = f"{spec.experiment}-{spec.name}-{tag}"[:64]
    return [*spec.overrides, f'run.out="{run_dir}"', f'run.run_id="{rid}"']


class SubprocessExecutor:
    """Run each spec as ``python -m rant.experiments.worker`` with a wall-clock timeout."""

    def __init__(self, run_fn: str = DEFAULT_RUN_FN, config: str | None = None,
                 timeout_s: float | None = None, tag: str | None = None,
                 preset: str | None = None) -> None:
        self.run_fn, self.config, self.timeout_s = run_fn, config, timeout_s
        self.preset = preset
        self.tag = tag or uuid.uuid4().hex[:6]
        self._procs: set[subprocess.Popen] = set()
        self._lock = threading.Lock()

    def __call__(self, spec: RunSpec, run_dir: Path) -> dict[str, Any]:
        """Run ``spec`` into ``run_dir``; its results dict, or :class:`RunError`."""
        run_dir.mkdir(parents=True, exist_ok=True)
        job, result = run_dir / "job.json", run_dir / "job_result.json"
        result.unlink(missing_ok=True)
        job_doc = {"run_fn": self.run_fn, "config": self.config, "preset": self.preset,
                   "parent_pid": os.getpid(),
                   "overrides": run_overrides(spec, run_dir, self.tag), "result": str(result)}
        log_path = run_dir / "worker.log"
        rc = self._run(job, job_doc, log_path)
        if rc != 0 or not result.exists():
            raise RunError(f"exit code {rc}: {_last_error(log_path)}")
        return json.loads(result.read_text(encoding="utf-8"))

    def _run(self, job: Path, job_doc: dict[str, Any], log_path: Path) -> int:
        """Write ``job``, run its worker to the end or the timeout; its exit code."""
        job.write_text(json.dumps(job_doc), encoding="utf-8")
        with log_path.open("wb") as log:
            proc = subprocess.Popen([sys.executable, "-m", "rant.experiments.worker", str(job)],
                                    stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    start_new_session=True)
            with self._lock:
                self._procs.add(proc)
            try:
                return proc.wait(timeout=self.timeout_s)
            except subprocess.TimeoutExpired:
                self._kill(proc)
                raise RunError(f"timeout after {self.timeout_s:.0f} s wall") from None
            finally:
                with self._lock:
                    self._procs.discard(proc)

    @staticmethod
    def _kill(proc: subprocess.Popen) -> None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)  # the worker stops its mission's children
            proc.wait(timeout=KILL_GRACE_S)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        except ProcessLookupError:
            pass

    def cancel(self) -> None:
        """Stop every run still going (their process groups only)."""
        with self._lock:
            procs = list(self._procs)
        for p in procs:
            self._kill(p)


class WarmExecutor(SubprocessExecutor):
    """:class:`SubprocessExecutor` whose workers are forked by warm servers
    (:mod:`rant.experiments.warm`, one per job slot, started on first use): the same
    isolation, timeout and records, without two interpreter start-ups a run. A server that
    dies fails its run only; the next run starts a new one."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._idle: list[Any] = []  # warm.Server, none running a worker
        self._busy: set[Any] = set()

    def _run(self, job: Path, job_doc: dict[str, Any], log_path: Path) -> int:
        from rant.experiments.warm import Server, WarmError

        with self._lock:
            server = self._idle.pop() if self._idle else None
        if server is None or not server.alive():
            try:
                server = Server()
            except WarmError as exc:  # e.g. an import that fails: the run says which
                raise RunError(str(exc)) from None
        with self._lock:
            self._busy.add(server)
        keep = False
        try:  # the forked worker's parent is the server: it watches that pid
            job.write_text(json.dumps({**job_doc, "parent_pid": server.proc.pid}),
                           encoding="utf-8")
            server.start(job, log_path)
            try:
                code = server.wait(self.timeout_s)
            except TimeoutError:
                server.kill()
                keep = True
                raise RunError(f"timeout after {self.timeout_s:.0f} s wall") from None
            keep = True
            return code
        except WarmError as exc:
            raise RunError(str(exc)) from None
        finally:
            with self._lock:
                self._busy.discard(server)
                if keep and server.alive():
                    self._idle.append(server)
                else:
                    server.close()

    def cancel(self) -> None:
        """Stop every run still going (their workers' process groups only)."""
        with self._lock:
            busy = list(self._busy)
        for server in busy:
            server.signal_worker(signal.SIGTERM)

    def close(self) -> None:
        """End every warm server."""
        with self._lock:
            servers, self._idle = self._idle + list(self._busy), []
        for server in servers:
            server.close()


def _last_error(log: Path) -> str:
    lines = [ln.strip() for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
    return lines[-1][:300] if lines else "no output"


class InProcessExecutor:
    """Call the run function in this process (serial debugging path; no isolation)."""

    def __init__(self, run_fn: str = DEFAULT_RUN_FN, config: str | None = None,
                 preset: str | None = None) -> None:
        self.run_fn, self.config, self.tag = run_fn, config, uuid.uuid4().hex[:6]
        self.preset = preset

    def __call__(self, spec: RunSpec, run_dir: Path) -> dict[str, Any]:
        """Run ``spec`` into ``run_dir`` in this process."""
        from rant.core.config import load_config

        cfg = load_config(self.config, run_overrides(spec, run_dir, self.tag),
                          preset=self.preset)
        return dict(resolve(self.run_fn)(cfg, quiet=True))


def _fmt(seconds: float) -> str:
    s = round(seconds)
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class Progress:
    """One line per finished run: done/total, failures, elapsed, ETA.

    In a pipe (and for tests, on any stream that is not a terminal) the lines are printed
    as they come; on a terminal a tqdm bar of runs stays at the bottom and the lines
    scroll above it.
    """

    def __init__(self, total: int, stream: TextIO | None, clock: Callable[[], float]) -> None:
        self.total, self.stream, self.clock = total, stream, clock
        self.start, self.done, self.failed = clock(), 0, 0
        self.bar: Any = None
        if stream is not None and stream.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="run", desc="runs", file=stream,
                            dynamic_ncols=True)

    def update(self, spec: RunSpec, record: dict[str, Any]) -> str:
        """Count ``record`` and print (and return) the progress line."""
        self.done += 1
        self.failed += record["status"] != "ok"
        elapsed = self.clock() - self.start
        eta = elapsed / self.done * (self.total - self.done)
        what = "ok" if record["status"] == "ok" else f"FAILED ({record['error'][:80]})"
        line = (f"[{self.done}/{self.total}] {spec.experiment} {spec.name}: {what} in "
                f"{record['wall_s']:.1f} s | {self.failed} failed | elapsed {_fmt(elapsed)} "
                f"| ETA {_fmt(eta)}")
        if self.bar is not None:
            self.bar.write(line, file=self.stream)
            self.bar.set_postfix_str(f"{self.failed} failed", refresh=False)
            self.bar.update(1)
        elif self.stream is not None:
            print(line, file=self.stream, flush=True)
        return line

    def close(self) -> None:
        """Finish the bar, if any."""
        if self.bar is not None:
            self.bar.close()


def derived_metrics(run_dir: Path) -> dict[str, float]:
    """Metrics computed here from the run folder's files (NaN when a file is missing)."""
    try:
        run = load_run(run_dir, arrays=("telemetry",))  # all the metric reads
    except (OSError, ValueError, KeyError):
        return {}
    return {"blob_mode_fraction": mode_fraction(run, "BLOB")}


def execute_one(spec: RunSpec, run_dir: Path, execute: Execute,
                clock: Callable[[], float] = time.monotonic) -> dict[str, Any]:
    """Run one spec and turn whatever happens into a record (never raises for a bad run)."""
    t0 = clock()
    try:
        results = execute(spec, run_dir)
    except Exception as exc:  # a failed run is data, the experiment goes on
        msg = str(exc) if isinstance(exc, RunError) else f"{type(exc).__name__}: {exc}"
        return make_record(spec, "failed", run_dir, clock() - t0, error=msg)
    derived = derived_metrics(run_dir) if (run_dir / "results.json").exists() else {}
    return make_record(spec, "ok", run_dir, clock() - t0, results, derived=derived)


def run_specs(specs: Sequence[RunSpec], out_dir: Path, execute: Execute, jobs: int = 1,
              progress: TextIO | None = sys.stderr,
              clock: Callable[[], float] = time.monotonic) -> list[dict[str, Any]]:
    """Run every spec (``jobs`` at a time) into ``out_dir/runs/<name>``; records in spec order.

    ``runs.csv`` is rewritten after each finished run, so an interrupted experiment keeps
    what it has. On Ctrl-C the runs still going are stopped and the partial records returned.
    """
    if jobs < 1:
        raise ValueError("jobs must be at least 1")
    out_dir = out_dir.resolve()  # run.out must be absolute: workers may run elsewhere
    out_dir.mkdir(parents=True, exist_ok=True)
    prog = Progress(len(specs), progress, clock)
    records: dict[int, dict[str, Any]] = {}
    pool = ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="rant-run")
    futures: dict[Future, int] = {
        pool.submit(execute_one, s, out_dir / "runs" / s.name, execute, clock): i
        for i, s in enumerate(specs)}
    pending = set(futures)
    try:
        while pending:
            finished, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
            for fut in finished:
                i = futures[fut]
                records[i] = fut.result()
                prog.update(specs[i], records[i])
                write_csv([records[k] for k in sorted(records)], out_dir / "runs.csv")
    except KeyboardInterrupt:
        for fut in pending:
            fut.cancel()
        cancel = getattr(execute, "cancel", None)
        if cancel is not None:
            cancel()
        print("interrupted: stopping runs in progress", file=sys.stderr)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        prog.close()
    return [records[k] for k in sorted(records)]


def kept_records(out_dir: Path, specs: Sequence[RunSpec]) -> dict[str, dict[str, Any]]:
    """Records of ``out_dir/runs.csv`` that finished ok, by run name (for ``--retry-failed``)."""
    from rant.experiments.records import read_csv

    path = out_dir / "runs.csv"
    if not path.exists():
        return {}
    names = {str(Path(s.name)) for s in specs}
    return {Path(str(r["run_dir"])).name: r for r in read_csv(path)
            if r.get("status") == "ok" and Path(str(r["run_dir"])).name in names}


def run_experiment(name: str | Experiment, seeds: Sequence[int], out_dir: Path, jobs: int = 1,
                   overrides: Sequence[str] = (), robots: Sequence[int] | None = None,
                   execute: Execute | None = None, progress: TextIO | None = sys.stderr,
                   plots: bool = True, retry_failed: bool = False,
                   analysis: Analysis | None = None, at: Sequence[float] = (),
                   preset: str | None = None, cloud_at: float | None = None
                   ) -> tuple[list[dict[str, Any]], Path]:
    """Grid, run, then write runs.csv, report.md and figures under ``out_dir``.

    ``name`` is a named study or an :class:`Experiment` (a sweep). Returns the records and
    the report's path. ``execute`` defaults to a :class:`SubprocessExecutor` calling
    ``rant.analysis.mission.run_mission``. ``retry_failed`` keeps the runs
    ``out_dir/runs.csv`` already has as ok and runs only the others. ``analysis``, ``at``
    and ``cloud_at`` (the particle clouds' mission time, s) go to
    :func:`rant.experiments.report.write_report` (and into experiment.json);
    ``preset`` is recorded in experiment.json and given to the default executor.
    """
    from rant.experiments.definitions import experiment, grid
    from rant.experiments.report import write_report

    exp = name if isinstance(name, Experiment) else experiment(name, robots)
    specs = grid(exp, seeds, overrides)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "experiment.json").write_text(json.dumps(
        {"experiment": exp.name, "seeds": list(seeds), "overrides": list(overrides),
         "preset": preset,
         "robots": list(robots) if robots else None, "jobs": jobs,
         "grid": {k: list(v) for k, v in exp.grid} or None,
         "description": exp.description if exp.grid else None,
         "fixed": list(exp.base) if exp.grid else None,
         "cloud_at": cloud_at,
         "at": list(at), "analysis": dataclasses.asdict(analysis) if analysis else None,
         "runs": [s.name for s in specs]}, indent=1), encoding="utf-8")
    kept = kept_records(out_dir, specs) if retry_failed else {}
    todo = [s for s in specs if s.name not in kept]
    execute = execute or SubprocessExecutor(preset=preset)
    fresh = {r["run_dir"]: r for r in run_specs(todo, out_dir, execute, jobs, progress)}
    by_name = {**kept, **{Path(str(k)).name: v for k, v in fresh.items()}}
    records = [by_name[s.name] for s in specs if s.name in by_name]
    write_csv(records, out_dir / "runs.csv")
    return records, write_report(exp, records, out_dir, seeds, plots, analysis, at, cloud_at)
