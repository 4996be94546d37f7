"""A shared world for the simulated drones of one fleet: where each one is, how close any two came.

Each simulated Crazyflie flies its own physics (its own pybullet or numpy world, its own 1 kHz
clock on its own thread), so drones never touch: there is no physics between them here (no
collision, no downwash; both need numbers this project has no source for).  What a lab wants
of a simulated fleet first is to know whether its drones *would* have met, and this module says
so: every drone that joins a :class:`World` reports its true position at each physics step
(:meth:`Member.update`), and the world keeps the closest distance between the centres of any
two drones seen so far, with when (the reporting drone's onboard ms and the seconds since the
world was made) and which pair.

Cost: a drone's update compares its position with the latest position of each other active
member, plain floats and squared distances, a few microseconds for 8 drones beside the
firmware's ~0.25 ms tick (``bench/firmware_tick.py``).  The drones are not lock-stepped: the
others' positions are their latest, up to a few ms old on a host that keeps real time (a few
millimetres at 1 m/s).  The lock is taken only for a new closest approach (rare after the first
steps) and for joining and leaving.

One world can span processes (``cfrl sim serve --drones N --processes K``): the positions then
live in shared memory (:class:`SharedPositions`, one slot of x, y, z, powered per drone), each
process's world holds its own drones as :class:`SlotMember` (publishing to its slot) and the
others' as :class:`RemoteMember` (read from theirs), and each process keeps the closest approach
its own drones found; the least over the processes is the fleet's.

Worlds are found by name in this process (:func:`world`), so drones made independently, such as
the ``sim://?world=lab`` links of a fleet file, each opened by its own cflib driver, meet in the
same one.  Lateness is per member: a member may carry a callable that returns its drone's
real-time lateness (``late_ms``, ``skipped_ms``, …), read only when :meth:`World.report` is asked.
SI units: m, s.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any


@dataclass
class Closest:
    """The closest approach between two drones' centres seen so far."""

    distance_m: float = math.inf
    pair: tuple[str, str] = ("", "")
    onboard_ms: int = 0
    """The onboard clock (ms since its power-on) of the drone whose step found it."""
    world_s: float = 0.0
    """Wall-clock seconds since the world was made."""
    positions: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def as_dict(self) -> dict[str, Any]:
        seen = math.isfinite(self.distance_m)
        return {"distance_m": round(self.distance_m, 6) if seen else None,
                "pair": list(self.pair) if seen else None,
                "onboard_ms": self.onboard_ms if seen else None,
                "world_s": round(self.world_s, 3) if seen else None,
                "positions_m": [list(p) for p in self.positions] if seen else None}


@dataclass
class Member:
    """One drone of a world: its name, latest true position (m, world frame) and lateness."""

    world: World
    name: str
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    active: bool = False
    """Powered on (a powered-off drone's body is gone: it is compared with nothing)."""
    lateness: Callable[[], Any] | None = None
    """Returns the drone's real-time lateness (an object with ``as_dict()`` or a dict)."""
    steps: int = 0

    def place(self, pos: tuple[float, float, float] | list[float], onboard_ms: int = 0) -> None:
        """The drone powers on at ``pos`` (m): it is active from now, and compared at once."""
        self.active = True
        self.update(onboard_ms, pos)

    def leave(self) -> None:
        """The drone powered off: its last position is no longer compared."""
        self.active = False

    def update(self, onboard_ms: int, pos: tuple[float, float, float] | list[float]) -> None:
        """The drone's true position ``pos`` (m) at its onboard ``onboard_ms``: compared with
        every other active member's latest (called every physics step: keep it cheap)."""
        x, y, z = pos[0], pos[1], pos[2]
        self.pos = (x, y, z)
        self.steps += 1
        w = self.world
        best = w.closest.distance_m
        best_sq = best * best if best != math.inf else math.inf
        for other in w.members_now:
            if other is self or not other.active:
                continue
            ox, oy, oz = other.pos
            d = (x - ox) * (x - ox) + (y - oy) * (y - oy) + (z - oz) * (z - oz)
            if d < best_sq:
                w._closer(self, other, math.sqrt(d), onboard_ms)
                best = w.closest.distance_m
                best_sq = best * best


class SharedPositions:
    """``n`` slots of (x, y, z m, powered 0/1) doubles in shared memory, made (``name`` None)
    or attached by name in another process; ``close()`` detaches, ``unlink()`` frees."""

    def __init__(self, n: int, name: str | None = None) -> None:
        from multiprocessing import shared_memory

        self.n = n
        self.shm = shared_memory.SharedMemory(name=name, create=name is None, size=n * 4 * 8)
        self.view = self.shm.buf.cast("d")
        if name is None:
            for i in range(n * 4):
                self.view[i] = 0.0

    @property
    def name(self) -> str:
        return self.shm.name

    def close(self) -> None:
        self.view.release()
        self.shm.close()

    def unlink(self) -> None:
        self.shm.unlink()


class SlotMember(Member):
    """A drone of this process whose position is also published to its shared slot."""

    def __init__(self, world: World, name: str, slots: SharedPositions, index: int) -> None:
        super().__init__(world, name)
        self.slots, self.index = slots, index

    def place(self, pos: tuple[float, float, float] | list[float], onboard_ms: int = 0) -> None:
        self.slots.view[4 * self.index + 3] = 1.0
        super().place(pos, onboard_ms)

    def leave(self) -> None:
        self.slots.view[4 * self.index + 3] = 0.0
        super().leave()

    def update(self, onboard_ms: int, pos: tuple[float, float, float] | list[float]) -> None:
        v, k = self.slots.view, 4 * self.index
        v[k], v[k + 1], v[k + 2] = pos[0], pos[1], pos[2]
        super().update(onboard_ms, pos)


class RemoteMember:
    """A drone of another process, as its shared slot says (compared, never updated here)."""

    lateness = None
    steps = 0

    def __init__(self, name: str, slots: SharedPositions, index: int) -> None:
        self.name, self.slots, self.index = name, slots, index

    @property
    def pos(self) -> tuple[float, float, float]:
        v, k = self.slots.view, 4 * self.index
        return (v[k], v[k + 1], v[k + 2])

    @property
    def active(self) -> bool:
        return self.slots.view[4 * self.index + 3] != 0.0


class World:
    """Drones that share one space (see the module)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.t0 = time.monotonic()
        self.closest = Closest()
        self.members: dict[str, Member] = {}
        self.members_now: tuple[Member | RemoteMember, ...] = ()
        """The members as a tuple, replaced (not changed) on a join: a step iterates it
        without a lock."""
        self._lock = threading.Lock()

    def join(self, name: str, lateness: Callable[[], Any] | None = None) -> Member:
        """The member called ``name`` (made on first use; a drone that powers on again under
        the same name, a new ``sim://`` link to the same URI, takes its place again).  A name
        already held by an active drone gets a ``#2``, ``#3``… suffix."""
        with self._lock:
            base, k = name, 1
            while name in self.members and self.members[name].active:
                k += 1
                name = f"{base}#{k}"
            m = self.members.get(name)
            if m is None:
                m = Member(self, name)
                self.members[name] = m
                self.members_now = tuple(self.members.values())
            if lateness is not None:
                m.lateness = lateness
            return m

    def add_slots(self, names: list[str], slots: SharedPositions, local: set[int]) -> None:
        """Span processes: drone ``i`` called ``names[i]`` is a :class:`SlotMember` of this
        world when ``i`` is in ``local`` (joined under its name later), else a
        :class:`RemoteMember` read from ``slots``."""
        with self._lock:
            for i, name in enumerate(names):
                self.members[name] = SlotMember(self, name, slots, i) if i in local else \
                    RemoteMember(name, slots, i)  # type: ignore[assignment]
            self.members_now = tuple(self.members.values())

    def _closer(self, a: Member, b: Member | RemoteMember, distance: float, onboard_ms: int) -> None:
        with self._lock:
            if distance < self.closest.distance_m:  # checked again under the lock
                self.closest = Closest(distance, (a.name, b.name), onboard_ms,
                                       time.monotonic() - self.t0, (a.pos, b.pos))

    def report(self) -> dict[str, Any]:
        """The closest approach so far and each member's position, steps and lateness."""
        rows = []
        for m in self.members_now:
            if isinstance(m, RemoteMember):
                continue  # its own process reports it
            late: Any = m.lateness() if m.lateness is not None else None
            if late is not None and hasattr(late, "as_dict"):
                late = late.as_dict()
            rows.append({"name": m.name, "active": m.active,
                         "position_m": [round(v, 6) for v in m.pos], "steps": m.steps,
                         "realtime": late})
        return {"world": self.name, "closest": self.closest.as_dict(), "drones": rows}


@dataclass
class _Registry:
    worlds: dict[str, World] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)


_REGISTRY = _Registry()


def world(name: str) -> World:
    """The world called ``name`` in this process (made on first use)."""
    with _REGISTRY.lock:
        w = _REGISTRY.worlds.get(name)
        if w is None:
            w = _REGISTRY.worlds[name] = World(name)
        return w


def forget(name: str) -> World | None:
    """Remove the world called ``name`` from this process's registry (the next :func:`world`
    with that name starts afresh); the world removed, or None."""
    with _REGISTRY.lock:
        return _REGISTRY.worlds.pop(name, None)


__all__ = ["Closest", "Member", "RemoteMember", "SharedPositions", "SlotMember", "World", "forget",
           "world"]
