"""End-to-end tests: the real FDC2214Serial reader against FakeBridge over a real pty."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest

from app.devices.fdc2214 import (
    FakeBridge,
    FDC2214ConnectionError,
    FDC2214ForceSensor,
    FDC2214Serial,
    FDC2214StallError,
    StatusFlags,
)

pytestmark = pytest.mark.timeout(30)

RATE = 250.0


def ramp_source(t_s: float) -> int:
    """Deterministic test source: counts follow the acquisition time (counts)."""
    return 146_000_000 + int((t_s * 1e4) % 1e6)


@contextmanager
def rig(
    fake_kwargs: dict[str, Any] | None = None, **reader_kwargs: Any
) -> Iterator[tuple[FakeBridge, FDC2214Serial]]:
    with FakeBridge(**(fake_kwargs or {})) as fake:
        kw: dict[str, Any] = {"timeout_s": 0.3, "backoff_initial_s": 0.02, "backoff_max_s": 0.1}
        kw.update(reader_kwargs)
        with FDC2214Serial(fake.port_path, **kw) as reader:
            assert reader.wait_for_samples(10, 2.0), "no data from the fake bridge"
            yield fake, reader


def wait_until(cond: Callable[[], bool], timeout_s: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.01)
    return cond()


def test_rate_values_and_stats() -> None:
    with rig({"counts_at": ramp_source}) as (fake, reader):
        reader.drain()
        t0 = time.monotonic()
        time.sleep(1.0)
        block = reader.drain()
        elapsed = time.monotonic() - t0
        assert abs(len(block) / elapsed - RATE) < 0.1 * RATE
        in_second = np.sum((block.t_mapped_s >= t0) & (block.t_mapped_s < t0 + 1.0))
        assert abs(in_second - RATE) <= 0.1 * RATE
        sent = {s.t_us: s for s in fake.sent}
        t_us = (np.round(block.bridge_time_s * 1e6).astype(np.int64)) % 2**32
        for tu, raw, st in zip(t_us, block.raw, block.status, strict=True):
            assert sent[int(tu)].raw == raw == ramp_source(sent[int(tu)].t_true_s)
            assert st == 0
        assert block.raw.dtype == np.int64
        assert np.all(np.diff(block.bridge_time_s) > 0)
        s = reader.stats()
        assert s["n_gaps"] == 0 and s["n_errors"] == 0 and s["n_malformed"] == 0
        assert abs(s["rate_hz_measured"] - RATE) < 1.0
        assert not reader.stalled and reader.last_sample_age_s < 0.1
        for key in ("n_samples", "gaps", "n_reconnects", "clock_offset_s", "clock_skew_ppm"):
            assert key in s


def test_gap_detected_when_lines_are_dropped() -> None:
    with rig() as (fake, reader):
        fake.drop_lines(10)
        assert wait_until(lambda: reader.stats()["n_gaps"] >= 1)
        time.sleep(0.05)
        s = reader.stats()
        assert s["n_gaps"] == 1
        gap = s["gaps"][0]
        assert gap["duration_s"] == pytest.approx(11 / RATE, abs=1e-6)
        assert gap["n_missing"] == 10
        assert not reader.stalled


def test_status_error_flags_recorded() -> None:
    flags = StatusFlags.WATCHDOG_TIMEOUT | StatusFlags.AMPLITUDE_WARNING
    with rig() as (fake, reader):
        fake.set_status(int(flags), n=5)
        assert wait_until(lambda: reader.stats()["n_errors"] >= 5)
        time.sleep(0.1)
        s = reader.stats()
        assert s["n_errors"] == 5
        assert s["flag_counts"] == {"WATCHDOG_TIMEOUT": 5, "AMPLITUDE_WARNING": 5}
        assert all(e["status"] == int(flags) for e in s["status_events"])
        block = reader.drain()
        assert np.count_nonzero(block.status) == 5


def test_malformed_lines_counted_and_skipped() -> None:
    with rig() as (fake, reader):
        n0 = reader.stats()["n_samples"]
        fake.inject_malformed(3)
        fake.inject_malformed(1, b"1,2,0*00")  # bad checksum
        fake.inject_malformed(1, b"1," + b"9" * 20 + b",0")  # raw out of range / too long
        assert wait_until(lambda: reader.stats()["n_malformed"] >= 5)
        time.sleep(0.1)
        s = reader.stats()
        assert s["n_malformed"] == 5
        assert s["n_samples"] > n0 + 10  # the stream went on
        assert s["n_gaps"] == 0 and reader.running


def test_t_us_wraparound_gives_monotonic_time() -> None:
    start = 2**32 - 250_000  # wraps 0.25 s after start
    with rig({"t_us_start": start}) as (_fake, reader):
        time.sleep(0.6)
        block = reader.drain()
        s = reader.stats()
        assert s["n_wraps"] == 1 and s["n_gaps"] == 0 and s["n_bridge_resets"] == 0
        assert block.bridge_time_s.max() > 2**32 * 1e-6  # unwrapped past the wrap
        assert np.allclose(np.diff(block.bridge_time_s), 1 / RATE, atol=1e-6)
        assert np.all(np.diff(block.t_mapped_s) > 0)
        # past the envelope's warm-up (first samples may be clamped under CPU load)
        assert np.all(np.abs(np.diff(block.t_mapped_s[50:]) - 1 / RATE) < 2e-3)


def test_stall_detected_within_timeout_and_cleared() -> None:
    with rig(timeout_s=0.2) as (fake, reader):
        fake.set_stalled(True)
        t0 = time.monotonic()
        assert wait_until(lambda: reader.stalled, 1.0)
        assert time.monotonic() - t0 < 0.2 + 0.15
        reader.drain()
        with pytest.raises(FDC2214StallError):
            next(reader.stream(timeout_s=0.1))
        assert reader.stats()["n_stalls"] == 1
        fake.set_stalled(False)
        assert wait_until(lambda: not reader.stalled, 1.0)
        s = reader.stats()
        assert s["stalls"][0]["ended_at_s"] is not None
        assert s["n_gaps"] == 1  # the stall left a gap in bridge time


def test_reconnect_after_unplug() -> None:
    with rig() as (fake, reader):
        fake.unplug(down_s=0.3)
        assert wait_until(lambda: reader.stats()["n_reconnects"] == 1, 4.0)
        n1 = reader.stats()["n_samples"]
        assert wait_until(lambda: reader.stats()["n_samples"] > n1 + 25, 2.0)
        s = reader.stats()
        assert s["reconnects"][0]["attempts"] >= 1
        assert s["n_bridge_resets"] == 0  # bridge kept its clock: one gap covers the outage
        assert s["n_gaps"] == 1 and s["gaps"][0]["duration_s"] > 0.25
        block = reader.drain()
        assert np.all(np.diff(block.t_mapped_s) > 0)
        assert fake.n_plugs == 2 and not reader.stalled


def test_reconnect_after_bridge_reboot_starts_new_epoch() -> None:
    with rig({"counts_at": ramp_source}) as (fake, reader):
        fake.unplug(down_s=0.2, reboot=True)
        assert wait_until(lambda: reader.stats()["n_reconnects"] == 1, 4.0)
        n1 = reader.stats()["n_samples"]
        assert wait_until(lambda: reader.stats()["n_samples"] > n1 + 100, 2.0)
        s = reader.stats()
        assert s["n_bridge_resets"] == 1
        block = reader.drain()
        assert np.all(np.diff(block.t_mapped_s) > 0)
        assert np.all(np.diff(block.bridge_time_s) > 0)
        # the mapping is re-learned for the new epoch: mapped ≈ true acquisition time (the fake
        # logs a sample just after writing it: wait until the last ones read are logged)
        last = {int(r) for r in block.raw[-10:]}

        def logged() -> dict[int, float]:
            with fake._lock:
                return {s.raw: s.t_true_s for s in fake.sent}

        assert wait_until(lambda: last <= set(logged()), 1.0)
        true_t = logged()
        err = block.t_mapped_s[-10:] - np.array([true_t[int(r)] for r in block.raw[-10:]])
        assert np.max(np.abs(err)) < 2e-3


def test_gives_up_after_bounded_reconnect_attempts() -> None:
    with rig(max_reconnect_attempts=3) as (fake, reader):
        fake.stop()  # port vanishes for good
        assert wait_until(lambda: reader.error is not None, 3.0)
        assert isinstance(reader.error, FDC2214ConnectionError)
        reader.drain()
        with pytest.raises(FDC2214ConnectionError, match="gave up after 3"):
            reader.read(0.1)
        assert reader.stalled


def test_clock_offset_within_2ms_under_usb_like_jitter() -> None:
    fake_kwargs = {"latency_mean_s": 1.5e-3, "latency_max_s": 5e-3, "t_us_start": 4_000_000_000}
    with rig(fake_kwargs) as (fake, reader):
        time.sleep(1.5)
        block = reader.drain()
        err = reader.clock_offset_s - fake.true_offset_s
        assert abs(err) < 2e-3, f"offset error {err * 1e3:.3f} ms"
        truth = np.array([fake.host_time_of(round(b * 1e6)) for b in block.bridge_time_s[-250:]])
        mapped_err = block.t_mapped_s[-250:] - truth
        recv_err = block.host_time_s[-250:] - truth
        assert np.max(np.abs(mapped_err)) < 2e-3
        assert np.std(mapped_err) < 0.5 * np.std(recv_err)  # jitter removed
        assert math.isfinite(reader.stats()["clock_skew_ppm"])


def test_force_sensor_facade() -> None:
    with FakeBridge() as fake, FDC2214ForceSensor(fake.port_path, timeout_s=0.3) as sensor:
        t, raw = sensor.read_samples(timeout_s=1.0)
        assert t.dtype == np.float64 and raw.dtype == np.int64 and t.shape == raw.shape
        assert raw.size >= 1
        time.sleep(0.2)
        t, raw = sensor.read_samples(timeout_s=0.5)
        assert 30 <= raw.size <= 80
        assert np.all(np.abs(raw - 146_000_000) < 5000)
        assert sensor.stats()["n_samples"] >= raw.size and not sensor.stalled


def test_open_missing_port_raises() -> None:
    reader = FDC2214Serial("/nonexistent/ttyFDC-missing")
    with pytest.raises(FDC2214ConnectionError):
        reader.start()
    assert reader.stalled
