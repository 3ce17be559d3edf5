"""The joint-compliance replay kernels equal their plain definitions: the series-spring Newton
solve bit for bit (it skips samples out of contact or at their fixed point), the two-mass link
filter to rounding (its transfer function in closed form instead of scipy's ss2tf)."""

from __future__ import annotations

import numpy as np
from scipy.signal import cont2discrete, lfilter, ss2tf

from app.core.effects.joint_compliance import (
    JointComplianceStiffening,
    link_dynamics,
    series_spring_force,
)


def _newton_12_steps(x_m, a_n, b_per_m, compliance):
    """The definition: 12 Newton steps from F = 0 on every sample."""
    x = np.maximum(np.asarray(x_m, float), 0.0)
    f = np.zeros_like(x)
    for _ in range(12):
        if callable(compliance):
            defl, ddefl = compliance(f)
        else:
            defl, ddefl = compliance * f, compliance
        e = a_n * np.exp(b_per_m * (x - defl))
        f = np.maximum(f + (e - a_n - f) / (1.0 + b_per_m * e * ddefl), 0.0)
    return np.where(x > 0, f, 0.0)


def test_the_series_spring_solve_is_bit_identical_to_twelve_newton_steps() -> None:
    rng = np.random.default_rng(20261220)
    for _ in range(200):
        x = rng.normal(0.0, 0.01, int(rng.integers(1, 3000))) * rng.choice([0.1, 1.0, 5.0])
        a, b = rng.uniform(1, 40), rng.uniform(20, 400)
        s = 10 ** rng.uniform(-7, -3) * rng.choice([0.0, 1.0])
        assert np.array_equal(series_spring_force(x, a, b, s), _newton_12_steps(x, a, b, s))
        gear = JointComplianceStiffening(
            3e-5, 1e-5, 10.0, stiffness_a_n=a, stiffness_b_per_m=b, lever_arm_m=0.58
        )
        got = gear.contact_force_n(None, x, None, 1e-3)

        def spring(f, gear=gear):
            tau = 0.58 * f
            return 0.58 * gear.deflection_rad(tau), 0.58**2 * np.where(
                tau <= gear.knee, gear.c1, gear.c2
            )

        assert np.array_equal(got, _newton_12_steps(x, a, b, spring))


def _link_by_ss2tf(qdd, inertia, p, dt):
    rho, comp, zeta = p["link_inertia_fraction"], p["compliance_rad_per_nm"], p["damping_ratio"]
    w2 = 1.0 / (comp * rho * inertia)
    w = np.sqrt(w2)
    a = np.array([[0.0, 1.0], [-w2, -2.0 * zeta * w]])
    ad, bd, *_ = cont2discrete((a, np.array([[0.0], [1.0]]), np.eye(2), np.zeros((2, 1))), dt)
    out = []
    for c in ([[1.0, 0.0]], [[0.0, 1.0]]):
        num, den = ss2tf(ad, bd, np.array(c), np.zeros((1, 1)))
        out.append(lfilter(np.ravel(num), den, qdd))
    e, ed = out
    return e, qdd - 2.0 * zeta * w * ed - w2 * e


def test_the_link_filter_equals_the_state_space_one() -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        qdd = np.zeros(6000)
        qdd[100:400] = rng.uniform(0.1, 2.0)
        qdd[3000:3300] = -rng.uniform(0.1, 2.0)
        p = {
            "link_inertia_fraction": rng.uniform(0.05, 0.95),
            "compliance_rad_per_nm": 10 ** rng.uniform(-5.5, -3.5),
            "damping_ratio": rng.uniform(0.05, 2.0),
        }
        inertia = rng.uniform(2.0, 10.0)
        e, edd = link_dynamics(qdd, inertia, p, 1e-3)
        e_ref, edd_ref = _link_by_ss2tf(qdd, inertia, p, 1e-3)
        assert np.allclose(e, e_ref, rtol=1e-8, atol=1e-8 * np.abs(e_ref).max())
        assert np.allclose(edd, edd_ref, rtol=1e-8, atol=1e-8 * np.abs(edd_ref).max())
