"""Who listens where in a run: the world and the supervisor listen, agents only connect.

Agents never listen, so they never mesh with each other: with N agents there are about 2N
links, not N^2/2, and an agent can only be reached through the two processes that hold
the access rules.
"""

from __future__ import annotations

from dataclasses import dataclass

from rant.net.transport import free_tcp_endpoint


@dataclass
class Topology:
    """Who listens where: the world and the supervisor listen; agents only connect.

    ``world`` and ``supervisor`` are listen endpoints; ``*_local`` are the endpoints a
    process on the same host connects to (the same, unless listening on every interface).
    """

    world: str
    supervisor: str

    @classmethod
    def loopback(cls) -> Topology:
        """Two fresh loopback endpoints."""
        return cls(free_tcp_endpoint(), free_tcp_endpoint())

    @classmethod
    def from_listen(cls, endpoint: str) -> Topology:
        """World on ``endpoint`` (``proto/host:port``), supervisor on the same host, port+1."""
        proto, sep, rest = endpoint.partition("/")
        host, colon, port = rest.rpartition(":")
        if not sep or not colon or not port.isdigit() or not host:
            raise ValueError(f"endpoint {endpoint!r} is not of the form proto/host:port, "
                             "e.g. tcp/127.0.0.1:7447")
        return cls(endpoint, f"{proto}/{host}:{int(port) + 1}")

    @staticmethod
    def _local(endpoint: str) -> str:
        for anyhost in ("0.0.0.0", "[::]"):
            if f"/{anyhost}:" in endpoint:
                return endpoint.replace(anyhost, "127.0.0.1")
        return endpoint

    @property
    def world_local(self) -> str:
        """Where same-host processes reach the world."""
        return self._local(self.world)

    @property
    def supervisor_local(self) -> str:
        """Where same-host processes reach the supervisor."""
        return self._local(self.supervisor)

    def world_args(self) -> tuple[list[str], list[str]]:
        """(listen, connect) of the world."""
        return [self.world], []

    def supervisor_args(self) -> tuple[list[str], list[str]]:
        """(listen, connect) of the supervisor."""
        return [self.supervisor], [self.world_local]

    def agent_args(self) -> tuple[list[str], list[str]]:
        """(listen, connect) of an agent: no listener, so agents never mesh with each other."""
        return [], [self.world_local, self.supervisor_local]


def bind_error(endpoint: str) -> OSError | None:
    """Why a listener on ``endpoint`` (``proto/host:port``) could not be opened now, or None.

    Binds a socket as Zenoh's listener would (``SO_REUSEADDR``, so a port in TIME_WAIT is
    free, one that another socket listens on is not) and closes it at once. ``tcp`` and
    ``tls`` bind a TCP port, ``udp`` a UDP one; other protocols (unix sockets, QUIC...)
    are not checked (None).
    """
    import socket

    proto, _, rest = endpoint.partition("/")
    host, _, port = rest.rpartition(":")
    kind = {"tcp": socket.SOCK_STREAM, "tls": socket.SOCK_STREAM, "udp": socket.SOCK_DGRAM}
    if proto not in kind or not port.isdigit():
        return None
    host = host.strip("[]")
    try:
        infos = socket.getaddrinfo(host, int(port), type=kind[proto])
    except OSError as exc:
        return exc
    family, socktype, protocol, _, address = infos[0]
    with socket.socket(family, socktype, protocol) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
            if socktype == socket.SOCK_STREAM:
                probe.listen(1)
        except OSError as exc:
            return exc
    return None
