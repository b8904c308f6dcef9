"""Key expressions of a run: everything lives under ``rant/<run_id>/``.

One function per key so no process spells a key by hand. The tree:

- ``robot/<k>/sensors``, ``robot/<k>/cmd`` — body link (world <-> its agent, lossless)
- ``host/<h>/sensors``, ``host/<h>/cmd`` — the same, bundled for the robots hosted by one
  process whose lowest robot id is ``h`` (``rant.core.bundle``)
- ``radio/up/<k>``, ``radio/down/<k>`` — radio (agent <-> supervisor, lossy)
- ``clock/hello/<role>``, ``clock/ready/<role>/<k>``, ``clock/tick``,
  ``clock/done/supervisor``, ``clock/resync``, ``clock/stop`` — lockstep clock (an agent's
  ``cmd`` is its done)
- ``truth/all`` — true poses of the team each tick (evaluator and recorder only)
- ``env`` — weather state; ``progress`` — run progress for the launcher
- ``alive/<role>/<k>`` — liveliness tokens
- ``supervisor/maps`` — the shared maps every snapshot period (observers only)
- ``config`` — the world's queryable: the run's resolved config TOML and run id, so an
  agent started with ``--connect`` alone learns the run (``rant/*/config`` finds the runs)
- ``outputs/<k>`` — the world's queryable for robot ``k``'s outputs at the end of the run:
  the agent asks with its files as the payload, so the launching host's run folder holds
  them whatever host the agent ran on (rant.net.outputs)
"""

from __future__ import annotations

_UNKNOWN = object()  # robot_of has not seen the key yet
ROBOT_OF_CACHE = 4096  # keys whose robot id is kept: every key of a 1000-robot run


class Keys:
    """Key expressions for run ``run_id``."""

    def __init__(self, run_id: str) -> None:
        if not run_id or any(c in run_id for c in "/*$?#"):
            raise ValueError(f"run id {run_id!r} is not a valid key chunk")
        self.root = f"rant/{run_id}"
        self._robot_of: dict[str, int | None] = {}  # robot_of's answers (a few per robot)

    def sensors(self, robot: int | str) -> str:
        """World -> agent ``robot``: per-tick sensor packet."""
        return f"{self.root}/robot/{robot}/sensors"

    def cmd(self, robot: int | str) -> str:
        """Agent ``robot`` -> world: wheel command."""
        return f"{self.root}/robot/{robot}/cmd"

    def host_sensors(self, host: int | str) -> str:
        """World -> agent host ``host``: the SENSORS of all its robots in one bundle."""
        return f"{self.root}/host/{host}/sensors"

    def host_cmd(self, host: int | str) -> str:
        """Agent host ``host`` -> world and supervisor: its robots' WHEEL_CMDs in one bundle."""
        return f"{self.root}/host/{host}/cmd"

    def radio_up(self, robot: int | str) -> str:
        """Agent ``robot`` -> supervisor radio."""
        return f"{self.root}/radio/up/{robot}"

    def radio_down(self, robot: int | str) -> str:
        """Supervisor -> agent ``robot`` radio (broadcasts are sent per robot)."""
        return f"{self.root}/radio/down/{robot}"

    def hello(self, role: str) -> str:
        """Join handshake hello from ``role`` (world or supervisor)."""
        return f"{self.root}/clock/hello/{role}"

    def ready(self, role: str, ident: int | str = 0) -> str:
        """Join handshake answer."""
        return f"{self.root}/clock/ready/{role}/{ident}"

    def ready_all(self) -> str:
        """Every READY of the run (the world's subscription)."""
        return f"{self.root}/clock/ready/**"

    def tick(self) -> str:
        """World -> supervisor: tick start with the live set."""
        return f"{self.root}/clock/tick"

    def resync(self) -> str:
        """World -> a restarted supervisor: the tick in progress and its commands so far."""
        return f"{self.root}/clock/resync"

    def supervisor_done(self) -> str:
        """Supervisor -> world: tick done with per-robot radio counts."""
        return f"{self.root}/clock/done/supervisor"

    def stop(self) -> str:
        """World -> all: the run ends."""
        return f"{self.root}/clock/stop"

    def truth(self) -> str:
        """World -> evaluator and recorder: true poses of the team."""
        return f"{self.root}/truth/all"

    def env(self) -> str:
        """Supervisor -> all: environment (weather) state."""
        return f"{self.root}/env"

    def progress(self) -> str:
        """World -> launcher: progress reports."""
        return f"{self.root}/progress"

    def maps(self) -> str:
        """Supervisor -> observers: MAPS snapshots of the shared maps (live viewer)."""
        return f"{self.root}/supervisor/maps"

    def config(self) -> str:
        """World's queryable: the run's resolved config (agents fetch it to join)."""
        return f"{self.root}/config"

    def outputs(self, robot: int | str) -> str:
        """Agent ``robot`` -> world (a query carrying its files): its outputs at the end."""
        return f"{self.root}/outputs/{robot}"

    def alive(self, role: str, ident: int | str = 0) -> str:
        """Liveliness token of a process."""
        return f"{self.root}/alive/{role}/{ident}"

    def alive_any(self) -> str:
        """Every liveliness token of the run (a key expression to watch)."""
        return f"{self.root}/alive/**"

    def parse_alive(self, key: str) -> tuple[str, str] | None:
        """``(role, ident)`` of a token key made by :meth:`alive`, or None for any other key.

        ``ident`` stays text (``"3"``, ``"0"``): callers that want a robot id check
        ``ident.isdigit()`` first.
        """
        prefix = f"{self.root}/alive/"
        if not key.startswith(prefix):
            return None
        role, sep, ident = key[len(prefix):].partition("/")
        if not role or not sep or not ident or "/" in ident:
            return None
        return role, ident

    def robot_of(self, key: str) -> int | None:
        """The robot id ``key`` names, as this class spells it, for the anti-forgery check.

        A per-robot key of this run (``robot/<k>/...``, ``host/<h>/...``, ``radio/*/<k>``)
        whose id chunk is not one of ours (not ASCII decimal, a leading zero, seven digits
        or more) gives -1: it speaks for no robot, so a message claiming any robot on it is
        refused. Other keys give the id in their last chunk, or None.
        """
        known = self._robot_of.get(key, _UNKNOWN)
        if known is not _UNKNOWN:
            return known  # type: ignore[return-value]
        robot = self._parse_robot(key)
        if len(self._robot_of) < ROBOT_OF_CACHE:  # forged keys cannot grow it without bound
            self._robot_of[key] = robot
        return robot

    def _parse_robot(self, key: str) -> int | None:
        """:meth:`robot_of` worked out (it asks once per key)."""
        prefix = self.root + "/"
        if not key.startswith(prefix):
            return None
        parts = key[len(prefix):].split("/")
        per_robot = (len(parts) == 3 and (
            (parts[0] in ("robot", "host") and parts[2] in ("sensors", "cmd"))
            or (parts[0] == "radio" and parts[1] in ("up", "down"))))
        chunk = parts[-1]
        if per_robot:
            chunk = parts[1] if parts[0] in ("robot", "host") else parts[2]
        if _robot_chunk(chunk):
            return int(chunk)
        return -1 if per_robot else None


CONFIG_ANY = "rant/*/config"  # every run's config queryable (an agent looking for its run)


def run_of_config_key(key: str) -> str | None:
    """The run id of a key made by :meth:`Keys.config`, or None for any other key."""
    parts = key.split("/")
    if len(parts) == 3 and parts[0] == "rant" and parts[2] == "config" and parts[1]:
        return parts[1]
    return None


def _robot_chunk(chunk: str) -> bool:
    """True for a robot id as :class:`Keys` writes it: ASCII decimal, no leading zero."""
    return (chunk.isascii() and chunk.isdigit() and len(chunk) < 7
            and (chunk == "0" or not chunk.startswith("0")))
