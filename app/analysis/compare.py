"""Campaign against campaign: per condition, the steady-state forces side by side with their
difference and whether it is significant.

A condition is (speed °/s, drift mA/s, compensation). The difference is B − A of the mean
steady-state force (N); its significance is Welch's two-sided t-test from the two means, SDs and
run counts (no equal-variance assumption: two cells, two weeks apart, need not scatter alike).
A condition with fewer than two runs on a side, or no scatter on both, is ``not testable``:
a difference without an uncertainty is not called significant.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

#: Two-sided significance level of the per-condition test.
ALPHA = 0.05


def _key(row: Mapping[str, Any]) -> tuple[float, float, bool]:
    return (float(row["speed_deg_s"]), float(row["drift_ma_s"]), bool(row["compensation"]))


def _side(row: Mapping[str, Any] | None) -> dict[str, Any] | None:
    if row is None:
        return None
    return {
        "n_runs": int(row.get("n_runs") or 0),
        "force_mean_n": row.get("force_mean_n"),
        "force_sd_n": row.get("force_sd_n"),
        "verdict": row.get("verdict"),
        "quasi_static_margin_min_n": row.get("quasi_static_margin_min_n"),
    }


def welch(
    mean_a: float, sd_a: float, n_a: int, mean_b: float, sd_b: float, n_b: int
) -> tuple[float, float, float] | None:
    """(t, degrees of freedom, two-sided p) of B − A, or None when not testable (a side with
    fewer than 2 runs, or no scatter on either)."""
    from scipy import stats  # ≈ 1 s to import: only where used

    if n_a < 2 or n_b < 2:
        return None
    va, vb = sd_a**2 / n_a, sd_b**2 / n_b
    if va + vb <= 0.0:
        return None
    res = stats.ttest_ind_from_stats(mean_b, sd_b, n_b, mean_a, sd_a, n_a, equal_var=False)
    dof = (va + vb) ** 2 / (va**2 / (n_a - 1) + vb**2 / (n_b - 1))
    return float(res.statistic), float(dof), float(res.pvalue)


def compare_conditions(
    rows_a: Sequence[Mapping[str, Any]],
    rows_b: Sequence[Mapping[str, Any]],
    alpha: float = ALPHA,
) -> list[dict[str, Any]]:
    """One row per condition present in either table (condition-table rows, see
    :func:`app.services.summaries.condition_table`), ordered by compensation, speed, drift:
    ``a`` / ``b`` (runs, mean and SD of the force N, verdict, worst margin N; None where the
    campaign lacks the condition), ``difference_n`` (B − A), ``t``, ``dof``, ``p_value``,
    ``significant`` (p < ``alpha``) and ``test`` (``welch`` or why not)."""
    a = {_key(r): r for r in rows_a}
    b = {_key(r): r for r in rows_b}
    out = []
    for key in sorted(set(a) | set(b), key=lambda k: (k[2], k[0], k[1])):
        ra, rb = a.get(key), b.get(key)
        row: dict[str, Any] = {
            "speed_deg_s": key[0],
            "drift_ma_s": key[1],
            "compensation": key[2],
            "a": _side(ra),
            "b": _side(rb),
            "difference_n": None,
            "t": None,
            "dof": None,
            "p_value": None,
            "significant": None,
            "test": "not testable: the condition is in one campaign only",
        }
        if ra is not None and rb is not None:
            ma, mb = ra.get("force_mean_n"), rb.get("force_mean_n")
            if ma is None or mb is None:
                row["test"] = "not testable: every run of a side is invalid"
            else:
                row["difference_n"] = float(mb) - float(ma)
                res = welch(
                    float(ma),
                    float(ra.get("force_sd_n") or 0.0),
                    int(ra.get("n_runs") or 0),
                    float(mb),
                    float(rb.get("force_sd_n") or 0.0),
                    int(rb.get("n_runs") or 0),
                )
                if res is None:
                    row["test"] = "not testable: fewer than 2 runs on a side, or no scatter"
                else:
                    t, dof, p = res
                    row.update(t=t, dof=dof, p_value=p, significant=bool(p < alpha))
                    row["test"] = "welch"
        out.append(row)
    return out
