"""A bounded queue that never makes its producer wait: when full it drops the oldest item
(counted), so a slow consumer always gets the newest data and latency cannot build up."""

import threading
from collections import deque
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


class DropOldest(Generic[T]):
    """``put`` never blocks; ``get`` blocks until an item arrives or the queue is closed
    (then returns None). ``dropped`` counts items overwritten or abandoned at close;
    ``on_drop``, if given, is called with each (under the queue's lock: keep it short)."""

    def __init__(self, maxsize: int = 1, on_drop: Callable[[T], None] | None = None) -> None:
        if maxsize < 1:
            raise ValueError("maxsize must be ≥ 1")
        self._items: deque[T] = deque()
        self._maxsize = maxsize
        self._cond = threading.Condition()
        self._closed = False
        self._on_drop = on_drop
        self.dropped = 0

    def _drop(self, item: T) -> None:
        self.dropped += 1
        if self._on_drop is not None:
            self._on_drop(item)

    def put(self, item: T) -> None:
        with self._cond:
            if self._closed:
                self._drop(item)
                return
            if len(self._items) >= self._maxsize:
                self._drop(self._items.popleft())
            self._items.append(item)
            self._cond.notify()

    def get(self, timeout: float | None = None) -> T | None:
        """The oldest item; None once closed and empty (or after ``timeout`` seconds)."""
        with self._cond:
            self._cond.wait_for(lambda: self._items or self._closed, timeout)
            return self._items.popleft() if self._items else None

    def close(self, drain: bool = True) -> None:
        """No more items. With ``drain`` the consumer still gets the queued ones; without,
        they are dropped (counted)."""
        with self._cond:
            self._closed = True
            if not drain:
                while self._items:
                    self._drop(self._items.popleft())
            self._cond.notify_all()

    def __len__(self) -> int:
        with self._cond:
            return len(self._items)
