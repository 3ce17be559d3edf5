"""Real-time scheduling for the loops that hold a robot cycle (the executor, the fake controller).

A Python loop at 500 Hz (2 ms) on a general-purpose kernel is late by up to a few ms whenever the
scheduler runs something else first, the default timer slack (50 µs) rounds its wake-ups, or the
cyclic garbage collector walks a large heap. What real-time hosts do about it — SDU's ``ur_rtde``
runs its control thread with ``SCHED_FIFO`` for the same reason — is offered here, opt-in:

- :func:`enter_realtime` moves the *calling thread* to ``SCHED_FIFO`` at ``priority`` and sets
  its timer slack to 1 ns (Linux; needs root or ``CAP_SYS_NICE``, or an ``rtprio`` limit);
  it reports what it could do instead of failing, so that an unprivileged run still works;
- :class:`CycleClock` sleeps to an absolute deadline and spins the last ``spin_s`` on the
  monotonic clock, so the wake-up is not rounded by the kernel's sleep granularity;
- :func:`quiet_gc` freezes the heap that exists at start (``gc.freeze``) so collections during
  the loop only walk what the loop allocated.

Nothing here changes what a loop computes, only when it runs.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import dataclasses
import gc
import logging
import os
import sys
import time
from collections.abc import Iterator

log = logging.getLogger(__name__)

_PR_SET_TIMERSLACK = 29
DEFAULT_PRIORITY = 80
"""SCHED_FIFO priority of a cycle loop (1–99; above kernel threads' default 50)."""
REALTIME_SPIN_S = 3e-4
"""Final busy-wait before a real-time loop's deadline, s."""
REALTIME_SWITCH_INTERVAL_S = 2e-4
"""GIL switch interval of a process with a real-time loop, s (CPython's default is 5 ms: a
thread that wakes for its cycle would wait up to that long for a busy thread to yield)."""


@dataclasses.dataclass(frozen=True)
class RealtimeStatus:
    """What :func:`enter_realtime` achieved for the calling thread."""

    fifo: bool
    priority: int
    timer_slack_ns: int | None
    message: str = ""

    def as_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)


def _set_timer_slack(ns: int) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        return libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(ns), 0, 0, 0) == 0
    except OSError:
        return False


def enter_realtime(priority: int = DEFAULT_PRIORITY) -> RealtimeStatus:
    """Give the calling thread ``SCHED_FIFO`` at ``priority`` and 1 ns timer slack, as far as
    the system allows (never raises for lack of permission; see the returned status)."""
    if not 1 <= int(priority) <= 99:
        raise ValueError(f"SCHED_FIFO priority must be in 1..99, got {priority}")
    slack = 1 if _set_timer_slack(1) else None
    setter = getattr(os, "sched_setscheduler", None)
    if setter is None:
        return RealtimeStatus(False, 0, slack, "SCHED_FIFO is not available on this platform")
    try:
        setter(0, os.SCHED_FIFO, os.sched_param(int(priority)))  # 0: the calling thread
    except OSError as exc:
        msg = f"SCHED_FIFO refused ({exc.strerror}); running with normal scheduling"
        log.warning("%s", msg)
        return RealtimeStatus(False, 0, slack, msg)
    return RealtimeStatus(True, int(priority), slack)


def leave_realtime() -> None:
    """Return the calling thread to ``SCHED_OTHER`` (best effort)."""
    setter = getattr(os, "sched_setscheduler", None)
    if setter is None:
        return
    with contextlib.suppress(OSError):
        setter(0, os.SCHED_OTHER, os.sched_param(0))


@contextlib.contextmanager
def quiet_gc() -> Iterator[None]:
    """Freeze the objects that exist now out of the collector's sight for the block's duration
    (``gc.freeze``), then release them (``gc.unfreeze``)."""
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


class CycleClock:
    """Absolute-deadline pacing at ``period_s`` (s) with a final busy-wait of ``spin_s`` (s).

    ``wait()`` returns the number of periods that are due (1 when on time; more after a stall,
    so that a caller can catch up), and advances the deadline by that many periods.
    """

    def __init__(self, period_s: float, spin_s: float = 0.0, start_s: float | None = None) -> None:
        if not period_s > 0:
            raise ValueError(f"period must be positive, got {period_s} s")
        if not 0 <= spin_s < period_s:
            raise ValueError(f"spin must be in [0, period), got {spin_s} s")
        self.period_s = float(period_s)
        self.spin_s = float(spin_s)
        self.next_s = (time.monotonic() if start_s is None else start_s) + self.period_s

    def wait(self, max_due: int | None = None) -> int:
        """Sleep until the next deadline; return how many periods are due (≤ ``max_due``)."""
        delay = self.next_s - time.monotonic() - self.spin_s
        if delay > 0:
            time.sleep(delay)
        while time.monotonic() < self.next_s:
            pass
        now = time.monotonic()
        due = 1 + int((now - self.next_s) / self.period_s)
        if max_due is not None and due > max_due:  # too far behind: resynchronise
            self.next_s = now + self.period_s
            return max_due
        self.next_s += due * self.period_s
        return due


@contextlib.contextmanager
def cpu_latency_qos(max_latency_us: int = 0) -> Iterator[bool]:
    """Hold a CPU wake-up latency request (``/dev/cpu_dma_latency``, as ``cyclictest`` does):
    with 0 the idle governor keeps the CPUs polling instead of entering idle states whose exit
    (or, in a virtual machine, the host's re-scheduling of a halted vCPU) delays a timer
    wake-up. Yields whether the request is held (root only; False elsewhere)."""
    fd = None
    try:
        fd = os.open("/dev/cpu_dma_latency", os.O_WRONLY)
        os.write(fd, int(max_latency_us).to_bytes(4, sys.byteorder, signed=True))
    except OSError as exc:
        log.info("CPU latency request not held: %s", exc)
        if fd is not None:
            os.close(fd)
        fd = None
    try:
        yield fd is not None
    finally:
        if fd is not None:
            os.close(fd)  # closing the file drops the request


@contextlib.contextmanager
def realtime_loop(
    enabled: bool = True, priority: int = DEFAULT_PRIORITY
) -> Iterator[RealtimeStatus | None]:
    """Run the block as a real-time loop on the calling thread: ``SCHED_FIFO`` (where
    permitted), 1 ns timer slack, a short GIL switch interval and a frozen heap; everything is
    restored afterwards. Yields the :class:`RealtimeStatus` (None when not ``enabled``)."""
    if not enabled:
        yield None
        return
    old_switch = sys.getswitchinterval()
    old_policy = None
    with contextlib.suppress(AttributeError, OSError):
        old_policy = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    status = enter_realtime(priority)
    sys.setswitchinterval(min(old_switch, REALTIME_SWITCH_INTERVAL_S))
    try:
        with quiet_gc():
            yield status
    finally:
        sys.setswitchinterval(old_switch)
        if status.fifo:
            if old_policy is not None:
                with contextlib.suppress(OSError):
                    os.sched_setscheduler(0, old_policy[0], os.sched_param(old_policy[1]))
            else:
                leave_realtime()
        if status.timer_slack_ns is not None:
            _set_timer_slack(50_000)  # the kernel's default slack, ns
