"""Done-when of issue 3: a paper-style mini campaign through the run executor against the fake UR
controller (twin plant, own process, loopback TCP) and the FDC2214 fake bridge (pty, read by the
real serial reader), compared with the in-process batched twin for the same conditions.

4 °/s × drift 0 and 90 mA/s, no compensation, at the CB3's 8 ms cycle on both sides. To keep the
wall time short, joint 1 starts 3° before contact and the hold is 2 s. The robot's current
noise is 0.002 A on both sides: the stop fires in the first 8 ms cycle whose reading exceeds
1.75 A, one cycle moves the force by ≈ 8 %, and with realistic noise (0.03 A) which cycle that is
is a matter of chance — a single run could not then be compared within 5 %. The kinematics of the
two paths agree to 1e-12 rad, so what is compared is the physics and the stop logic.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.analysis.iso15066 import DEFAULT_REGION, get_region
from app.analysis.metrics import run_metrics
from app.analysis.verdict import verdict
from app.bundles import read_bundle, write_bundle
from app.campaigns import RunSpec
from app.core.params import PlantParams
from app.core.recording import RunRecording
from app.core.twin import Conditions, simulate
from app.devices.cell import fake_cell
from app.devices.config import FakeURRobotConfig
from app.devices.executor import ExecutorSettings, RunExecutor
from app.devices.fake_ur import PAPER_POSE_Q_RAD

pytestmark = pytest.mark.timeout(60)

PLANT = PlantParams(current_noise_a=0.002)
Q0_JOINT1_RAD = float(PLANT.contact_angle_rad) - float(np.deg2rad(3.0))
CYCLE_S = 0.008
HOLD_S = 2.0
DRIFTS_MA_S = (0.0, 90.0)
TWIN_RUNS = 8


def _verdict(rec: RunRecording) -> tuple[str, float]:
    m = run_metrics(rec)
    contact = None if np.isnan(m.contact_time_s) else m.contact_time_s
    v = verdict(rec.sensor_t_s, rec.force_n, contact, m.steady_state_force_n,
                get_region(DEFAULT_REGION))  # fmt: skip
    return v.label, m.steady_state_force_n


def _twin(drift_ma_s: float) -> tuple[set[str], float, float]:
    cond = Conditions.paper_units(
        [4.0] * TWIN_RUNS, [drift_ma_s] * TWIN_RUNS, cycle_s=CYCLE_S, duration_s=1.5 + HOLD_S,
        q0_rad=Q0_JOINT1_RAD,
    )  # fmt: skip
    batch = simulate(PLANT, cond, seed=0)
    results = [_verdict(batch.run(i)) for i in range(TWIN_RUNS)]
    return (
        {r[0] for r in results},
        float(np.mean([r[1] for r in results])),
        float(np.nanmean(batch.stop_time_s)),
    )


@pytest.mark.parametrize("drift_ma_s", DRIFTS_MA_S)
def test_campaign_through_executor_matches_twin(drift_ma_s: float, tmp_path: Path) -> None:
    q0 = PAPER_POSE_Q_RAD.copy()
    q0[0] = Q0_JOINT1_RAD
    cfg = FakeURRobotConfig(model="cb3", q0_rad=tuple(q0), twin_params=PLANT, seed=3)
    spec = RunSpec(4.0, drift_ma_s, False, 0)
    with fake_cell(cfg) as (robot, sensor):
        # the 3-cycle state timeout has its own test (test_executor_failsafe); here a loaded
        # 2-core CI machine must not turn a scheduling pause of the fake into a failed campaign
        settings = ExecutorSettings(hold_s=HOLD_S, state_timeout_cycles=12)
        res = RunExecutor(robot, sensor, spec, settings=settings).run()
    assert res.stop_reason == "current_threshold"
    # missed 8 ms deadlines are a real-time figure for the benchmark (benchmarks/), not a unit
    # test: a loaded 2-core CI machine misses a few. What this test needs is a loop that kept up
    # (a run that missed most cycles would not be a comparison) and misses that are recorded.
    assert res.deadline_misses <= 0.05 * res.timestamp_s.size, res.timing()
    label, force = _verdict(res.recording)

    twin_labels, twin_force, twin_stop = _twin(drift_ma_s)
    assert twin_labels == {label}, "same verdict as the twin"
    assert force == pytest.approx(twin_force, rel=0.05), "steady-state force within 5 %"
    assert res.controller_stop_time_s == pytest.approx(twin_stop, abs=0.05)
    # the hold was recorded with stopj, the joint at rest
    assert res.recording.t_s[-1] - res.controller_stop_time_s >= HOLD_S - CYCLE_S
    assert res.stopj_sent[-10:].all() and np.all(res.qd_rad_s[-10:, 0] == 0.0)
    bundle = res.to_bundle(body_region=DEFAULT_REGION)
    assert bundle.meta.stop_time_s == pytest.approx(res.timestamp_s[0] + twin_stop, abs=0.05)
    assert bundle.meta.drift_ma_s == drift_ma_s
    back = read_bundle(write_bundle(bundle, tmp_path / "run.zip"))
    assert back.meta.extra["stop_reason"] == "current_threshold"
    assert back.meta.extra["deadline_misses"] == res.deadline_misses
    assert np.array_equal(back.sensor_raw, res.recording.sensor_raw)


def test_drift_raises_force_like_the_twin() -> None:
    """The campaign's point: injected drift delays the stop and raises the force (twin)."""
    f0, f90 = (_twin(d)[1] for d in DRIFTS_MA_S)
    assert f90 > f0
