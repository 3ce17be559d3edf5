"""One twin batch split across worker processes gives the single call's runs, bit for bit; the
twin's unrecorded short-cuts (median only where used, no sensor counts) change no decision."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.effects import make_effect
from app.core.filters import BatchedCausalMedian
from app.core.params import PlantParams
from app.core.twin import Conditions, simulate
from app.core.twin_pool import TwinPool, take_runs

SUMMARIES = ("stop_time_s", "peak_force_true_n", "final_force_true_n", "final_q_rad")


def _batch(n: int, stop_signal: str = "measured"):
    rng = np.random.default_rng(17)
    cond = Conditions.paper_units(
        rng.uniform(2.0, 8.0, n),
        rng.choice([0.0, 45.0, 90.0], n),
        compensation=False,
        stop_signal=stop_signal,
        duration_s=4.0,
    )
    plant = PlantParams(stiffness_a_n=rng.uniform(9.0, 12.0, n))
    return plant, cond


@pytest.fixture(scope="module")
def pool():
    with TwinPool(2, min_runs_per_worker=8) as p:
        yield p


@pytest.mark.parametrize("stop_signal", ["measured", "filtered"])
def test_split_batch_equals_the_single_call_bit_for_bit(pool, stop_signal) -> None:
    plant, cond = _batch(41, stop_signal)
    one = simulate(plant, cond, seed=5, record=False)
    both = pool.simulate(plant, cond, seed=5)
    for key in SUMMARIES:
        assert np.array_equal(getattr(one, key), getattr(both, key), equal_nan=True), key
    assert np.isfinite(one.stop_time_s).sum() >= 30  # most runs stop: there is a stop to compare
    assert both.n_runs == 41 and both.plant.stiffness_a_n.shape == (41,)


def test_stream_ids_are_kept_when_split(pool) -> None:
    plant, cond = _batch(20)
    ids = list(range(100, 120))
    one = simulate(plant, cond, seed=2, record=False, stream_ids=ids)
    both = pool.simulate(plant, cond, seed=2, stream_ids=ids)
    assert np.array_equal(one.final_force_true_n, both.final_force_true_n)
    other = pool.simulate(plant, cond, seed=2)
    assert not np.array_equal(other.final_force_true_n, both.final_force_true_n)
    with pytest.raises(ValueError, match="stream_ids has 3 entries for 20 runs"):
        pool.simulate(plant, cond, seed=2, stream_ids=[1, 2, 3])


def test_small_batches_and_effects_run_in_this_process(pool) -> None:
    plant, cond = _batch(4)
    small = pool.simulate(plant, cond, seed=1)
    assert np.array_equal(
        small.stop_time_s, simulate(plant, cond, seed=1, record=False).stop_time_s
    )
    plant, cond = _batch(30)
    eff = [make_effect("stop_latency", delay_s=0.05)]
    got = pool.simulate(plant, cond, seed=1, effects=eff)
    want = simulate(plant, cond, seed=1, record=False, effects=eff)
    assert np.array_equal(got.final_force_true_n, want.final_force_true_n)
    assert got.effects == ["stop_latency"]


def test_unrecorded_batch_keeps_the_recorded_batchs_decisions() -> None:
    """record=False skips the median where no decision uses it and the sensor counts; every
    run's stop and force are those of the recorded batch."""
    rng = np.random.default_rng(3)
    cond = Conditions.paper_units(
        np.full(12, 4.0), rng.choice([0.0, 60.0], 12), stop_signal="filtered", duration_s=4.0
    )
    rec = simulate(PlantParams(), cond, seed=8, record=True)
    bare = simulate(PlantParams(), cond, seed=8, record=False)
    for key in SUMMARIES:
        assert np.array_equal(getattr(rec, key), getattr(bare, key), equal_nan=True), key


def test_the_median_of_chosen_rows_is_the_full_median_there() -> None:
    rng = np.random.default_rng(0)
    full, part = BatchedCausalMedian(6, 40), BatchedCausalMedian(6, 40)
    rows = np.array([True, False, True, False, False, True])
    for k in range(90):
        x = rng.normal(size=6)
        a, b = full.update(x), part.update(x, rows=rows if k % 3 else ~rows)
        sel = rows if k % 3 else ~rows
        assert np.array_equal(a[sel], b[sel]) and np.isnan(b[~sel]).all()
    # odd and even windows, against numpy's median
    for w in (1, 5, 40):
        f = BatchedCausalMedian(3, w)
        xs = rng.normal(size=(60, 3))
        for x in xs:
            got = f.update(x)
        assert np.array_equal(got, np.median(xs[-w:], axis=0))


def test_take_runs_keeps_scalars_and_indexes_per_run_arrays() -> None:
    plant = PlantParams(stiffness_a_n=np.arange(5.0) + 9.0)
    sub = take_runs(plant, np.array([1, 3]), 5)
    assert sub.stiffness_a_n.tolist() == [10.0, 12.0]
    assert sub.lever_arm_m == plant.lever_arm_m
    with pytest.raises(ValueError, match="workers"):
        TwinPool(0)


def test_recorded_and_observer_compensated_batches_through_the_pool(pool) -> None:
    from app.core.control import DriftObserver

    plant, cond = _batch(30)
    rec = pool.simulate(plant, cond, seed=4, record=True)
    assert rec.sensor_raw is not None and rec.sensor_raw.shape[0] == 30  # recorded as asked
    obs = DriftObserver(free_current_a=1.12, free_current_a_s_per_rad=1.3)
    rng = np.random.default_rng(2)
    comp = Conditions.paper_units(
        np.full(40, 4.0), rng.choice([0.0, 90.0], 40), compensation=rng.random(40) < 0.5,
        duration_s=4.0,
    )  # fmt: skip
    one = simulate(PlantParams(), comp, seed=6, observer=obs, record=False)
    both = pool.simulate(PlantParams(), comp, seed=6, observer=obs)
    for key in SUMMARIES:
        assert np.array_equal(getattr(one, key), getattr(both, key), equal_nan=True), key
    # the result's arrays are the caller's to write, even when no run touched the surrogate
    short = simulate(PlantParams(), Conditions(speed_rad_s=0.07, duration_s=0.5), seed=0)
    assert short.final_force_true_n.flags.writeable and short.final_force_true_n[0] == 0.0


def test_a_predictor_that_cannot_be_pickled_runs_the_batch_here(pool) -> None:
    plant, cond = _batch(40)
    cond = Conditions(**{**cond.__dict__, "compensation": np.ones(40, bool)})

    def predictor(t, q, i):
        return np.full(np.shape(t), 0.07)

    got = pool.simulate(plant, cond, seed=3, predictor=lambda t, q, i: predictor(t, q, i))
    want = simulate(plant, cond, seed=3, predictor=predictor, record=False)
    assert np.array_equal(got.final_force_true_n, want.final_force_true_n)
