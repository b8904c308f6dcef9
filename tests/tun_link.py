"""A lossy, delayed point-to-point link between two network namespaces, in user space.

What ``tc qdisc ... netem loss P delay D`` does on a veth pair, for kernels without
qdiscs: two TUN devices, ``--host-dev`` in this process's namespace and ``--peer-dev`` in
namespace ``--ns``, and every IP packet between them copied by this process, dropped
with probability ``--loss`` (seeded, per packet and direction) and otherwise released
``--delay-ms`` later, in order. TCP above it sees real packet loss and latency and
retransmits. The devices exist while this process runs; configure their addresses after
it prints ``ready``. On SIGTERM it prints its counts as one JSON line and exits.

    python tests/tun_link.py --ns NS --host-dev H --peer-dev P --loss 0.01 --delay-ms 3
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import fcntl
import heapq
import json
import os
import random
import selectors
import signal
import struct
import sys
import time

TUNSETIFF = 0x400454CA  # ioctl: attach this fd to a TUN device of the given name
IFF_TUN = 0x0001  # layer-3 device: reads and writes are bare IP packets
IFF_NO_PI = 0x1000  # no packet-information header in front of each packet
CLONE_NEWNET = 0x40000000
MAX_PACKET = 65536  # bytes: larger than any MTU in use


def open_tun(name: str) -> int:
    """A TUN device called ``name`` in the current network namespace (non-blocking fd)."""
    fd = os.open("/dev/net/tun", os.O_RDWR | os.O_NONBLOCK)
    fcntl.ioctl(fd, TUNSETIFF, struct.pack("16sH", name.encode(), IFF_TUN | IFF_NO_PI))
    return fd


def enter_netns(fd: int) -> None:
    """Move this thread into the network namespace open as ``fd`` (``os.setns`` is 3.12+)."""
    if ctypes.CDLL(None, use_errno=True).setns(fd, CLONE_NEWNET) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"setns: {os.strerror(err)}")


def main() -> int:
    """Create both devices, say ready, then copy packets until SIGTERM."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ns", required=True, help="namespace of the peer end (ip netns name)")
    ap.add_argument("--host-dev", required=True)
    ap.add_argument("--peer-dev", required=True)
    ap.add_argument("--loss", type=float, default=0.0, help="drop probability per packet")
    ap.add_argument("--delay-ms", type=float, default=0.0, help="one-way delay (ms)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if not 0.0 <= args.loss < 1.0 or args.delay_ms < 0.0:
        ap.error("--loss must be in [0, 1) and --delay-ms >= 0")
    # Opened before leaving: /proc/<pid>/ns/net follows this thread once it has moved.
    home = os.open(f"/proc/{os.getpid()}/ns/net", os.O_RDONLY)
    away = os.open(f"/run/netns/{args.ns}", os.O_RDONLY)
    host = open_tun(args.host_dev)
    enter_netns(away)
    peer = open_tun(args.peer_dev)
    enter_netns(home)  # back home: the fds stay bound to their namespaces
    os.close(home)
    os.close(away)

    rng = random.Random(args.seed)
    delay = args.delay_ms / 1e3
    other = {host: peer, peer: host}
    counts = {"host_to_peer": [0, 0], "peer_to_host": [0, 0]}  # [forwarded, dropped]
    way = {host: "host_to_peer", peer: "peer_to_host"}
    queue: list[tuple[float, int, int, bytes]] = []  # (release time, order, fd, packet)
    order = 0
    stop = False

    def on_term(signum: int, frame: object) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, on_term)
    sel = selectors.DefaultSelector()
    sel.register(host, selectors.EVENT_READ)
    sel.register(peer, selectors.EVENT_READ)
    print("ready", flush=True)
    while not stop:
        now = time.monotonic()
        while queue and queue[0][0] <= now:
            _, _, fd, packet = heapq.heappop(queue)
            with contextlib.suppress(OSError):  # device down a moment: lost, as on a wire
                os.write(fd, packet)
        timeout = max(0.0, queue[0][0] - now) if queue else 0.5
        for key, _ in sel.select(timeout):
            src = key.fd
            while True:
                try:
                    packet = os.read(src, MAX_PACKET)
                except BlockingIOError:
                    break
                c = counts[way[src]]
                if rng.random() < args.loss:
                    c[1] += 1
                    continue
                c[0] += 1
                order += 1
                heapq.heappush(queue, (time.monotonic() + delay, order, other[src], packet))
    print(json.dumps({k: {"forwarded": v[0], "dropped": v[1]} for k, v in counts.items()}),
          flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
