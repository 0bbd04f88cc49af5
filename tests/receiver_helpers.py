"""``retarget.streaming.receive`` in a background thread, for tests that send to it."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

from retarget.exceptions import RetargetError


class ReceiverThread:
    """Runs ``receive(source, out, **options)`` in a daemon thread from construction on.

    With a UDP ``(host, port)`` source the receiver reports its bound port (``port`` waits for it).
    :meth:`join` waits for the receiver to end; ``result`` is what it returned and ``error`` the
    :class:`RetargetError` it raised (e.g. nothing decodable arrived), else None.
    """

    def __init__(self, source: Any, out: Path, **options: Any) -> None:
        from retarget.streaming import receive

        self.result: Any = None
        self.error: RetargetError | None = None
        self._ready = threading.Event()
        self._port: list[int] = []
        if isinstance(source, tuple):
            options["on_ready"] = lambda p: (self._port.append(p), self._ready.set())

        def listen() -> None:
            try:
                self.result = receive(source, out, **options)
            except RetargetError as err:
                self.error = err

        self._thread = threading.Thread(target=listen, daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        """The UDP port the receiver bound (waits up to 10 s for it)."""
        assert self._ready.wait(10), "the receiver did not bind its port within 10 s"
        return self._port[0]

    def join(self, timeout_s: float = 30.0) -> Any:
        """Wait for the receiver to end; returns its result (None when it raised: see ``error``)."""
        self._thread.join(timeout_s)
        return self.result
