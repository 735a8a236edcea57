"""``liverfx diagnose``: which effect the model lacks, named from a measured record
(:mod:`liverfx.analysis.discrepancy`)."""

from __future__ import annotations

from liverfx.commands._output import guarded, say

NAME = "diagnose"
HELP = "find where the model and a record disagree, name the missing effect, add it and show the gap shrink"
EXAMPLE = ("liverfx diagnose ramp_hold.csv --scenario demos/gokgol_ramp_hold.toml --out results/diagnosis\n"
           "  liverfx diagnose narrow.csv wide.csv --scenario narrow.toml wide.toml --out results/two_widths")


def add_arguments(parser) -> None:
    from liverfx.analysis.effects import CATALOGUE

    parser.add_argument("data", nargs="+", help="the record: CSV with time_s,displacement_mm,force_N (extra columns "
                        "allowed); several records of one tissue (under tools of different widths, say) are "
                        "diagnosed together, each with its own --scenario")
    parser.add_argument("--scenario", required=True, nargs="+",
                        help="the TOML file of each record's experiment, with the base model, in the records' order")
    parser.add_argument("--out", required=True, metavar="DIR", help="write report.json, report.md and report.png here")
    parser.add_argument("--params", nargs="+", default=None, metavar="NAME",
                        help="base parameters to fit (default: the law's overall stiffness, e.g. C10_Pa)")
    parser.add_argument("--tare-N", type=float, default=None,
                        help="the load cell's offset, held at this value (default: fitted)")
    parser.add_argument("--effects", nargs="+", default=None, choices=sorted(CATALOGUE), metavar="EFFECT",
                        help=f"the catalogue effects to try (default all: {', '.join(sorted(CATALOGUE))})")
    parser.add_argument("--max-evaluations", type=int, default=60, help="model evaluations per fit")


def handle(args) -> int:
    from liverfx.analysis.data import read_record
    from liverfx.analysis.discrepancy import diagnose
    from liverfx.analysis.effects import CATALOGUE
    from liverfx.scenario import Scenario

    def compute():
        if len(args.data) != len(args.scenario):
            raise ValueError(f"{len(args.data)} records ({', '.join(args.data)}) and {len(args.scenario)} "
                             f"--scenario files ({', '.join(args.scenario)}): give one scenario per record")
        pairs = [(Scenario.from_toml(scenario), read_record(data)) for data, scenario in zip(args.data,
                                                                                            args.scenario)]
        catalogue = None if args.effects is None else {name: CATALOGUE[name] for name in args.effects}
        return diagnose(pairs, parameters=args.params, tare=args.tare_N, catalogue=catalogue,
                        max_evaluations=args.max_evaluations)

    diagnosis, code = guarded(NAME, compute, failing="the model failed during a fit")
    if diagnosis is None:
        return code
    say(diagnosis.story())
    diagnosis.write(args.out)
    say(f"report -> {args.out}/report.md, report.json, report.png")
    return 0
