"""SIGINT and SIGTERM as a request to stop, handled by the main thread alone.

rclpy's own handlers (``SignalHandlerOptions.ALL``) raise ``KeyboardInterrupt`` in the main
thread and shut the contexts down from a thread of their own a moment later. The main
thread, meanwhile, is already destroying its nodes: ``rcl_shutdown`` then runs beside
``rcl_node_fini`` (a node died of SIGSEGV after its shutdown summary in CI), and the summary
fails to reach ``/rosout`` ("publisher's context is invalid") on every Ctrl-C.

The ergorow programs start rclpy through :func:`ros_session` instead: rclpy installs no
handler, and :class:`StopRequest` turns the first SIGINT or SIGTERM into a flag that the
spin loop (:func:`spin`) reads at its next wake-up. The main thread then
destroys its nodes while the context is valid, and only then shuts rclpy down. The first
signal also puts the previous handler back, so a second one ends a stuck shutdown at once.
A session also enables :mod:`faulthandler`: should a C library crash the process all the
same, stderr gets the Python stack of every thread.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
import faulthandler
import gc
import signal
import time
from types import FrameType

import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

SIGNALS = (signal.SIGINT, signal.SIGTERM)
WAKE_S = 0.1
"""Longest wait of one spin: a stop request is seen at most this late, s."""


class StopRequest:
    """The first SIGINT or SIGTERM received while installed (``signum``, None before)."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict[int, Callable | int | None] = {}

    @property
    def requested(self) -> bool:
        """Whether a stop signal came."""
        return self.signum is not None

    def install(self) -> StopRequest:
        """Handle :data:`SIGNALS` here (main thread only, as any Python signal handler)."""
        for sig in SIGNALS:
            self._previous[sig] = _settable(sig, signal.signal(sig, self._handle))
        return self

    def restore(self) -> None:
        """Put back the handlers that were there before :meth:`install`."""
        for sig, handler in self._previous.items():
            if signal.getsignal(sig) == self._handle:
                signal.signal(sig, handler)
        self._previous.clear()

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        if self.signum is None:
            self.signum = signum
        if signum in self._previous:
            signal.signal(signum, self._previous.pop(signum))


def _settable(sig: int, handler: Callable | int | None) -> Callable | int:
    """``handler``, or Python's default where it was installed from C (``None``)."""
    if handler is not None:
        return handler
    return signal.default_int_handler if sig == signal.SIGINT else signal.SIG_DFL


@contextmanager
def ros_session(args: Sequence[str] | None = None) -> Iterator[StopRequest]:
    """``rclpy.init`` without rclpy's signal handlers; the stop request; ``try_shutdown``.

    The body destroys its nodes (in a ``finally``) before the session shuts rclpy down.
    """
    try:
        faulthandler.enable()
    except (OSError, ValueError, RuntimeError):  # a stderr without a file descriptor
        pass
    stop = StopRequest().install()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        yield stop
    finally:
        rclpy.try_shutdown()
        stop.restore()


def spin(nodes: Sequence[Node], stop: StopRequest | None = None, *,
         executor: Executor | None = None, deadline: float | None = None) -> None:
    """Spin ``nodes`` behind one executor until a stop request, shutdown or ``deadline``.

    ``executor`` (default a :class:`SingleThreadedExecutor` of the nodes' context) is shut
    down at the end. ``stop``: the session's request (None: only the context's shutdown ends
    it). ``deadline``: a ``time.monotonic()`` time (None: none).

    Everything built so far (modules, nodes, caches) is moved out of the garbage
    collector's reach first (:func:`gc.freeze`): a full collection then walks only what the
    spinning creates, instead of holding a step up for tens of milliseconds; they are given
    back to it when the spinning ends.
    """
    executor = executor or SingleThreadedExecutor(context=nodes[0].context)
    for node in nodes:
        executor.add_node(node)
    gc.collect()
    gc.freeze()
    try:
        while ((stop is None or not stop.requested) and executor.context.ok()
               and (deadline is None or time.monotonic() < deadline)):
            executor.spin_once(timeout_sec=WAKE_S)
    finally:
        gc.unfreeze()
        executor.shutdown()
