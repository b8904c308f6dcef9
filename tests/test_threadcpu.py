"""Per-thread CPU by kind (rant.net.threadcpu): the split the runtime benchmark prints."""

from __future__ import annotations

import sys
import threading
import time

import pytest
import zenoh

from rant.net import threadcpu

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


@pytest.mark.parametrize(("name", "tid", "kind"), [
    ("python", 100, "main"), ("rx-0", 100, "main"),  # the process's first thread is main
    ("rx-0", 101, "zenoh"), ("tx-12", 101, "zenoh"), ("net-3", 101, "zenoh"),
    ("acc-0", 101, "zenoh"), ("app-1", 101, "zenoh"),
    ("rx", 101, "other"), ("rx-a", 101, "other"), ("python", 101, "other"),
    ("worker-0", 101, "other"),
])
def test_kind_of_names(name: str, tid: int, kind: str) -> None:
    assert threadcpu.kind_of(name, tid, pid=100) == kind


def _spin(cpu_s: float, done: threading.Event, release: threading.Event) -> None:
    t0 = time.thread_time()
    while time.thread_time() - t0 < cpu_s:
        pass
    done.set()
    release.wait(30.0)  # stay alive: an ended thread's CPU leaves /proc with it


@linux_only
def test_a_busy_thread_counts_as_other_and_not_as_main() -> None:
    mark = threadcpu.threads()
    assert any(kind == "main" for kind, _ in mark.values())
    done, release = threading.Event(), threading.Event()
    worker = threading.Thread(target=_spin, args=(0.3, done, release))
    worker.start()
    try:
        assert done.wait(30.0)
        used = threadcpu.since(mark)
    finally:
        release.set()
        worker.join(30.0)
    assert set(used) == set(threadcpu.KINDS)
    assert 0.29 <= used["other"] < 1.0  # its 0.3 s of CPU (and nothing like the test run)
    assert used["main"] < used["other"]  # the main thread only waited


@linux_only
def test_a_zenoh_session_has_threads_of_kind_zenoh() -> None:
    """The names are Zenoh's: if a release renames its pools, this says so."""
    conf = zenoh.Config.from_json5('{"scouting": {"multicast": {"enabled": false}}}')
    session = zenoh.open(conf)
    try:
        kinds = {kind for kind, _ in threadcpu.threads().values()}
    finally:
        session.close()
    assert "zenoh" in kinds


@linux_only
def test_process_stats_carry_the_split(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """After the loop began, stats files give the CPU by thread kind beside the total."""
    import json

    from rant.net import lifecycle
    from rant.net.radio import Counters, write_stats

    lifecycle.begin_loop()
    t0 = time.thread_time()
    while time.thread_time() - t0 < 0.1:
        pass
    write_stats(tmp_path / "w.json", Counters().as_dict())
    res = json.loads((tmp_path / "w.json").read_text())["resources"]
    split = res["loop_cpu_by_thread_s"]
    assert set(split) == set(threadcpu.KINDS)
    assert split["main"] >= 0.05
    assert sum(split.values()) <= res["loop_cpu_s"] + 0.01  # the same clocks, by thread
