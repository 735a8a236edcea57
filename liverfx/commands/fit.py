"""``liverfx fit``: model parameters from a measured record by inverse FE (:mod:`liverfx.analysis.identify`)."""

from __future__ import annotations

from liverfx.commands._output import add_output_arguments, guarded, say, write_result

NAME = "fit"
HELP = "fit model parameters to a measured record (inverse FE, with standard errors and warnings)"
EXAMPLE = ("liverfx fit indentation.csv --scenario demos/gokgol_indentation.toml --params C10_Pa C01_Pa "
           "--out results/fit")


def add_arguments(parser) -> None:
    parser.add_argument("data", help="the record: CSV with time_s,displacement_mm,force_N (extra columns allowed)")
    parser.add_argument("--scenario", required=True, help="the TOML file of the experiment that produced it")
    parser.add_argument("--params", nargs="+", required=True, metavar="NAME",
                        help="parameters to fit, by path or unique name (C10_Pa material.prony.alpha[0] ...)")
    parser.add_argument("--tare-N", type=float, default=None,
                        help="the load cell's offset, held at this value (default: fitted)")
    parser.add_argument("--starts", type=int, default=1,
                        help="starting points (the scenario's values first); under mpirun shared out over the ranks")
    parser.add_argument("--tasks", action="store_true",
                        help="with one start under mpirun: each rank holds the whole model and runs its share of "
                             "each Jacobian's finite-difference runs (faster than spreading a model of a few "
                             "thousand dofs over the ranks)")
    parser.add_argument("--max-evaluations", type=int, default=100, help="model evaluations per start")
    add_output_arguments(parser)


def handle(args) -> int:
    from liverfx.analysis.data import check_against_scenario, read_record
    from liverfx.analysis.identify import fit
    from liverfx.scenario import Scenario

    def compute():
        record = read_record(args.data)
        scenario = Scenario.from_toml(args.scenario)
        offset = check_against_scenario(record, scenario)
        import liverfx
        from mpi4py import MPI

        # several starts (or --tasks) on several ranks: each rank its own model and its share of the starts (or of
        # the finite-difference runs); otherwise the model spread over the ranks
        shared = (args.starts > 1 or args.tasks) and MPI.COMM_WORLD.size > 1
        model = liverfx.prepare(scenario, comm=MPI.COMM_SELF if shared else MPI.COMM_WORLD)
        result = fit(model, record, args.params, tare=args.tare_N, starts=args.starts,
                     max_evaluations=args.max_evaluations, tasks_comm=MPI.COMM_WORLD if shared else None)
        return record, scenario, offset, result

    computed, code = guarded(NAME, compute, failing="the model failed during the fit")
    if computed is None:
        return code
    record, scenario, offset, result = computed
    controlled = "displacement_mm" if scenario.loading.control == "displacement" else "force_N"
    say(f"{record.source}: {len(record)} rows; {controlled} follows {scenario.source}'s loading with an offset of "
        f"{offset:.4g} {'mm' if controlled == 'displacement_mm' else 'N'} (a constant offset of its reading; a "
        "record that starts in the air fits loading.onset_mm)")
    say(result.report())
    data = {**result.as_dict(), "record": record.source, "scenario": scenario.source,
            "controlled_offset": {"value": offset, "unit": "mm" if controlled == "displacement_mm" else "N"}}

    def picture(path):
        from liverfx import viz

        fitted = result.records[0]
        viz.plot_fit(fitted.time_s, fitted.measured, fitted.fitted, path, band=fitted.prediction_half_width,
                     title=f"{scenario.title or scenario.name}: fit of {', '.join(args.params)}",
                     xlabel="time (s)", ylabel=fitted.response.replace("_N", " (N)").replace("_mm", " (mm)"))

    write_result(args, data, picture)
    return 0
