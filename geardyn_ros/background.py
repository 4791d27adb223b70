"""A worker thread fed through a bounded queue: the real-time loop hands work over and goes on."""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable

__all__ = ["Background"]


class Background:
    """Runs the callables handed to :meth:`submit` one after another in a thread of its own.

    ``drop_when_full``: when ``max_pending`` jobs wait, new ones are dropped (counted in
    ``dropped``) rather than the caller waiting — for views, never for data. The first error of
    a job stops the later ones and is raised by :meth:`check` (and :meth:`close`)."""

    def __init__(self, name: str, *, max_pending: int, drop_when_full: bool = False) -> None:
        self._queue: queue.Queue = queue.Queue(maxsize=max_pending)
        self._drop = drop_when_full
        self.dropped = 0
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while (job := self._queue.get()) is not None:
            if self.error is None:
                try:
                    job()
                except BaseException as err:  # handed to the owner by check()
                    self.error = err

    def check(self) -> None:
        if self.error is not None:
            raise RuntimeError(f"{self._thread.name} failed: {self.error!r}") from self.error

    def submit(self, job: Callable[[], None]) -> None:
        self.check()
        if not self._drop:
            self._queue.put(job)
            return
        try:
            self._queue.put_nowait(job)
        except queue.Full:
            self.dropped += 1

    def close(self, timeout: float | None = None) -> None:
        """Run everything queued, then stop the thread."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join(timeout)
