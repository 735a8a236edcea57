"""``liverfx friction``: Okamura's modified Karnopp shaft friction from a back-and-forth needle run."""

from __future__ import annotations

import sys

from liverfx.commands._output import add_output_arguments, say, write_result

NAME = "friction"
HELP = "identify Okamura's modified Karnopp friction per mm of shaft (2004, eqs. 4-10) from a friction run"
EXAMPLE = "liverfx friction sinusoid.csv --needle-mass-kg 0.087 --contact-length-mm 31 --json friction.json"


def add_arguments(parser) -> None:
    parser.add_argument("data", help="the run: CSV with time_s,displacement_mm,force_N (and contact_length_mm)")
    parser.add_argument("--needle-mass-kg", type=float, required=True, help="the moving mass (its inertia m a)")
    parser.add_argument("--contact-length-mm", type=float, default=None,
                        help="length of shaft in the tissue (default: the record's contact_length_mm column)")
    parser.add_argument("--half-band-mm-s", type=float, default=None,
                        help="speeds below this count as zero (default Okamura's 0.005)")
    add_output_arguments(parser)


def handle(args) -> int:
    from liverfx.analysis.data import DataError, read_record
    from liverfx.analysis.needle_force import fit_karnopp_friction

    options = {} if args.half_band_mm_s is None else {"half_band_mm_s": args.half_band_mm_s}
    try:
        result = fit_karnopp_friction(read_record(args.data), needle_mass_kg=args.needle_mass_kg,
                                      contact_length_mm=args.contact_length_mm, **options)
    except (DataError, ValueError) as error:
        say(f"liverfx friction: {error}", sys.stderr)
        return 2
    say(result.report())
    write_result(args, result.as_dict())
    return 0
