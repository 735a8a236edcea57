"""``liverfx toughness``: fracture toughness from a double insertion, or the J(d) line over needle diameters."""

from __future__ import annotations

import sys

import numpy as np

from liverfx.commands._output import add_output_arguments, say, write_result

NAME = "toughness"
HELP = "fracture toughness J from a double insertion (Gokgol 2012 eqs. 1-4), or the J(d) line"
EXAMPLE = ("liverfx toughness first.csv second.csv --diameter-mm 2   |   "
           "liverfx toughness --diameters-mm 2 3 4 5 --toughness-J-m2 110.83 70.63 45.88 22.33")


def add_arguments(parser) -> None:
    parser.add_argument("records", nargs="*", metavar="CSV",
                        help="the first and the second insertion (displacement_mm, force_N)")
    parser.add_argument("--diameter-mm", type=float, default=None, help="the needle's diameter (double insertion)")
    parser.add_argument("--rupture-mm", type=float, default=None,
                        help="where the penetration stage starts, when it is known (a simulation's first release); "
                             "otherwise the peak before the first insertion's first drop")
    parser.add_argument("--stage-start", choices=("rupture", "drop-bottom"), default="rupture",
                        help="where the penetration stage starts: Gokgol's rupture (the peak before the first "
                             "drop), or the bottom of that drop, after a rupture that ran ahead of the tip")
    parser.add_argument("--crack-area-mm2", type=float, default=None,
                        help="the crack area cut over the stage, when it is known; otherwise pi d x the travel")
    parser.add_argument("--diameters-mm", type=float, nargs="+", default=None, help="needle diameters (the line)")
    parser.add_argument("--toughness-J-m2", type=float, nargs="+", default=None, help="J for each diameter")
    add_output_arguments(parser)


def handle(args) -> int:
    from liverfx.analysis.data import DataError, read_record
    from liverfx.analysis.toughness import double_insertion_toughness, toughness_line

    line = args.diameters_mm is not None or args.toughness_J_m2 is not None
    try:
        if line:
            if args.records or args.diameter_mm is not None or args.rupture_mm is not None \
                    or args.crack_area_mm2 is not None or args.stage_start != "rupture":
                raise ValueError("give either two records with --diameter-mm (and --rupture-mm or --stage-start, "
                                 "--crack-area-mm2), "
                                 "or --diameters-mm with --toughness-J-m2, not both")
            if args.diameters_mm is None or args.toughness_J_m2 is None:
                raise ValueError("the J(d) line needs both --diameters-mm and --toughness-J-m2")
            result = toughness_line(args.diameters_mm, args.toughness_J_m2)
            pictured = "line"
        else:
            if len(args.records) != 2 or args.diameter_mm is None:
                raise ValueError(f"a double insertion needs two records and --diameter-mm, got "
                                 f"{len(args.records)} record(s)")
            first, second = (read_record(path) for path in args.records)
            result = double_insertion_toughness(first, second, diameter_mm=args.diameter_mm,
                                                rupture_displacement_mm=args.rupture_mm,
                                                crack_area_mm2=args.crack_area_mm2,
                                                stage_start=args.stage_start.replace("-", "_"))
            pictured = (first, second)
    except (DataError, ValueError) as error:
        say(f"liverfx toughness: {error}", sys.stderr)
        return 2
    say(result.report())

    def picture(path):
        from liverfx import viz

        if pictured == "line":
            d = np.asarray(args.diameters_mm, dtype=float)
            line = result.value("intercept_J_m2") + result.value("slope_J_m2_per_mm") * d
            viz.plot_fit(d, np.asarray(args.toughness_J_m2, dtype=float), line, path, label="least-squares line",
                         title=f"J(d): intercept {result.value('intercept_J_m2'):.4g} J/m^2",
                         xlabel="needle diameter (mm)", ylabel="toughness J (J/m^2)")
            return
        first, second = pictured
        stage = (result.value("stage_start_mm"), result.value("stage_end_mm"))
        viz.plot_force_depth({"first insertion": {"displacement_mm": first.displacement_mm,
                                                  "force_N": first.force_N},
                              "second insertion": {"displacement_mm": second.displacement_mm,
                                                   "force_N": second.force_N}},
                             path, title=f"J = {result.value('toughness_J_m2'):.4g} J/m^2", phases={
                                 "penetration": stage})

    write_result(args, result.as_dict(), picture)
    return 0
