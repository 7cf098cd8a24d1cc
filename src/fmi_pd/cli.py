"""The ``fmi-pd`` command line: a thin layer over the Python API.

Exit codes, by class (:mod:`fmi_pd.errors`): 0 success; 1 a check failed, a run stopped, an
FMU failed, no gain meets eq. 2 (the report is printed), or (``reproduce``) a scenario's
stated agreement with the paper does not hold; 2 bad input (the one-line message names the
file, table and key, or the variable).
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Sequence

from fmi_pd import __version__
from fmi_pd.errors import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, FmiPdError, InputError

__all__ = ["main"]


def _cmd_build(args: argparse.Namespace) -> int:
    from fmi_pd.build import build_fmu, builtin_models, is_up_to_date

    for model in args.models or builtin_models():
        fresh = not args.force and is_up_to_date(model, args.out, args.fmi_version)
        path = build_fmu(model, args.out, force=args.force, fmi_version=args.fmi_version)
        print(f"{path} {'(up to date)' if fresh else 'built'}")
    return EXIT_OK


def _cmd_info(args: argparse.Namespace) -> int:
    from fmi_pd.build import resolve_fmu
    from fmi_pd.fmi import describe_fmu

    print(describe_fmu(resolve_fmu(args.fmu)))
    return EXIT_OK


def _cmd_map(args: argparse.Namespace) -> int:
    from fmi_pd.build import resolve_fmu
    from fmi_pd.fmi import read_description
    from fmi_pd.plant.mapping import propose_mapping

    path = resolve_fmu(args.fmu)
    print(propose_mapping(read_description(path), args.fmu), end="")
    return EXIT_OK


def _cmd_design(args: argparse.Namespace) -> int:
    import json

    from fmi_pd.plots import plot_majorant
    from fmi_pd.scenario.design_step import design_scenario

    report = design_scenario(args.scenario, cache=not args.no_cache)
    if args.json:
        print(json.dumps(report.as_dict(), indent=2))
    else:
        print("\n".join(report.lines()))
    if args.plot and report.curve is not None:
        print(f"wrote {plot_majorant(report, args.plot)}", file=sys.stderr if args.json else sys.stdout)
    if report.feasible is False:  # None: no gain to design (a [stability] table only)
        print(f"fmi-pd: the design is not certified: {report.message}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _cmd_simulate(args: argparse.Namespace) -> int:
    from fmi_pd.files import output_folder
    from fmi_pd.scenario.format import load_scenario
    from fmi_pd.scenario.pipeline import ScenarioOutcome, simulate_scenario, write_outputs
    from fmi_pd.scenario.runs import RunsInterrupted

    scenario = load_scenario(args.scenario)
    out = output_folder(args.out)
    try:
        outcome = simulate_scenario(scenario, timeout=args.timeout, cache=not args.no_cache)
    except RunsInterrupted as stop:  # keep the rows so far, marked incomplete
        for run in stop.results:
            partial = ScenarioOutcome(scenario, None, run)
            for path in write_outputs(partial, out, figures=False, incomplete=True):
                print(f"wrote {path} ({len(run.result)} rows, interrupted)", file=sys.stderr)
        raise
    csv, *figures = write_outputs(outcome, out)
    run = outcome.run
    print(f"wrote {csv} ({len(run.result)} rows)")
    for figure in figures:
        print(f"wrote {figure}")
    for note in run.notes:
        print(f"note: {note}")
    for check in run.checks:
        print(check.describe())
    if run.ended:
        print(f"{run.ended}: the run ended there (its {len(run.result)} rows are in {csv})")
    if run.error:
        print(f"fmi-pd: {run.error} (the {len(run.result)} rows it computed are in {csv})",
              file=sys.stderr)
    return EXIT_OK if outcome.passed else EXIT_FAILED


def _cmd_check(args: argparse.Namespace) -> int:
    from fmi_pd.files import output_file, output_folder
    from fmi_pd.progress import Progress
    from fmi_pd.scenario.cluster import scheduler_address
    from fmi_pd.scenario.format import MAX_SAMPLES, load_scenario
    from fmi_pd.scenario.junit import write_junit
    from fmi_pd.scenario.pipeline import check_scenario, write_outputs
    from fmi_pd.scenario.runs import RunsInterrupted
    from fmi_pd.scenario.soundness import plot_box, write_table

    scenario = load_scenario(args.scenario)
    if not scenario.checks:
        raise InputError(f"{scenario.path}: no [[check]] to hold the result against")
    if not 0 <= args.samples <= MAX_SAMPLES:
        raise InputError(f"--samples: must be between 0 and {MAX_SAMPLES}, got {args.samples}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: must be >= 1, got {args.workers}")
    if args.batch_size is not None and args.batch_size < 1:
        raise InputError(f"--batch-size: must be >= 1, got {args.batch_size}")
    junit = output_file(args.junit, "--junit") if args.junit else None
    out = output_folder(args.out) if args.out else None
    scheduler = scheduler_address(args.scheduler)
    progress = Progress(f"points of {scenario.name}")
    try:
        box = check_scenario(scenario, samples=args.samples, seed=args.seed,
                             workers=args.workers, progress=progress.update,
                             timeout=args.timeout, sampler=args.sampler, scheduler=scheduler,
                             batch_size=args.batch_size, worst_run=out is not None,
                             cache=not args.no_cache)
    except RunsInterrupted as stop:
        progress.close()
        if junit is not None and stop.results:
            write_junit(scenario.name, stop.results, junit, incomplete="interrupted")
            print(f"wrote {junit} (incomplete: interrupted)", file=sys.stderr)
        raise
    progress.close()
    design = box.design
    if design is not None and design.bounds:
        print(f"design: |e| <= {design.e_bound:.4g}, |de| <= {design.de_bound:.4g} "
              f"(rho1 = {design.rho1:.4g}, a = {design.a:g}, {design.guarantee})")
    elif design is not None:
        print(f"design: no Theorem 2 bound: {design.message}")
    samples = f" + {args.samples} {args.sampler} samples (seed {args.seed})" if args.samples \
        else ""
    print(f"{scenario.name}: {len(box.runs)} points (vertices of the uncertain box{samples})")
    notes = list(dict.fromkeys(note for run in box.runs for note in run.notes))
    for note in notes[:10]:  # the FMU blocks' (the same at every point), a point's own
        print(f"  note: {note}")
    if len(notes) > 10:
        print(f"  ... and {len(notes) - 10} more notes")
    for outcome, run in box.worst_cases():
        print(f"  {outcome.describe()}; worst case at {run.parameters or 'nominal'}")
    for line in box.soundness.lines():
        print(line)
    for run in [r for r in box.runs if r.ended][:10]:
        print(f"  run at {run.parameters or 'nominal'} ended early: {run.ended}")
    stopped = [run for run in box.runs if run.error]
    for run in stopped[:10]:
        print(f"  run at {run.parameters or 'nominal'} stopped: {run.error.splitlines()[0]}")
    if len(stopped) > 10:
        print(f"  ... and {len(stopped) - 10} more runs stopped (see the table)")
    if out is not None:
        for path in (*write_table(box.soundness, out), plot_box(box.soundness,
                                                                 out / f"{scenario.name}_box.png")):
            print(f"wrote {path}")
        if box.worst is not None:
            for path in write_outputs(box.worst, out, suffix="_worst"):
                print(f"wrote {path} (the worst point's run)")
    if junit is not None:
        write_junit(scenario.name, box.runs, junit)
    return EXIT_OK if box.passed else EXIT_FAILED


def _cmd_export(args: argparse.Namespace) -> int:
    from fmi_pd.files import output_folder
    from fmi_pd.scenario.export_step import export_scenario
    from fmi_pd.scenario.format import load_scenario

    scenario = load_scenario(args.scenario)
    out = output_folder(args.out)
    controller, ssp = export_scenario(scenario, out, fmi_version=args.fmi_version,
                                      warn=lambda text: print(f"fmi-pd: warning: {text}",
                                                              file=sys.stderr))
    print(f"wrote {controller} (the controller, FMI {args.fmi_version} Co-Simulation)")
    print(f"wrote {ssp} (SSP 1.0: the loop; its master is Jacobi: [scenario] master = "
          f"\"jacobi\" reproduces it)")
    return EXIT_OK


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from fmi_pd.progress import Progress
    from fmi_pd.scenario.reproduce import paper_comparisons, reproduce

    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: must be >= 1, got {args.workers}")
    progress = Progress("scenarios")
    report, outcomes = reproduce(args.out, progress=progress.update, cache=not args.no_cache,
                                 workers=args.workers)
    progress.close()
    failed = [o.scenario.name for o in outcomes if not o.run.passed]
    disagree = [f"{c.scenario} {c.key}" for c in paper_comparisons(outcomes) if not c.holds]
    print(f"wrote {report} ({len(outcomes)} scenarios)")
    if failed:
        print(f"checks failed in: {', '.join(failed)}")
    if disagree:
        print(f"stated agreements with the paper that do not hold: {', '.join(disagree)}")
    return EXIT_FAILED if failed or disagree else EXIT_OK


def _cmd_demo(args: argparse.Namespace) -> int:
    from fmi_pd.scenario.demo import run_demo

    result = run_demo(args.out)
    for line in result.summary():
        print(line)
    return EXIT_OK if result.run.passed else EXIT_FAILED


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fmi-pd",
        description="Robust PD controllers with guaranteed tracking-error bounds, checked by "
        "co-simulating plant FMUs.")
    parser.add_argument("--version", action="version", version=f"fmi-pd {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    build = commands.add_parser("build", help="build the paper's plant FMUs from their C sources")
    build.add_argument("models", nargs="*", metavar="MODEL",
                       help="model identifiers or model folders (default: every built-in plant)")
    build.add_argument("--out", default="fmus", help="output folder (default: fmus)")
    build.add_argument("--force", action="store_true", help="rebuild even if up to date")
    build.add_argument("--fmi-version", choices=("2.0", "3.0"), default="2.0",
                       help="FMI version of the FMUs (default: 2.0); both hold ME and CS and "
                       "are named <model>.fmu, so give each version its own --out")
    build.set_defaults(run=_cmd_build)

    info = commands.add_parser("info", help="list an FMU's variables, interfaces and capabilities")
    info.add_argument("fmu", help="an .fmu file or a built-in plant name")
    info.set_defaults(run=_cmd_info)

    mapping = commands.add_parser("map", help="propose a [plant] mapping of an FMU onto eq. 1")
    mapping.add_argument("fmu", help="an .fmu file or a built-in plant name")
    mapping.set_defaults(run=_cmd_map)

    design = commands.add_parser("design", help="gain, positivity margin and Theorem 2 bounds of a scenario")
    design.add_argument("scenario", help="a scenario .toml file")
    design.add_argument("--json", action="store_true", help="print one JSON object")
    design.add_argument("--plot", metavar="FILE", help="write chi(rho) with rho1, rho2 (PNG)")
    _no_cache(design)
    design.set_defaults(run=_cmd_design)

    simulate = commands.add_parser("simulate", help="co-simulate a scenario: CSV and figures")
    simulate.add_argument("scenario", help="a scenario .toml file")
    simulate.add_argument("--out", default="results", help="output folder (default: results)")
    simulate.add_argument("--timeout", type=_seconds, default=None, metavar="SECONDS",
                          help="wall-clock limit of the run and of the design (default: the "
                          "scenario's [scenario] timeout, 600 s)")
    _no_cache(simulate)
    simulate.set_defaults(run=_cmd_simulate)

    check = commands.add_parser("check", help="simulate over the uncertain box and hold the "
                                "results against the bounds (exit 1 if one fails)")
    check.add_argument("scenario", help="a scenario .toml file")
    check.add_argument("--junit", metavar="FILE", help="write JUnit XML")
    check.add_argument("--samples", type=int, default=0,
                       help="interior points of the box besides its vertices (Monte Carlo)")
    check.add_argument("--sampler", choices=("uniform", "lhs", "sobol"), default="uniform",
                       help="how the interior points are drawn (default: uniform)")
    check.add_argument("--seed", type=int, default=0, help="seed of the interior points")
    check.add_argument("--workers", type=int, default=None,
                       help="worker processes of the local cluster (default: one per core)")
    check.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="an existing Dask scheduler, tcp://HOST:PORT (default: "
                       "$DASK_SCHEDULER_ADDRESS, else a local cluster)")
    check.add_argument("--batch-size", type=int, default=None, metavar="N",
                       help="points run in lockstep per batch (default: shared between the "
                       "workers, at most 64)")
    check.add_argument("--out", default=None, metavar="DIR",
                       help="write the per-point table (CSV, Parquet), the figure of the box "
                       "and the worst point's run here")
    check.add_argument("--timeout", type=_seconds, default=None, metavar="SECONDS",
                       help="wall-clock limit of each run and of the design (default: the "
                       "scenario's [scenario] timeout, 600 s)")
    _no_cache(check)
    check.set_defaults(run=_cmd_check)

    export = commands.add_parser("export", help="write a scenario's controller as a "
                                 "Co-Simulation FMU and its loop as an SSP 1.0 archive")
    export.add_argument("scenario", help="a scenario .toml file")
    export.add_argument("--out", default="results/export",
                        help="output folder (default: results/export): <scenario>_controller.fmu "
                        "and <scenario>.ssp")
    export.add_argument("--fmi-version", choices=("2.0", "3.0"), default="2.0",
                        help="FMI version of the controller FMU (default: 2.0; libcosim "
                        "runs FMI 2.0 only)")
    export.set_defaults(run=_cmd_export)

    reproduce = commands.add_parser("reproduce", help="run every shipped scenario, write REPORT.md")
    reproduce.add_argument("--out", default="results/reproduce", help="output folder")
    reproduce.add_argument("--workers", type=int, default=None,
                           help="scenarios designed and run at a time (default: one per core)")
    _no_cache(reproduce)
    reproduce.set_defaults(run=_cmd_reproduce)

    demo = commands.add_parser("demo", help="build the FMUs, design, co-simulate, check a bound, plot")
    demo.add_argument("--out", default="results/demo", help="output folder (default: results/demo)")
    demo.set_defaults(run=_cmd_demo)
    return parser


def _no_cache(command: argparse.ArgumentParser) -> None:
    command.add_argument("--no-cache", action="store_true",
                         help="probe the plant FMU for the design even where the probe cache "
                         "holds the results (the new results replace them)")


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text!r}")
    return value


def _one_blas_thread() -> None:
    """One BLAS thread per process, unless the user says otherwise (before numpy loads).

    fmi-pd's matrices are small (a few rows) and its parallel work runs in processes; a BLAS
    that hands each small call to a pool of threads only waits for them, on a loaded machine
    ten times longer than the call (the design's L-BFGS-B refinements).
    """
    for name in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(name, "1")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code.

    SIGINT and SIGTERM stop the command: every child process is ended, partial outputs are
    written marked incomplete, and the exit code is 130.
    """
    _one_blas_thread()
    from fmi_pd.children import terminate_on_sigterm

    args = _parser().parse_args(argv)
    terminate_on_sigterm()
    try:
        return args.run(args)
    except FmiPdError as exc:
        print(f"fmi-pd: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("fmi-pd: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
