"""Helpers of the network tests: a fake clock, and a thread that owns (pumps) a WebSocket broadcaster."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator, Sequence

from retarget.net.websocket import WebSocketBroadcaster

WAIT_S = 5.0  # longest wait for any one network event [s]


class FakeClock:
    """A monotonic clock [s] that moves only when a test sets :attr:`now`."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


class Pumper(threading.Thread):
    """Owns a broadcaster: pumps it, and once ``wait_clients`` are open sends ``packets`` once."""

    def __init__(
        self, bc: WebSocketBroadcaster, packets: Sequence[bytes] = (), wait_clients: int = 1
    ) -> None:
        super().__init__(daemon=True)
        self.bc, self.packets, self.wait_clients = bc, list(packets), wait_clients
        self.stop = threading.Event()
        self.sent_to: list[int] = []
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            while not self.stop.is_set():
                self.bc.pump(0.005)
                if self.packets and not self.sent_to and self.bc.clients >= self.wait_clients:
                    self.sent_to = [self.bc.send(p) for p in self.packets]
        except BaseException as err:  # reported by finish()
            self.error = err

    def finish(self) -> None:
        self.stop.set()
        self.join(WAIT_S)
        assert not self.is_alive(), "pump thread did not stop"
        if self.error is not None:
            raise self.error


@contextlib.contextmanager
def pumped(
    bc: WebSocketBroadcaster, packets: Sequence[bytes] = (), wait_clients: int = 1
) -> Iterator[Pumper]:
    """Run a :class:`Pumper` on ``bc`` for the ``with`` block."""
    pumper = Pumper(bc, packets, wait_clients)
    pumper.start()
    try:
        yield pumper
    finally:
        pumper.finish()
