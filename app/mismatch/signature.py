"""How visible a concealed effect is in a benchmark case: its signature-to-noise ratio.

An effect's *signature* is what it changes in the recording: the case simulated with all its
concealed effects minus the same case simulated without this one, with the same noise draws
(both simulators draw their noise from the seed alone, so the noise cancels exactly). Its
size is the matched-filter signal-to-noise ratio of white noise,

    SNR² = Σ_channels Σ_samples (δ / σ_channel)²,

over joint 1's current (σ = the case's current noise, A), position (σ = encoder noise, rad)
and velocity (rad/s), and the sensor's counts (σ = its noise, counts); each σ is at least the
analyser's noise floor (:data:`app.mismatch.fit.NOISE_FLOORS`), so a noiseless channel does
not make a microscopic signature infinite. Consequences count: an effect on the current that
moves the stop command moves the position after it, and that is part of its signature.

A large signature can still be *absorbed*: the baseline's free parameters (the surrogate's
elastic law, friction, the nuisance parameters) may reproduce it — a series spring in the
joint or a soft foam layer over the surrogate turns the measured force–position curve into
another monotone curve that the fitted elastic law follows. What no analyser can do without
a candidate is what the baseline leaves. :func:`unabsorbed_snr` measures that part: the
baseline twin is *fitted* (as the analyser's calibration does, every preset, the lower BIC
kept) to the case with the effect and to the case without it (the same noise draws), and

    SNR_unabsorbed² = max(0, χ²_with − χ²_without)

in the same σ units. It uses only the baseline fit, never the candidate search or the
selection rules that are being scored. For a pair, "without" keeps the other effect, so the
other effect's own misfit cancels to first order.

No analyser can name an effect whose signature is far below the noise: with the Bayesian
information criterion an extra k-parameter term needs χ² gain SNR² ≳ k·ln N (≈ 20–40 here)
before it pays. ``bench mismatch`` labels each concealed effect with its SNR and scores the
*detectable* cases (every concealed effect at ``SNR ≥ DETECTABLE_SNR``) beside all cases; the
case draws themselves are not changed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..bundles import RunBundle
from .fit import NOISE_FLOORS, PRESETS, TwinFit
from .replay import run_data_from_bundle

#: An effect is *detectable* in a case when its signature SNR is at least this: SNR² = 100,
#: i.e. a log-likelihood gain of 50 — above the BIC penalty of a 2–3 parameter effect
#: (k·ln N ≈ 20–30 for N ≈ 10⁴ samples) with margin for the part nuisance fits absorb.
DETECTABLE_SNR = 10.0

CHANNELS = ("current", "position", "velocity", "sensor")


def channel_series(bundle: RunBundle) -> dict[str, np.ndarray]:
    """Joint 1's current (A), position (rad), velocity (rad/s) and the sensor counts."""
    return {
        "current": bundle.current_a(0),
        "position": bundle.q_rad(0),
        "velocity": bundle.qd_rad_s(0),
        "sensor": np.asarray(bundle.sensor_raw, float),
    }


def noise_sigmas(stated: Mapping[str, float]) -> dict[str, float]:
    """Per-channel σ: the stated noise of the case, at least the analyser's floor."""
    return {ch: max(float(stated.get(ch, 0.0)), NOISE_FLOORS[ch]) for ch in CHANNELS}


def signature_snr(
    with_effect: Sequence[RunBundle],
    without: Sequence[RunBundle],
    sigma: Mapping[str, float],
) -> dict:
    """SNR of the difference ``with_effect − without`` (the same runs, the same noise):
    ``{"snr": total, "by_channel": {channel: snr}}``."""
    if len(with_effect) != len(without):
        raise ValueError(f"{len(with_effect)} runs with the effect, {len(without)} without")
    sq = dict.fromkeys(CHANNELS, 0.0)
    for a, b in zip(with_effect, without, strict=True):
        sa, sb = channel_series(a), channel_series(b)
        for ch in CHANNELS:
            if sa[ch].shape != sb[ch].shape:
                raise ValueError(f"run {a.name}: channel {ch} has {sa[ch].size} vs "
                                 f"{sb[ch].size} samples")  # fmt: skip
            sq[ch] += float(np.sum(((sa[ch] - sb[ch]) / sigma[ch]) ** 2))
    return {
        "snr": float(np.sqrt(sum(sq.values()))),
        "by_channel": {ch: float(np.sqrt(v)) for ch, v in sq.items()},
    }


def baseline_fit(
    bundles: Sequence[RunBundle],
    sigma: Mapping[str, float],
    *,
    start: TwinFit | None = None,
    max_nfev: int = 60,
) -> TwinFit:
    """The plain least-squares baseline fit to ``bundles`` in ``sigma`` units: every preset,
    the lower BIC kept (the analyser's calibration, without its noise re-estimation); with
    ``start``, only its preset, from its parameters and from the data-driven start (the lower
    χ² kept: a warm start inside another case's optimum must not make the fit look worse)."""
    runs = [run_data_from_bundle(b) for b in bundles]
    if start is not None:
        fits = [
            TwinFit(loss="linear", preset=start.preset, max_nfev=max_nfev).fit(
                runs, sigma, init=init
            )
            for init in (start.params_, None)
        ]
        return min(fits, key=lambda f: f.chi2_)
    fits = [TwinFit(loss="linear", preset=p, max_nfev=max_nfev).fit(runs, sigma) for p in PRESETS]
    return min(fits, key=lambda f: f.bic_)


def unabsorbed_snr(chi2_with: float, chi2_without: float) -> float:
    """√max(0, χ²_with − χ²_without): the part of a signature the fitted baseline leaves."""
    return float(np.sqrt(max(0.0, chi2_with - chi2_without)))


def case_detectable(
    label: Mapping, threshold: float = DETECTABLE_SNR, *, key: str = "signature_snr"
) -> bool | None:
    """Whether every concealed effect of a labelled case is detectable (None: a label written
    before signatures were measured; null cases are always True). ``key``: the label field,
    ``signature_snr`` (against the true baseline) or ``unabsorbed_snr`` (against the fitted
    one: *identifiable*)."""
    snrs = [e.get(key) for e in label["effects"]]
    if any(s is None for s in snrs):
        return None
    return all(s >= threshold for s in snrs)
