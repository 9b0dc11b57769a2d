"""An in-memory stand-in for :class:`synsimplex.ros2.bus.Bus` (no DDS): the node's logic under an
injected clock, deterministically."""

from __future__ import annotations


class FakeReader:
    def __init__(self) -> None:
        self.queue: list = []

    def take(self, N: int = 1) -> list:
        out, self.queue = self.queue[:N], self.queue[N:]
        return out


class FakeWriter:
    def __init__(self, clock) -> None:
        self.sent: list = []
        self.clock = clock

    def write(self, sample) -> None:
        self.sent.append((self.clock(), sample))

    def wait_for_acks(self, _timeout: int) -> bool:
        return True


class FakeBus:
    def __init__(self, clock) -> None:
        self.readers: dict[str, FakeReader] = {}
        self.writers: dict[str, FakeWriter] = {}
        self.clock = clock
        self.closed = False

    def reader(self, topic: str, _ros_name: str, **_kw) -> FakeReader:
        return self.readers.setdefault(topic, FakeReader())

    def writer(self, topic: str, _ros_name: str, **_kw) -> FakeWriter:
        return self.writers.setdefault(topic, FakeWriter(self.clock))

    def close(self) -> None:
        self.closed = True
