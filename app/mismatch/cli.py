"""Typer commands of the mismatch analysis, to be mounted into ``driftguard``:

    app.command("mismatch")(mismatch_command)
    app.add_typer(bench_app, name="bench")      # → driftguard bench mismatch …

(or, where a ``bench`` sub-app exists, ``bench.command("mismatch")(bench_mismatch_command)``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

bench_app = typer.Typer(name="bench", help="Benchmarks.", no_args_is_help=True)


def mismatch_command(
    case: Annotated[
        Path, typer.Argument(metavar="CASE", help="A run bundle, or a case folder/zip of bundles.")
    ],
    json_out: Annotated[
        Path | None, typer.Option("--json", help="Write the analysis JSON here.")
    ] = None,
    html_out: Annotated[
        Path | None, typer.Option("--html", help="Write the HTML report here.")
    ] = None,
    preset: Annotated[
        str,
        typer.Option(
            "--preset",
            help="Baseline friction form: auto (the better fit), paper-fit or ur10-identified.",
        ),
    ] = "auto",
) -> None:
    """Sim-vs-real mismatch: calibrate the twin, locate the residual, name the missing physics."""
    from .analyse import analyse_case
    from .fit import PRESETS
    from .report import write_html

    if preset != "auto" and preset not in PRESETS:
        raise typer.BadParameter(
            f"{preset!r}: choose auto, {', '.join(PRESETS)}", param_hint="--preset"
        )
    a = analyse_case(case, preset=preset)
    d = a.to_dict()
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(d, indent=1, default=float))
    if html_out is not None:
        write_html(a, html_out, title=f"Sim-vs-real mismatch: {case.name}")
    typer.echo(f"verdict: {d['verdict']} (baseline preset {d['preset']})")
    for e in d["effects"]:
        ps = ", ".join(f"{k}={v:.4g}" for k, v in e["parameters"].items())
        typer.echo(f"  {e['id']}: {ps} (ΔBIC {e['delta_bic']:.0f})")
    for w in d["located"][:5]:
        typer.echo(
            f"  located: {w['run']} {w['channel']} {w['phase']} "
            f"{w['t_start_s']:.2f}–{w['t_end_s']:.2f} s, z {w['z']:.1f}"
        )
    typer.echo(
        "  rms before/after/noise: "
        + "; ".join(
            f"{ch} {d['rms_before'][ch]:.3g}/{d['rms_after'][ch]:.3g}/{d['noise_floor'][ch]:.3g}"
            for ch in ("current", "sensor")
        )
    )


@bench_app.command("mismatch")
def bench_mismatch_command(
    cases: Annotated[int, typer.Option("--cases", help="Number of generated cases.")] = 200,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the generator.")] = 0,
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("out/bench_mismatch"),
    workers: Annotated[int, typer.Option("--workers", help="Parallel analyses.")] = 2,
    simulators: Annotated[
        str,
        typer.Option(
            "--simulators",
            help="Comma-separated: twin (the project's twin), ivp (the independent "
            "continuous-time simulator); cases alternate between them.",
        ),
    ] = "twin,ivp",
    sindy: Annotated[
        bool, typer.Option("--sindy/--no-sindy", help="Also score PySINDy on the same cases.")
    ] = True,
    identifiability: Annotated[
        bool,
        typer.Option(
            "--identifiability/--no-identifiability",
            help="Label each concealed effect with what the fitted baseline leaves of it "
            "(baseline fits at generation) and score the identifiable cases beside all.",
        ),
    ] = True,
) -> None:
    """Concealed-effect benchmark: generate cases, analyse blind, write DIR/scores.json."""
    from .bench import SIMULATORS, run_benchmark

    sims = tuple(x.strip() for x in simulators.split(",") if x.strip())
    bad = [x for x in sims if x not in SIMULATORS]
    if bad or not sims:
        raise typer.BadParameter(
            f"{','.join(bad) or 'nothing'}: choose from {', '.join(SIMULATORS)}",
            param_hint="--simulators",
        )
    s = run_benchmark(
        cases,
        seed,
        out,
        workers=workers,
        simulators=sims,
        sindy=sindy,
        identifiability=identifiability,
    )
    for k in (
        "single_accuracy",
        "pair_both_found",
        "null_false_discovery",
        "median_param_rel_error",
        "rms_after_over_noise_p90",
        "seconds_per_case",
    ):
        typer.echo(f"{k}: {s[k]}")
    for sim, sub in s.get("by_simulator", {}).items():
        typer.echo(
            f"{sim}: single {sub['single_accuracy']}, pairs {sub['pair_both_found']}, "
            f"null FDR {sub['null_false_discovery']}"
        )
    for name, what in (("detectable", "signature"), ("identifiable", "unabsorbed SNR")):
        if (d := s.get(name)) and d.get("n_cases"):
            typer.echo(
                f"{name} (every effect {what} ≥ {d['threshold_snr']:g}; {d['n_cases']} cases, "
                f"{d['effects_below_threshold']} of {d['effects_total']} effects below): "
                f"single {d['single_accuracy']}, pairs {d['pair_both_found']}"
            )
    _echo_diagnosis(s)
    if "pysindy" in s:
        p = s["pysindy"]
        typer.echo(
            f"pysindy: single {p['single_accuracy']}, pairs {p['pair_both_found']}, "
            f"null FDR {p['null_false_discovery']}, {p['seconds_per_case']} s/case"
        )


@bench_app.command("mismatch-diagnose")
def bench_mismatch_diagnose_command(
    out: Annotated[Path, typer.Argument(help="A folder written by `bench mismatch`.")],
    workers: Annotated[int, typer.Option("--workers", help="Parallel re-analyses.")] = 2,
) -> None:
    """Diagnose the misses of a scored benchmark folder: fit each miss's true effects from
    the analysis's answer and say whether the data favour them (truth_better) or not
    (indistinguishable); rewrites DIR/scores.json with miss_diagnosis. New runs of
    `bench mismatch` do this themselves."""
    from .bench import truth_check_dir

    if not (out / "labels" / "labels.json").is_file():
        raise typer.BadParameter(f"{out}: no labels/labels.json", param_hint="OUT")
    s = truth_check_dir(out, workers=workers)
    _echo_diagnosis(s)


def _echo_diagnosis(s: dict) -> None:
    if (m := s.get("miss_diagnosis")) is None:
        return
    w = m["scores_without_indistinguishable"]
    typer.echo(
        f"misses {m['n_misses']}: truth_better {m['truth_better']}, indistinguishable "
        f"{m['indistinguishable']}, unchecked {len(m['unchecked'])}; without the "
        f"indistinguishable ({w['n_cases']} cases): single {w['single_accuracy']}, "
        f"pairs {w['pair_both_found']}"
    )


#: A stand-alone app (for testing the commands before they are mounted).
app = typer.Typer(name="mismatch", no_args_is_help=True, add_completion=False)
app.command("mismatch")(mismatch_command)
app.add_typer(bench_app, name="bench")
