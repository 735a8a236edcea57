"""``liverfx presets``: the parameter sets from the papers that scenarios can name, with their sources."""

from __future__ import annotations

import sys

NAME = "presets"
HELP = "list the papers' parameter sets a scenario can name ([material] preset, [tool.shaft_friction] preset)"
EXAMPLE = "liverfx presets --json presets.json"


def add_arguments(parser) -> None:
    parser.add_argument("--json", default=None, metavar="FILE", help="also write the sets as JSON to FILE")


def catalogue() -> dict:
    """{"material": {name: {model, parameters, prony, source}}, "shaft_friction": {name: {parameters, source}}}"""
    from liverfx.materials.presets import PRESETS, SOURCES, preset_parameters
    from liverfx.scenario import SHAFT_FRICTION_PRESETS, SHAFT_FRICTION_SOURCES

    material = {}
    for name in PRESETS:
        model, parameters, prony = preset_parameters(name)
        material[name] = {"model": model, "parameters": parameters, "prony": prony, "source": SOURCES[name]}
    shaft = {name: {"parameters": dict(values), "source": SHAFT_FRICTION_SOURCES[name]}
             for name, values in SHAFT_FRICTION_PRESETS.items()}
    return {"material": material, "shaft_friction": shaft}


def handle(args) -> int:
    from pathlib import Path

    from liverfx.commands._output import say
    from liverfx.io import write_json

    sets = catalogue()
    say("[material] preset = ...")
    for name, entry in sets["material"].items():
        values = ", ".join(f"{key} {value:g}" for key, value in entry["parameters"].items())
        prony = entry["prony"]
        arms = "" if prony is None else "; Prony alpha " + ", ".join(f"{a:g}" for a in prony["alpha"]) + \
            ", tau_s " + ", ".join(f"{t:g}" for t in prony["tau_s"]) + " (viscous = false leaves them out)"
        say(f"  {name}: {entry['model']}: {values}{arms}\n      source: {entry['source']}")
    say("[tool.shaft_friction] preset = ...")
    for name, entry in sets["shaft_friction"].items():
        values = ", ".join(f"{key} {value:g}" for key, value in entry["parameters"].items())
        say(f"  {name}: {values}\n      source: {entry['source']}")
    if args.json is not None:
        try:
            write_json(Path(args.json), sets)
        except (OSError, RuntimeError) as error:  # RuntimeError on the ranks that did not write
            say(f"liverfx presets: cannot write {args.json}: {error}", sys.stderr)
            return 2
        say(f"numbers -> {args.json}")
    return 0
