"""Baseline presets: the identified UR10 friction in the twin, and the two presets' conflict."""

from __future__ import annotations

import numpy as np
import pytest

from app.analysis.baseline_presets import preset_comparison, preset_figures
from app.core import physics
from app.core.params import PlantParams
from app.core.twin import Conditions, simulate
from app.core.units import deg_to_rad


def test_identified_friction_reproduces_the_reference_currents():
    for deg_s, amps in ((1.0, 0.033), (3.0, 0.21), (4.0, 0.30), (5.0, 0.39), (7.0, 0.55)):
        tau = physics.identified_friction_torque_nm(deg_to_rad(deg_s))
        assert tau / physics.UR10_J1_TORQUE_CONSTANT_NM_PER_A == pytest.approx(amps, abs=0.006)
    # zero at standstill like the Coulomb form, and absent unless scaled in
    assert physics.friction_torque_nm(0.0, 0.0, 0.0, 1.0) == 0.0
    assert physics.friction_torque_nm(0.07, 15.0, 30.0) == pytest.approx(15.0 + 2.1)


def test_unknown_preset_is_refused_naming_the_choices():
    with pytest.raises(ValueError, match="paper-fit, ur10-identified"):
        PlantParams.preset("ur5")


def test_twin_free_motion_current_follows_the_preset():
    """At 4 °/s in free motion the twin draws the preset's friction current."""
    cond = Conditions.paper_units([4.0], [0.0], duration_s=2.0, q0_rad=0.0)
    for name, expected_a in (("paper-fit", 1.194), ("ur10-identified", 0.299)):
        plant = PlantParams.preset(name, current_noise_a=0.0, contact_angle_rad=1.0)
        run = simulate(plant, cond, seed=0).run(0)
        steady = run.current_raw_a[(run.t_s > 1.0) & (run.t_s < 2.0)]
        assert np.median(steady) == pytest.approx(expected_a, abs=0.01), name


def test_presets_conflict_on_the_papers_numbers():
    paper = preset_figures("paper-fit")
    ur10 = preset_figures("ur10-identified")
    assert paper["force_at_paper_hold_current_n"] == pytest.approx(47.0, rel=0.01)
    assert ur10["force_at_paper_hold_current_n"] == pytest.approx(28.1, abs=0.5)
    assert ur10["current_for_paper_force_a"] == pytest.approx(2.02, abs=0.02)
    assert paper["paper_force_current_below_stop_threshold"]
    assert not ur10["paper_force_current_below_stop_threshold"]
    assert ur10["inertia_over_kt_a_s2_per_rad"] == pytest.approx(0.623)
    assert paper["inertia_over_kt_a_s2_per_rad"] == pytest.approx(0.30, abs=0.01)


def test_preset_comparison_runs_the_twin_under_each_preset():
    d = preset_comparison(repetitions=2)
    f_paper = d["paper-fit"]["twin_4deg_s_no_drift"]["steady_state_force_n"]
    f_ur10 = d["ur10-identified"]["twin_4deg_s_no_drift"]["steady_state_force_n"]
    assert 40.0 < f_paper < 60.0
    # with little friction the 1.75 A threshold is reached at a larger force
    assert f_ur10 > f_paper
