"""Sim-vs-real mismatch analysis (issue 5): calibrate the twin to a case, locate the residual,
name the missing physics from the candidate library, and prove it on a concealed benchmark.

Modules: :mod:`.replay` (deterministic vectorised replay of recorded runs), :mod:`.fit`
(:class:`~app.mismatch.fit.TwinFit`), :mod:`.locate` (phases, significance, windows),
:mod:`.analyse` (:class:`~app.mismatch.analyse.MismatchAnalyser`, :func:`analyse_case`),
:mod:`.report` (HTML), :mod:`.simulate` (twin → bundles), :mod:`.bench` (benchmark),
:mod:`.cli` (Typer commands). The candidate effects live in :mod:`app.core.effects`, one file each.
"""
