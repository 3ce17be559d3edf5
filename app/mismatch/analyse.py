"""The mismatch analysis of a case: calibrate, locate, explain, and the report's data.

:class:`MismatchAnalyser` (estimator contract) runs, on the runs of one case:

1. **Calibrate**: :class:`~app.mismatch.fit.TwinFit` of the baseline twin with its nuisance
   parameters (plain least squares from data-driven starts under each baseline preset when
   ``preset="auto"``, the lower BIC kept, then the robust loss; noise levels first from the
   data, then from the baseline residuals, and a refit with those). A case whose every channel
   is within ``null_rms_ratio`` × its noise is *within the noise gate*: with
   ``screen_within_noise=False`` it is ``none`` without trying candidates; by default its
   significant cells are still explained, but an effect must then lower the held-out cost (no
   ``strong_bic`` waiver) and nothing found leaves it ``none``, never ``unexplained``. (An RMS
   5 % above the noise over 10⁴ samples is a χ² excess of ≈ 1,000, seven standard deviations:
   on the benchmarks the strict gate called real damping, ripple and Stribeck terms ``none``.)
2. **Locate**: :func:`~app.mismatch.locate.locate` on the baseline residuals. Without a cell
   above ``cell_threshold`` the verdict is ``none`` (no candidate is tried).
3. **Explain**: greedy forward selection, up to ``max_effects``. Each round refits the current
   model plus each remaining candidate (warm start) and ranks them by ΔBIC. The best is accepted
   when ΔBIC > ``delta_bic_threshold`` and it lowers the cost on held-out whole runs (2-fold
   over runs; waived above ``strong_bic``, since a still-missing second effect can spoil the
   held-out prediction of a real first one); a second or third effect must also lower the z
   of a still-significant cell by ``min_cell_reduction`` (it accounts for a located residual)
   and reach ``min_relative_bic`` of the first one's ΔBIC; the top ``n_full_refits``
   candidates are tried in ΔBIC order. A selected relaxation or creep may instead
   be *refined* with a second exponential when that scores best (form misfit is not a new
   effect); ``joint_compliance`` is also screened from the start in its two-mass form (the
   link as a second mass on the gear spring, ``NEW_IN_EXTENDED_FORM``). A candidate whose
   gain the current model reaches on its own when restarted from
   the candidate's parameters (a better optimum, not new physics) is rejected and the model
   is polished instead, unless refitted from the polished optimum it still gains. Selection
   stops when no significant cell remains. Then **backward elimination**
   (:meth:`MismatchAnalyser._eliminate`): with ≥ 2 selected, the one whose removal costs
   least is dropped when it costs ≤ ``delta_bic_threshold`` or the others leave no
   significant cell without it (``eliminated`` in the JSON).
4. **Verdict**: ``explained`` (≥ 1 effect), ``unexplained`` (significant residual, no effect
   accepted; ``located`` says where) or ``none``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from ..bundles import RunBundle, read_case
from ..core.effects import CANDIDATE_IDS, CANDIDATES, LIBRARY, effect_magnitude
from ._blas import single_threaded_blas
from .fit import (
    EFFECT_NULLS,
    EXTENSION_SPECS,
    NEW_IN_EXTENDED_FORM,
    PRESETS,
    STIFFNESS_A_START_N,
    STIFFNESS_B_START_PER_M,
    TwinFit,
    data_noise,
    effect_specs,
    estimate_noise,
    identifiability,
)
from .locate import PHASE_NAMES, PHASES, Location, locate, run_phases
from .replay import (
    BASELINE_PARAMETERS,
    CHANNEL_UNITS,
    CHANNELS,
    RunData,
    run_data_from_bundle,
)

#: ``screen_frozen`` (baseline parameters held at the current values while screening, still
#: counted in the BIC): empty by default. Freezing the servo's three parameters (the costliest
#: Jacobian columns) saved ≈ 30 % but let the held-out test reject a true contact damping.


#: Iterations of the stop-latency candidate's second start (from the recorded braking) in a
#: screen: it starts far from the current optimum (a baseline without the latency brakes
#: slowly and bends the nuisance parameters) and is worse than it for the first few.
ALT_START_NFEV = 30
#: Iterations of a contact candidate's start from a fresh elastic law (:func:`_bent_elastic_law`)
#: in a screen (on development case 26 of seed 1001 it had converged after 15; 30 cost 10 %
#: more CPU over that seed's 36 cases and found one true pair fewer).
FRESH_LAW_NFEV = 15
#: Iterations of the ripple candidate's periodogram start in a screen (see ``_refit``).
RIPPLE_START_NFEV = 15
#: Iterations of each two-mass ``joint_compliance`` start in a screen (see ``_refit``).
TWO_MASS_START_NFEV = 15


class MismatchAnalyser:
    """Sim-vs-real mismatch analysis of one case (see the module docstring).

    After :meth:`fit`: ``verdict_``, ``effects_`` (selected ids), ``baseline_fit_``,
    ``final_fit_``, ``noise_``, ``phi_``, ``phases_``, ``location_before_``,
    ``location_after_``, ``rounds_`` (candidate scores per round), ``seconds_``.
    :meth:`to_dict` gives the JSON of the interface.
    """

    def __init__(
        self,
        *,
        candidates: Sequence[str] = CANDIDATE_IDS,
        max_effects: int = 3,
        cell_threshold: float = 5.0,
        delta_bic_threshold: float = 40.0,
        min_relative_bic: float = 0.001,
        holdout: bool = True,
        baseline_nfev: int = 150,
        screen_nfev: int = 5,
        n_full_refits: int = 2,
        refit_nfev: int = 50,
        strong_bic: float = 2000.0,
        min_cell_reduction: float = 0.15,
        preset: str = "auto",
        null_rms_ratio: float = 1.1,
        screen_within_noise: bool = True,
        backward: bool = True,
        screen_frozen: Sequence[str] = (),
        screen_chord_refresh: int = 4,
    ):
        self.screen_chord_refresh = screen_chord_refresh
        self.backward = backward
        self.screen_frozen = tuple(screen_frozen)
        self.preset = preset
        self.null_rms_ratio = null_rms_ratio
        self.screen_within_noise = screen_within_noise
        self.candidates = candidates
        self.max_effects = max_effects
        self.cell_threshold = cell_threshold
        self.delta_bic_threshold = delta_bic_threshold
        self.min_relative_bic = min_relative_bic
        self.holdout = holdout
        self.baseline_nfev = baseline_nfev
        self.screen_nfev = screen_nfev
        self.n_full_refits = n_full_refits
        self.refit_nfev = refit_nfev
        self.strong_bic = strong_bic
        self.min_cell_reduction = min_cell_reduction
        self._accepted: dict[str, dict] = {}
        self._columns_cache: tuple | None = None

    # ----------------------------------------------------------------------------------------
    def fit(self, runs: Sequence[RunData]) -> MismatchAnalyser:
        with single_threaded_blas():
            return self._fit(runs)

    def _fit(self, runs: Sequence[RunData]) -> MismatchAnalyser:
        t_start = time.perf_counter()
        runs = list(runs)
        self.runs_ = runs
        noise0 = data_noise(runs)
        presets = PRESETS if self.preset == "auto" else (self.preset,)
        self.preset_scores_ = {}
        start = None
        for preset in presets:
            # plain least squares first: from a far start the robust loss can wander to bounds;
            # with preset "auto" the friction form whose plain fit has the lower BIC goes on
            cand = TwinFit(loss="linear", preset=preset, max_nfev=self.baseline_nfev).fit(
                runs, noise0
            )
            self.preset_scores_[preset] = float(cand.bic_)
            if start is None or cand.bic_ < start.bic_:
                start = cand
        assert start is not None
        self.preset_ = start.preset
        first = self._twin_fit(max_nfev=self.baseline_nfev).fit(runs, noise0, init=start.params_)
        self.noise_, self.phi_ = estimate_noise(first.residuals_)
        raw, _ = estimate_noise(first.residuals_, floors=False)
        base = self._twin_fit(max_nfev=self.baseline_nfev).fit(
            runs, self.noise_, init=first.params_
        )
        self.expected_chi2_ = float(
            sum(
                sum(r[ch].size for r in base.residuals_) * (raw[ch] / self.noise_[ch]) ** 2
                for ch in CHANNELS
            )
        )
        self.baseline_fit_ = base
        self.baseline_seconds_ = time.perf_counter() - t_start
        gain = base.params_["sensor_gain_counts_per_n"]
        self.phases_ = [run_phases(r, self.noise_["sensor"], gain) for r in runs]
        self.location_before_ = self._locate(base)
        self.rounds_: list[list[dict]] = []
        self.polished_ = False
        self.refinements_: list[dict] = []
        selected: list[str] = []
        extended: list[str] = []
        current = base
        first_gain: float | None = None
        folds = self._folds(len(runs))
        fold_fits = None
        if self.holdout and folds:
            fold_fits = self._fold_fits(current, (), (), folds)
        significant = self.location_before_.significant_cells(self.cell_threshold)
        rms0 = _rms(base.residuals_)
        self.within_noise_ = all(
            rms0[ch] <= self.null_rms_ratio * self.noise_[ch] for ch in CHANNELS
        )
        if self.within_noise_ and not self.screen_within_noise:
            significant = []  # every channel at the noise: nothing to explain
        # within the gate an effect must predict unseen runs better: no waiver for a strong fit
        strong_bic = np.inf if self.within_noise_ else self.strong_bic
        while significant and len(selected) < self.max_effects:
            # (id, refinement of a selected effect, candidate's extended list)
            options = [(c, False, extended) for c in self.candidates if c not in selected]
            # candidates whose second form is a different mechanism, not a second term: also
            # tried in it from the start (a two-mass joint rings where a series spring cannot)
            options += [
                (c, False, [*extended, c])
                for c in self.candidates
                if c in NEW_IN_EXTENDED_FORM and c not in selected
            ]
            options += [
                (c, True, [*extended, c])
                for c in selected
                if c in EXTENSION_SPECS and c not in extended
            ]
            scores = []
            for cid, is_ext, ext in options:
                effs = selected if is_ext else [*selected, cid]
                fit_c = self._refit(
                    current,
                    effs,
                    ext,
                    cid,
                    self.screen_nfev,
                    frozen=self.screen_frozen,
                    null_start=not is_ext,
                    chord_refresh=self.screen_chord_refresh,
                )
                scores.append(
                    {"id": cid, "extension": is_ext, "fit": fit_c, "effects": effs, "ext": ext}
                )
            for sc in scores:
                sc["delta_bic"] = float(current.bic_ - sc["fit"].bic_)
            scores.sort(key=lambda sc: -sc["delta_bic"])
            full = scores[: self.n_full_refits]
            full += [sc for sc in scores[self.n_full_refits :] if sc["extension"]]
            for sc in full:
                sc["fit"] = self._refit(sc["fit"], sc["effects"], sc["ext"], None, self.refit_nfev)
                sc["delta_bic"] = float(current.bic_ - sc["fit"].bic_)
            for sc in scores:
                sc["excess_fraction"] = self._excess_fraction(current, sc["fit"])
            scores.sort(key=lambda sc: -sc["delta_bic"])
            best = scores[0]
            record = [
                {
                    "id": sc["id"],
                    "refinement": sc["extension"],
                    "extended_form": sc["id"] in sc["ext"],
                    "delta_bic": sc["delta_bic"],
                    "excess_fraction": sc["excess_fraction"],
                }
                for sc in scores
            ]
            self.rounds_.append(record)
            if best["extension"]:
                # the selected effect's own form is too narrow: refine it, not a new effect
                if best["delta_bic"] <= self.delta_bic_threshold:
                    break
                extended.append(best["id"])
                current = best["fit"]
                self.refinements_.append({"id": best["id"], "delta_bic": best["delta_bic"]})
                if fold_fits is not None:
                    fold_fits = self._fold_fits(current, selected, extended, folds)
                significant = self._locate(current).significant_cells(self.cell_threshold)
                continue
            best = None
            polished = None
            for sc in [x for x in scores if not x["extension"]][: self.n_full_refits]:
                ok = sc["delta_bic"] > self.delta_bic_threshold
                if ok:
                    # did the candidate only help the optimiser out of a local minimum?
                    alone = self._twin_fit(
                        effects=list(selected), extended=list(extended), max_nfev=self.refit_nfev
                    ).fit(self.runs_, self.noise_, init=sc["fit"].params_)
                    if alone.bic_ - sc["fit"].bic_ <= self.delta_bic_threshold:
                        # the gain is real only if it persists from the polished optimum
                        again = self._refit(alone, sc["effects"], sc["ext"], None, self.refit_nfev)
                        if alone.bic_ - again.bic_ > self.delta_bic_threshold:
                            sc["fit"] = again
                            sc["delta_bic"] = float(current.bic_ - again.bic_)
                        else:
                            polished = alone if alone.bic_ < current.bic_ else None
                            ok = False
                            if polished is not None:
                                break
                if ok and _below_resolution(sc["id"], sc["fit"]):
                    ok = False  # a timing effect shorter than the streams resolve
                    sc["below_resolution"] = True
                if ok and first_gain is not None:
                    # a later effect must account for a still-significant residual
                    sc["cell_reduction"] = self._cell_reduction(current, sc["fit"], significant)
                    ok = (
                        sc["delta_bic"] >= self.min_relative_bic * first_gain
                        and sc["cell_reduction"] >= self.min_cell_reduction
                    )
                sc["held_out_gain"] = None
                if ok and fold_fits is not None:
                    cand_folds = self._fold_fits(sc["fit"], sc["effects"], sc["ext"], folds)
                    gain_ho = self._held_out(fold_fits, folds) - self._held_out(cand_folds, folds)
                    sc["held_out_gain"] = float(gain_ho)
                    # a missing second effect can spoil the held-out test of a strong first one
                    ok = gain_ho > 0 or sc["delta_bic"] > strong_bic
                    if ok:
                        fold_fits = cand_folds
                for rec in record:
                    if (
                        rec["id"] == sc["id"]
                        and not rec["refinement"]
                        and rec["extended_form"] == (sc["id"] in sc["ext"])
                    ):
                        rec["held_out_gain"] = sc["held_out_gain"]
                        rec["cell_reduction"] = sc.get("cell_reduction")
                if ok:
                    best = sc
                    break
            if best is None and polished is not None:
                current = polished  # same model, better optimum: score the round again
                self.polished_ = True
                if fold_fits is not None:
                    fold_fits = self._fold_fits(current, selected, extended, folds)
                significant = self._locate(current).significant_cells(self.cell_threshold)
                if len(self.rounds_) > 2 * self.max_effects + 2:
                    break
                continue
            if best is None:
                break
            selected.append(best["id"])
            extended = list(best["ext"])
            self._accepted[best["id"]] = {
                "delta_bic": best["delta_bic"],
                "held_out_gain": best["held_out_gain"],
                "excess_fraction": best["excess_fraction"],
            }
            current = best["fit"]
            first_gain = first_gain or best["delta_bic"]
            significant = self._locate(current).significant_cells(self.cell_threshold)
        self.eliminated_: list[dict] = []
        if self.backward and len(selected) >= 2:
            current, selected, extended = self._eliminate(current, selected, extended)
        self.effects_ = selected
        self.extended_ = extended
        self.final_fit_ = current
        self.location_after_ = self._locate(current)
        self.effect_scores_ = self._effect_scores(selected)
        if selected:
            self.verdict_ = "explained"
        elif not self.within_noise_ and self.location_after_.significant_cells(self.cell_threshold):
            self.verdict_ = "unexplained"
        else:
            self.verdict_ = "none"
        self.seconds_ = time.perf_counter() - t_start
        return self

    def _eliminate(self, current: TwinFit, selected: list[str], extended: list[str]):
        """Backward elimination after the greedy forward pass: refit without each selected
        effect; drop the one whose removal costs least when it costs ≤ ``delta_bic_threshold``
        or leaves no significant cell (the others explain the located residual without it: a
        first pick that only stood in for two effects together). Repeats while ≥ 2 remain."""
        while len(selected) >= 2:
            best = None
            for cid in selected:
                rest = [c for c in selected if c != cid]
                ext = [c for c in extended if c != cid]
                f = self._twin_fit(effects=rest, extended=ext, max_nfev=self.refit_nfev).fit(
                    self.runs_, self.noise_, init=current.params_
                )
                loss = float(f.bic_ - current.bic_)
                clean = not self._locate(f).significant_cells(self.cell_threshold)
                if (loss <= self.delta_bic_threshold or clean) and (best is None or loss < best[1]):
                    best = (cid, loss, f, rest, ext)
            if best is None:
                break
            cid, loss, current, selected, extended = best
            self._accepted.pop(cid, None)
            self.eliminated_.append({"id": cid, "bic_loss": loss})
        return current, selected, extended

    # ----------------------------------------------------------------------------------------
    def _twin_fit(self, **kw) -> TwinFit:
        """A :class:`TwinFit` under the case's baseline preset."""
        return TwinFit(preset=self.preset_, **kw)

    def _locate(self, fit: TwinFit) -> Location:
        return locate(self.runs_, fit.residuals_, self.noise_, self.phi_, self.phases_)

    def _refit(
        self,
        current: TwinFit,
        effects: Sequence[str],
        extended: Sequence[str],
        new: str | None,
        nfev: int,
        frozen: Sequence[str] = (),
        null_start: bool = False,
        chord_refresh: int = 0,
    ) -> TwinFit:
        """Fit ``effects`` from ``current``'s parameters; ``new`` (the added candidate or
        refined effect) gets its own starting values (two time-constant starts where it has
        one). With ``null_start`` a new candidate whose typical start is not its nested null
        (:data:`~app.mismatch.fit.EFFECT_NULLS`) is also started there; the lower cost wins."""
        init = dict(current.params_)
        starts = [init]
        long_starts: dict[int, int] = {}
        if new is not None:
            init.update(self._candidate_init(new, current))
            key = None
            if new in extended and any(sp.name == "tau2_s" for sp in EXTENSION_SPECS[new]):
                key = f"{new}.tau2_s"
            elif new in ("tissue_relaxation", "sensor_creep"):
                key = f"{new}.tau_s"
            if key is not None:
                starts = [{**init, key: 3.0}, {**init, key: 0.4}]
            if new == "joint_compliance" and new in extended:
                # a two-mass link from zero compliance has no gradient: start from gear
                # stiffnesses of 1e5 and 2.5e4 N·m/rad (ω ≈ 60–160 rad/s at ρ = 0.5)
                key = "joint_compliance.compliance_rad_per_nm"
                starts = [{**init, key: max(float(init.get(key, 0.0)), c)} for c in (1e-5, 4e-5)]
                # the link ringing moves the contact: the rest of the model needs evaluations
                # to follow (an independent-simulator two-mass case screened at ΔBIC −3,319
                # after 5 beside a creep, +2,575 once refitted)
                long_starts.update({0: TWO_MASS_START_NFEV, 1: TWO_MASS_START_NFEV})
            if (
                new == "contact_damping"
                and new in extended
                and f"{new}.damping_s_per_m" not in current.params_
            ):
                # screened in the extended form from the start: the viscous part alone first
                # (λ at a typical 2 s/m on top of it lost ΔBIC 1,300 in a 5-evaluation screen
                # of a Kelvin–Voigt case that c alone explains)
                starts = [{**init, f"{new}.damping_s_per_m": 0.0}]
            if new == "stop_latency":
                # the delay trades off against a_stop (a baseline without it brakes slowly and
                # bends the nuisance parameters): also start from the recorded velocity's own
                # delay and ramp, with the position nuisances back at 0
                delays, a_stop = stop_latency_guess(self.runs_)
                n = len(self.runs_)
                starts = [
                    init,
                    {
                        **init,
                        "stop_latency.delay_s": delays,
                        "stop_decel_rad_s2": a_stop,
                        "encoder_offset_rad": [0.0] * n,
                        "start_angle_offset_rad": [0.0] * n,
                        "position_lag_s": 0.0,
                    },
                ]
            if null_start and new in EFFECT_NULLS and new not in extended:
                nulls = {f"{new}.{k}": v for k, v in EFFECT_NULLS[new].items()}
                starts = [*starts, {**init, **nulls}]
        if new == "stop_latency":
            long_starts[1] = ALT_START_NFEV
        if new == "cogging_ripple":
            # the periodogram's ripple fits the free motion, but it also adds a constant torque
            # in the hold that the baseline had absorbed elsewhere (a case's P1 χ² 1,301 → 246
            # at the start, the hold's 541 → 4,238): the rest of the model needs evaluations
            # to give that back (ΔBIC −2,664 after 5, +164 after 10, +2,492 after 50)
            long_starts[0] = RIPPLE_START_NFEV
        if new is not None and LIBRARY[new].replay_stage in ("elastic", "contact"):
            if _bent_elastic_law(current.params_):
                # a baseline without this contact effect may have bent the elastic law to
                # mimic it (a Kelvin–Voigt damping case: a = 195 N, b = 27 /m against a true
                # 13.5 N, 198 /m; from there the damping's fit gained ΔBIC 8,300, from the
                # law's own start 20,900 with c within 2 %): also start the law afresh
                long_starts[len(starts)] = FRESH_LAW_NFEV
                starts = [
                    *starts,
                    {
                        **starts[0],
                        "stiffness_a_n": STIFFNESS_A_START_N,
                        "stiffness_b_per_m": STIFFNESS_B_START_PER_M,
                    },
                ]
        best = None
        seed = None
        for k, st in enumerate(starts):
            # a start far from the current optimum (re-braked, or a fresh elastic law) needs
            # time to settle
            n_k = max(nfev, long_starts.get(k, 0))
            # a chord Jacobian only for a short screen near the current optimum: a start that
            # moves the baseline (long_starts) needs its true columns (a stop latency re-braked
            # with held columns refitted to a worse optimum on a development case, and the
            # current-offset drift beside it then failed the held-out test)
            chord_k = chord_refresh if n_k == nfev else 0
            start_seed = None
            if chord_k and _same_baseline(st, current.params_):
                # the baseline's columns at the current optimum: exact at the effect's null
                seed = seed if seed is not None else self._baseline_columns(current)
                start_seed = seed
            f = self._twin_fit(
                effects=list(effects),
                extended=list(extended),
                max_nfev=n_k,
                frozen=frozen,
                chord_refresh=chord_k,
                chord_seed=start_seed,
            ).fit(self.runs_, self.noise_, init=st)
            if best is None or f.cost_ < best.cost_:
                best = f
        assert best is not None
        return best

    def _baseline_columns(self, current: TwinFit) -> dict:
        """``current``'s baseline Jacobian columns, computed once per fit object."""
        key = id(current)
        if self._columns_cache is None or self._columns_cache[0] != key:
            self._columns_cache = (key, current.baseline_columns(), current)
        return self._columns_cache[1]

    def _candidate_init(self, cid: str, current: TwinFit) -> dict:
        if cid != "cogging_ripple":
            return {}
        n, c, s = ripple_guess(self.runs_, current.residuals_, current.base_, self.phases_)
        return {
            "cogging_ripple.wavenumber_per_rad": n,
            "cogging_ripple.cos_nm": c,
            "cogging_ripple.sin_nm": s,
        }

    def _cell_reduction(self, current: TwinFit, new: TwinFit, significant) -> float:
        """Largest relative drop of z among the currently significant cells."""
        after = self._locate(new).table
        drops = [1.0 - max(after[ch][ph]["z"], 0.0) / z for ch, ph, z in significant if z > 0]
        return float(max(drops)) if drops else 0.0

    def _excess_fraction(self, current: TwinFit, new: TwinFit) -> float:
        """Share of the current model's excess χ² (beyond the noise's) the new one removes."""
        excess = current.chi2_ - self.expected_chi2_
        if excess <= 0:
            return 0.0
        return float((current.chi2_ - new.chi2_) / excess)

    @staticmethod
    def _folds(n: int) -> list[tuple[list[int], list[int]]]:
        if n < 2:
            return []
        a = list(range(0, n, 2))
        b = list(range(1, n, 2))
        return [(a, b), (b, a)]

    def _fold_fits(
        self, start: TwinFit, effects: Sequence[str], extended: Sequence[str], folds
    ) -> list[TwinFit]:
        out = []
        for train, _ in folds:
            # per-run values (lists over every run) start from the training runs' own
            init = {
                k: (
                    [v[i] for i in train]
                    if isinstance(v, list) and len(v) == len(self.runs_)
                    else v
                )
                for k, v in start.params_.items()
            }
            out.append(
                self._twin_fit(
                    effects=list(effects), extended=list(extended), max_nfev=self.refit_nfev
                ).fit([self.runs_[i] for i in train], self.noise_, init=init)
            )
        return out

    def _held_out(self, fits: Sequence[TwinFit], folds) -> float:
        return sum(
            f.held_out_cost([self.runs_[i] for i in test], self.noise_, refit_per_run=True)
            for f, (_, test) in zip(fits, folds, strict=True)
        )

    def _effect_scores(self, selected: Sequence[str]) -> list[dict]:
        out = []
        fit = self.final_fit_ if selected else None
        for cid in selected:
            assert fit is not None
            params, unc = {}, {}
            per_run = {}
            for spec in effect_specs(cid, cid in self.extended_):
                key = f"{cid}.{spec.name}"
                v, e = fit.params_[key], fit.uncertainty_[key]
                if isinstance(v, list):
                    per_run[spec.name] = v
                    params[spec.name] = float(np.mean(v))
                    unc[spec.name] = float(np.sqrt(np.sum(np.square(e))) / len(e))
                else:
                    params[spec.name] = float(v)
                    unc[spec.name] = float(e)
            score = self._accepted[cid]
            magnitude = effect_magnitude(_effect_for(cid, params, per_run, fit.base_, self.runs_))
            out.append(
                {
                    "id": cid,
                    "parameters": params,
                    "uncertainty": unc,
                    "per_run": per_run,
                    "units": {s.name: s.unit for s in effect_specs(cid, cid in self.extended_)},
                    "refined_form": cid in self.extended_,
                    "delta_bic": score["delta_bic"],
                    "held_out_gain": score["held_out_gain"],
                    "excess_fraction": score["excess_fraction"],
                    "magnitude": magnitude,
                    "magnitude_definition": CANDIDATES[cid].magnitude,
                    "magnitude_unit": CANDIDATES[cid].magnitude_unit,
                    "plausibility": plausibility(cid, params),
                    "explanation": explanation(cid, params, unc),
                }
            )
        return out

    # ----------------------------------------------------------------------------------------
    def to_dict(self, *, overlays: bool = False) -> dict:
        """The JSON of the interface (plus tables; ``overlays`` adds downsampled traces)."""
        before, after = self.baseline_fit_, self.final_fit_
        rms_b = _rms(before.residuals_)
        rms_a = _rms(after.residuals_)
        located = [
            {k: w[k] for k in ("channel", "phase", "t_start_s", "t_end_s", "z", "run")}
            for w in self.location_before_.windows
        ]
        remaining = self.location_after_.significant_cells(self.cell_threshold)
        out = {
            "verdict": self.verdict_,
            "effects": self.effect_scores_,
            "located": located,
            "rms_before": rms_b,
            "rms_after": rms_a,
            "noise_floor": dict(self.noise_),
            "baseline_parameters": {
                **{k: before.params_[k] for k in BASELINE_PARAMETERS},
                "preset": self.preset_,
            },
            "baseline_uncertainty": {k: before.uncertainty_[k] for k in BASELINE_PARAMETERS},
            "final_baseline_parameters": {k: after.params_[k] for k in BASELINE_PARAMETERS},
            "preset": self.preset_,
            "preset_bic_plain_fit": dict(self.preset_scores_),
            "baseline_fixed": sorted(before.fixed_),
            "identifiability": identifiability(before),
            "within_noise": self.within_noise_,
            "units": {
                "channels": dict(CHANNEL_UNITS),
                "baseline_parameters": {k: u for k, (u, _) in BASELINE_PARAMETERS.items()},
            },
            "rms_after_over_noise": {ch: rms_a[ch] / self.noise_[ch] for ch in CHANNELS},
            "significance_before": self.location_before_.table,
            "significance_after": self.location_after_.table,
            "significant_cells_before": [
                {"channel": c, "phase": p, "z": z}
                for c, p, z in self.location_before_.significant_cells(self.cell_threshold)
            ],
            "unexplained": [{"channel": c, "phase": p, "z": z} for c, p, z in remaining],
            "phases": {
                r.name: dict(zip(["t_" + p for p in PHASES] + ["t_end"], ph.bounds, strict=True))
                for r, ph in zip(self.runs_, self.phases_, strict=True)
            },
            "phase_names": dict(PHASE_NAMES),
            "rounds": self.rounds_,
            "refinements": self.refinements_,
            "eliminated": self.eliminated_,
            "noise_ar1": dict(self.phi_),
            "thresholds": {
                "cell_z": self.cell_threshold,
                "delta_bic": self.delta_bic_threshold,
                "min_cell_reduction": self.min_cell_reduction,
                "min_relative_bic": self.min_relative_bic,
                "null_rms_ratio": self.null_rms_ratio,
                "screen_within_noise": self.screen_within_noise,
            },
            "runs": [r.name for r in self.runs_],
            "seconds": self.seconds_,
            "warnings": [
                f"run {r.name}: compensation on but no recorded speed commands "
                "(controller.csv v_cmd_deg_s); replayed at the set speed, so the compensator's "
                "action can be mistaken for an effect"
                for r in self.runs_
                if r.commands_unknown
            ]
            + self._gate_warnings(),
        }
        if overlays:
            out["overlays"] = self.overlays()
        return out

    def _gate_warnings(self) -> list[str]:
        if not (self.within_noise_ and self.effects_):
            return []
        return [
            f"every channel's RMS is within {self.null_rms_ratio:g}× its noise, yet "
            f"{', '.join(self.effects_)} explain(s) located residuals (cell z ≥ "
            f"{self.cell_threshold:g}) and lower(s) the cost on held-out runs: the verdict is "
            "explained, not none (a small effect over many samples)"
        ]

    def overlays(self, step: int = 5) -> list[dict]:
        """Per run: recording, baseline and final model (every ``step``-th sample)."""
        out = []
        for run, pb, pa in zip(
            self.runs_, self.baseline_fit_.prediction_, self.final_fit_.prediction_, strict=True
        ):
            d = {"run": run.name}
            for ch in CHANNELS:
                t = run.times(ch)[::step]
                d[ch] = {
                    "t_s": t.tolist(),
                    "recorded": run.observed()[ch][::step].tolist(),
                    "baseline": pb[ch][::step].tolist(),
                    "final": pa[ch][::step].tolist(),
                }
            out.append(d)
        return out


#: Smallest timing effect the analysis names (parameter ``delay_s``, s): each timing effect's
#: ``min_resolved_delay_s`` — below half a robot cycle (stop latency) or one sensor sample
#: (stream latency) a delay cannot be told from the recording's own time discretisation and the
#: fitted clock offset.
MIN_RESOLVED_DELAY_S: Mapping[str, float] = {
    k: c.min_resolved_delay_s for k, c in LIBRARY.items() if c.min_resolved_delay_s is not None
}


#: How far the fitted elastic law may sit from its start before the contact candidates are also
#: screened from a fresh law (factors on a and on b).
BENT_LAW_FACTORS = (3.0, 2.0)


def _bent_elastic_law(params: Mapping) -> bool:
    """Whether the fitted law F = a·(e^{b·x} − 1) is far from its start (the paper's
    surrogate): a off by more than 3×, or b by more than 2× (the baseline fit may trade a
    missing contact effect for a near-linear or an over-stiffening law)."""
    fa, fb = BENT_LAW_FACTORS
    ra = float(params["stiffness_a_n"]) / STIFFNESS_A_START_N
    rb = float(params["stiffness_b_per_m"]) / STIFFNESS_B_START_PER_M
    return not (1.0 / fa <= ra <= fa and 1.0 / fb <= rb <= fb)


def _same_baseline(start: Mapping, params: Mapping) -> bool:
    """Whether a start keeps every baseline parameter of ``params`` (effect parameters, named
    ``id.name``, may differ)."""
    return all(
        np.array_equal(np.asarray(start[k]), np.asarray(v))
        for k, v in params.items()
        if "." not in k and k in start
    )


def _below_resolution(cid: str, fit: TwinFit) -> bool:
    if cid not in MIN_RESOLVED_DELAY_S:
        return False
    delay = np.mean(np.asarray(fit.params_[f"{cid}.delay_s"], float))
    return bool(delay < MIN_RESOLVED_DELAY_S[cid])


def _rms(residuals) -> dict[str, float]:
    return {
        ch: float(np.sqrt(np.mean(np.concatenate([r[ch] for r in residuals]) ** 2)))
        for ch in CHANNELS
    }


def _effect_for(cid, params, per_run, base, runs):
    """A twin effect (fitter form, or its extended form) with fitted parameters, e.g. for its
    magnitude."""
    kw = {**params, **{k: np.asarray(v) for k, v in per_run.items()}}
    return LIBRARY[cid].from_fit(kw, base, runs[0].lever_arm_m)


def stop_latency_guess(runs: Sequence[RunData]) -> tuple[list[float], float]:
    """Per-run delay (s) from the stop command until the recorded velocity starts to fall
    (below 95 % of its value at the command), and the median braking deceleration (rad/s²)
    from the fall's slope between 90 % and 10 % of that speed."""
    delays, decels = [], []
    for run in runs:
        if run.stop_time_s is None:
            delays.append(0.0)
            continue
        after = run.t_s >= run.stop_time_s
        t, v = run.t_s[after], run.qd_rad_s[after]
        if t.size < 3 or v[0] <= 1e-6:
            delays.append(0.0)
            continue
        v0 = v[0]
        i95 = np.flatnonzero(v < 0.95 * v0)
        i90 = np.flatnonzero(v < 0.9 * v0)
        i10 = np.flatnonzero(v < 0.1 * v0)
        delays.append(float(np.clip(t[i95[0]] - t[0], 0.0, 0.4)) if i95.size else 0.0)
        if i90.size and i10.size and t[i10[0]] > t[i90[0]]:
            decels.append(0.8 * v0 / (t[i10[0]] - t[i90[0]]))
    a_stop = float(np.clip(np.median(decels), 0.2, 25.0)) if decels else 2.0
    return delays, a_stop


def ripple_guess(runs, residuals, base, phases) -> tuple[float, float, float]:
    """Wavenumber (1/rad) and cos/sin amplitudes (N·m) of a position-periodic current residual
    in free motion: a periodogram over q of the P1 current residual (robot samples)."""
    grid = np.arange(60.0, 500.0, 0.25)
    power = np.zeros_like(grid)
    qs, rs = [], []
    for run, res, ph in zip(runs, residuals, phases, strict=True):
        m = (ph.label(run.t_s) == 0) & (run.t_s > 0.3)
        if m.sum() < 20:
            continue
        q, r = run.q_rad[m], res["current"][m] - np.mean(res["current"][m])
        qs.append(q)
        rs.append(r)
        e = np.exp(-1j * np.outer(grid, q))
        power += np.abs(e @ r) ** 2
    if not qs:
        return 200.0, 0.0, 0.0
    n = float(grid[np.argmax(power)])
    q = np.concatenate(qs)
    r = np.concatenate(rs) * base["torque_constant_nm_per_a"]
    a = np.column_stack([np.cos(n * q), np.sin(n * q)])
    (c, s), *_ = np.linalg.lstsq(a, r, rcond=None)
    # the free motion spans only ≈ 0.07 rad of q: the periodogram's peak is ≈ 90 rad⁻¹ wide, so
    # its argmax is off by a few rad⁻¹ (a phase error of ~0.5 rad across the span) and a
    # 5-evaluation screen from it ended worse than the baseline (ΔBIC −352 on a ripple the
    # 50-evaluation refit gains 5,220 with). Refine n, c, s on the residual itself.
    sol = least_squares(
        lambda x: x[1] * np.cos(x[0] * q) + x[2] * np.sin(x[0] * q) - r,
        [n, c, s],
        bounds=([grid[0], -np.inf, -np.inf], [grid[-1], np.inf, np.inf]),
        x_scale=[1.0, 0.1, 0.1],
        max_nfev=50,
    )
    if sol.cost < 0.5 * float(np.sum((a @ [c, s] - r) ** 2)):
        n, c, s = (float(v) for v in sol.x)
    return n, float(c), float(s)


def plausibility(cid: str, params: Mapping[str, float]) -> dict:
    """Each fitted parameter against the reference's physical range."""
    out = {}
    for pr in CANDIDATES[cid].parameters:
        if pr.name not in params:
            continue
        v = params[pr.name]
        out[pr.name] = {
            "value": v,
            "range": [pr.low, pr.high],
            "unit": pr.unit,
            "plausible": bool(pr.low <= v <= pr.high),
        }
    return out


def explanation(cid: str, p: Mapping[str, float], u: Mapping[str, float]) -> str:
    """One plain-language paragraph on the effect with its fitted parameters."""
    info = CANDIDATES[cid]
    specific = LIBRARY[cid].describe(p, u)
    return f"{info.title[0].upper()}{info.title[1:]}. {specific} ({info.description})"


def analyse_runs(runs: Sequence[RunData], **kw) -> MismatchAnalyser:
    return MismatchAnalyser(**kw).fit(runs)


def load_case(path: str | Path) -> list[RunData]:
    """The runs of a case (a bundle, or a folder/zip of bundles) as replay data."""
    bundles: list[RunBundle] = read_case(path)
    return [run_data_from_bundle(b) for b in bundles]


def analyse_case(path: str | Path, **kw) -> MismatchAnalyser:
    """Read a case and analyse it."""
    return analyse_runs(load_case(path), **kw)
