"""
Raw subscriptions taken on a thread of their own, the interpreter lock released.

rclpy takes a raw subscription's message (``take_message(type, raw=True)``)
holding the interpreter lock: for a 37 MB message some 100 to 180 ms in
which no other Python thread runs, whichever executor or thread takes it
(``bench/bench_large_message_take.py``). :class:`RawTaker` removes its
subscriptions from the node's list (no executor takes them) and takes them
from a thread that polls them every ``poll`` seconds with rcl's
``rcl_take_serialized_message`` called through ctypes, which releases the
lock for the call (one thread in the process for all the nodes' takers, a
fleet's too). Each message, a ``memoryview`` of the buffer rcl filled (no
copy; freed when the last reference goes), waits in an inbox until the
node's own thread calls :meth:`RawTaker.deliver` (at its control steps and
watchdog checks: the events executor has no guard conditions), which runs
the subscriptions' callbacks there, in the order taken.

:func:`available` says whether rcl can be reached through ctypes (the
library rclpy loaded); without it the node keeps the executor's take.
"""

from __future__ import annotations

from collections import deque
import ctypes
import threading
import time
from typing import Any, Callable
import weakref

from rclpy.node import Node
from rclpy.subscription import Subscription

__all__ = ['POLL', 'RawTaker', 'available']

POLL = 0.01   # [s] wall: the polling period of the taking thread (the latency it adds)
_RCL_RET_OK = 0


class _Allocator(ctypes.Structure):   # rcutils_allocator_t
    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _Uint8Array(ctypes.Structure):   # rcutils_uint8_array_t = rcl_serialized_message_t
    _fields_ = [('buffer', ctypes.c_void_p), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


_LIBS: tuple[Any, Any] | None = None


def _libs() -> tuple[Any, Any] | None:
    """Return (rcutils, rcl) as loaded by rclpy, or None."""
    global _LIBS
    if _LIBS is None:
        try:
            rcutils = ctypes.CDLL('librcutils.so')
            rcl = ctypes.CDLL('librcl.so')
            rcutils.rcutils_get_default_allocator.restype = _Allocator
            rcutils.rcutils_uint8_array_init.argtypes = [
                ctypes.POINTER(_Uint8Array), ctypes.c_size_t, ctypes.POINTER(_Allocator)]
            rcutils.rcutils_uint8_array_fini.argtypes = [ctypes.POINTER(_Uint8Array)]
            rcl.rcl_take_serialized_message.argtypes = [
                ctypes.c_void_p, ctypes.POINTER(_Uint8Array), ctypes.c_void_p, ctypes.c_void_p]
        except (OSError, AttributeError):
            return None
        _LIBS = (rcutils, rcl)
    return _LIBS


def available() -> bool:
    """Whether rcl's serialized take can be called through ctypes in this process."""
    return _libs() is not None


def _fini(rcutils: Any, arr: _Uint8Array) -> None:
    rcutils.rcutils_uint8_array_fini(ctypes.byref(arr))


class _Poller:
    """The one thread of the process that takes every RawTaker's subscriptions."""

    def __init__(self) -> None:
        self.takers: list[RawTaker] = []
        self.lock = threading.Lock()   # the list, and the handles between takes
        self.thread: threading.Thread | None = None
        self.poll = POLL

    def add(self, taker: RawTaker) -> None:
        with self.lock:
            self.takers.append(taker)
            self.poll = min(t.poll for t in self.takers)
            if self.thread is None or not self.thread.is_alive():
                self.thread = threading.Thread(target=self._run, name='raw_take', daemon=True)
                self.thread.start()

    def remove(self, taker: RawTaker) -> None:
        with self.lock:
            if taker in self.takers:
                self.takers.remove(taker)
            for sub in taker.subs:
                taker.destroy(sub)
            thread = self.thread if not self.takers else None
        if thread is not None and thread is not threading.current_thread():
            thread.join(5.0)

    def _run(self) -> None:
        while True:
            time.sleep(self.poll)
            with self.lock:
                if not self.takers:
                    self.thread = None
                    return
                for taker in self.takers:
                    taker._take_all()


_POLLER = _Poller()


class RawTaker:
    """Take the given raw subscriptions on a thread; run their callbacks on the node's."""

    def __init__(self, node: Node, subs: list[Subscription], poll: float = POLL,
                 destroy: Callable[[Subscription], None] | None = None) -> None:
        """
        Take ``subs`` (raw subscriptions of ``node``) away from the executor and start.

        ``destroy(sub)`` ends a subscription at :meth:`close` (default
        ``sub.destroy()``; a node spun by another thread needs its own).
        """
        libs = _libs()
        if libs is None:
            msg = 'rcl is not reachable through ctypes'
            raise RuntimeError(msg)
        self._rcutils, self._rcl = libs
        self.subs = list(subs)
        for sub in self.subs:
            if not sub.raw:
                msg = f'{sub.topic_name}: RawTaker takes raw subscriptions only'
                raise ValueError(msg)  # programming error: the node made the subscription
            node._subscriptions.remove(sub)   # no executor takes it
        self.poll = poll
        self.destroy: Callable[[Subscription], None] = destroy or Subscription.destroy
        self.taken = 0
        self._inbox: deque[tuple[Callable[[Any], None], memoryview]] = deque()
        self._alloc = self._rcutils.rcutils_get_default_allocator()
        self._info = ctypes.create_string_buffer(512)   # rmw_message_info_t (smaller)
        self.closed = False
        _POLLER.add(self)

    @property
    def thread(self) -> threading.Thread | None:
        """Return the thread that takes the messages (one a process, while a taker is open)."""
        return _POLLER.thread

    def _take(self, sub: Subscription) -> memoryview | None:
        """Take one message of ``sub`` (the lock released in rcl), or None."""
        arr = _Uint8Array()
        self._rcutils.rcutils_uint8_array_init(ctypes.byref(arr), 0, ctypes.byref(self._alloc))
        ret = self._rcl.rcl_take_serialized_message(ctypes.c_void_p(sub.handle.pointer),
                                                    ctypes.byref(arr), self._info, None)
        if ret != _RCL_RET_OK or not arr.buffer:
            _fini(self._rcutils, arr)
            return None
        data = (ctypes.c_char * arr.buffer_length).from_address(arr.buffer)
        weakref.finalize(data, _fini, self._rcutils, arr)   # freed with the last view
        return memoryview(data).cast('B')

    def _take_all(self) -> None:
        """Take what each subscription has (the poller's thread, under its lock)."""
        for sub in self.subs:
            view = self._take(sub)
            while view is not None:
                self.taken += 1
                self._inbox.append((sub.callback, view))
                view = self._take(sub)

    @property
    def pending(self) -> bool:
        """Whether messages wait for :meth:`deliver`."""
        return bool(self._inbox)

    def deliver(self) -> None:
        """Run the callbacks of the messages taken (call it from the node's thread), in order."""
        while self._inbox:
            callback, view = self._inbox.popleft()
            callback(view)

    def close(self) -> None:
        """Stop taking (the thread ends with the last taker) and destroy the subscriptions."""
        if not self.closed:
            self.closed = True
            _POLLER.remove(self)
        self._inbox.clear()
