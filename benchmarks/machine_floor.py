"""What this machine allows a 2 ms loop, measured without DriftGuard (run by hand).

    .venv/bin/python benchmarks/machine_floor.py [--duration 60] [--period-ms 2]

The same topology as the executor benchmark with none of its work: a child process sends an
8-byte package over loopback TCP every period (absolute deadlines, ``SCHED_FIFO`` where
permitted, final spin — the fake controller's clock) and the parent receives them
(``SCHED_FIFO``) and stamps their arrival. Jitter is |inter-arrival − period| as in
``bench_executor.py``; ``gaps_over_3_periods`` counts the inter-arrival times that would trip
the executor's 3-cycle state timeout. A spinning probe (``--spin-probe``) also reports how often
a busy-looping process is not running for > 0.5 ms / > 6 ms (time the kernel or, in a virtual
machine, the host takes away). Figures go to ``benchmarks/results/machine_floor.json``; the
executor benchmark embeds a short run of it.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import socket
import struct
import time
from pathlib import Path

import numpy as np

from app.devices.realtime import REALTIME_SPIN_S, CycleClock, enter_realtime

_PKG = struct.Struct("!d")


def _sender(port: int, period_s: float, duration_s: float) -> None:
    enter_realtime()
    with socket.create_connection(("127.0.0.1", port)) as sock:
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        clock = CycleClock(period_s, REALTIME_SPIN_S)
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            clock.wait()
            sock.sendall(_PKG.pack(time.monotonic()))


def loopback_floor(duration_s: float = 30.0, period_s: float = 0.002) -> dict:
    """Jitter of a bare two-process loopback-TCP stream at ``period_s`` (figures in ms)."""
    with socket.create_server(("127.0.0.1", 0)) as server:
        port = server.getsockname()[1]
        proc = mp.get_context("spawn").Process(
            target=_sender, args=(port, period_s, duration_s), daemon=True
        )
        proc.start()
        conn, _ = server.accept()
    status = enter_realtime()
    arrivals: list[float] = []
    buf = b""
    with conn:
        conn.settimeout(duration_s + 10)
        while True:
            data = conn.recv(4096)
            if not data:
                break
            now = time.monotonic()
            buf += data
            n, rest = divmod(len(buf), _PKG.size)
            arrivals.extend([now] * n)
            buf = buf[len(buf) - rest :]
    proc.join(5)
    dt = np.diff(np.asarray(arrivals))
    jitter = np.abs(dt - period_s) * 1e3
    return {
        "what": "bare loopback TCP stream between two SCHED_FIFO processes, no work per cycle",
        "duration_s": duration_s,
        "period_ms": period_s * 1e3,
        "packages": len(arrivals),
        "fifo": status.fifo,
        "jitter_p50_ms": round(float(np.percentile(jitter, 50)), 4),
        "jitter_p99_ms": round(float(np.percentile(jitter, 99)), 4),
        "jitter_p999_ms": round(float(np.percentile(jitter, 99.9)), 4),
        "jitter_max_ms": round(float(jitter.max()), 4),
        "gaps_over_3_periods": int((dt > 3 * period_s).sum()),
    }


def spin_probe(duration_s: float = 10.0) -> dict:
    """How often a busy loop (normal priority) is kept off the CPU for > 0.5 / > 6 ms."""
    gaps = []
    t0 = prev = time.monotonic()
    while prev - t0 < duration_s:
        t = time.monotonic()
        if t - prev > 2e-4:
            gaps.append(t - prev)
        prev = t
    g = np.asarray(gaps) * 1e3
    return {
        "what": "busy loop reading the monotonic clock; gaps are time it did not run",
        "duration_s": duration_s,
        "gaps_over_0_5_ms": int((g > 0.5).sum()),
        "gaps_over_6_ms": int((g > 6).sum()),
        "gap_max_ms": round(float(g.max()) if g.size else 0.0, 3),
        "lost_ms": round(float(g.sum()), 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="loopback stream length, s")
    ap.add_argument("--period-ms", type=float, default=2.0)
    ap.add_argument("--spin-probe", type=float, default=10.0, help="spin probe length, s (0: off)")
    default_out = Path(__file__).parent / "results/machine_floor.json"
    ap.add_argument("--out", type=Path, default=default_out)
    args = ap.parse_args()
    result = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "loopback": loopback_floor(args.duration, args.period_ms * 1e-3),
    }
    if args.spin_probe > 0:
        result["spin"] = spin_probe(args.spin_probe)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
