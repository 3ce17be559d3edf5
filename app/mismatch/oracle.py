"""The benchmark's miss diagnosis: would the true effects have explained the case better?

A benchmark miss has two very different causes. Either the data favour the concealed effects
and the analysis failed to reach them (a search or selection failure, which better search
could fix), or the effects it gave explain the recording as well as the true ones (the case is
*indistinguishable* with this baseline and library: no analysis scoring on these data could
tell them apart). :func:`truth_check` separates them **after** the blind analysis, with the
analysis's own fitting machinery and budget:

1. start from the analysis's final model (its effects, forms and parameters);
2. drop the effects that are not in the truth (refit, as backward elimination does);
3. add each missing true effect with the analysis's own starts
   (:meth:`~app.mismatch.analyse.MismatchAnalyser._refit`, ``null_start``, ``refit_nfev``
   evaluations), in its plain form and — where that form is a different mechanism
   (:data:`~app.mismatch.fit.NEW_IN_EXTENDED_FORM`) — its extended one, the lower BIC kept;
   then each true effect that has a refined form (:data:`~app.mismatch.fit.EXTENSION_SPECS`)
   is refined where that lowers the BIC, as the analysis itself may;
4. ΔBIC = BIC(answer given) − BIC(true effect set). Above the analysis's own
   ``delta_bic_threshold`` the data favour the truth (``truth_better``); otherwise the miss is
   ``indistinguishable``.

The check reads the labels, so it never runs before the case's blind result is written; it
only informs the score's diagnosis and never changes a result.
"""

from __future__ import annotations

from collections.abc import Sequence

from .analyse import MismatchAnalyser, _rms
from .fit import EXTENSION_SPECS, NEW_IN_EXTENDED_FORM
from .replay import CHANNELS

#: The two causes of a miss (see the module docstring).
TRUTH_BETTER = "truth_better"
INDISTINGUISHABLE = "indistinguishable"


def truth_check(a: MismatchAnalyser, truth: Sequence[str]) -> dict:
    """Fit the true effect set ``truth`` (candidate ids) from analyser ``a``'s final model and
    compare BICs; ``a`` must have been fitted. Returns ``truth``, ``given`` (the analysis's
    effects), ``delta_bic`` (BIC given − BIC truth: > 0 means the truth fits better),
    ``diagnosis``, the truth fit's ``rms_after_over_noise`` and its ``bic``."""
    unknown = [t for t in truth if t not in a.candidates]
    if unknown:
        raise ValueError(f"truth: {', '.join(unknown)} not among the analysis's candidates")
    given = list(a.effects_)
    sel, ext = list(given), list(a.extended_)
    current = a.final_fit_
    keep = [c for c in sel if c in truth]
    if keep != sel:
        ext = [c for c in ext if c in keep]
        current = a._twin_fit(effects=keep, extended=ext, max_nfev=a.refit_nfev).fit(
            a.runs_, a.noise_, init=current.params_
        )
        sel = keep
    for cid in [t for t in truth if t not in sel]:
        forms = [ext] + ([[*ext, cid]] if cid in NEW_IN_EXTENDED_FORM else [])
        best = None
        for form in forms:
            f = a._refit(current, [*sel, cid], form, cid, a.refit_nfev, null_start=True)
            if best is None or f.bic_ < best[0].bic_:
                best = (f, form)
        assert best is not None
        current, ext = best
        sel.append(cid)
    for cid in [t for t in truth if t in EXTENSION_SPECS and t not in ext]:
        # a true effect's refined form (a second exponential…), as the analysis may refine
        f = a._refit(current, sel, [*ext, cid], cid, a.refit_nfev)
        if f.bic_ < current.bic_:
            current, ext = f, [*ext, cid]
    delta = float(a.final_fit_.bic_ - current.bic_)
    rms = _rms(current.residuals_)
    return {
        "truth": list(truth),
        "given": given,
        "delta_bic": delta,
        "threshold_delta_bic": a.delta_bic_threshold,
        "diagnosis": TRUTH_BETTER if delta > a.delta_bic_threshold else INDISTINGUISHABLE,
        "bic": float(current.bic_),
        "rms_after_over_noise": {ch: rms[ch] / a.noise_[ch] for ch in CHANNELS},
    }


def is_miss(truth: Sequence[str], given: Sequence[str]) -> bool:
    """A miss as the benchmark scores it: a single-effect case whose first effect given is not
    the truth, a pair with a true effect not among those given (null cases: never)."""
    if len(truth) == 1:
        return not given or given[0] != truth[0]
    return any(t not in given for t in truth)
