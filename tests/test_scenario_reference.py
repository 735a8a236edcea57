"""The scenario reference (liverfx.scenario_reference, docs/scenario.md) against the reader (liverfx.scenario):
the same keys, the defaults a file without the key gets, and the committed Markdown the generated one."""

import copy
from collections.abc import Mapping
from pathlib import Path

import pytest

from liverfx import scenario as schema
from liverfx.scenario import Scenario
from liverfx.scenario_reference import KEYS, OPEN_TABLES, Rule, markdown

DOCS = Path(__file__).resolve().parents[1] / "docs" / "scenario.md"

#: The keys the reader accepts, table by table (an open table's keys are its placeholder).
ACCEPTED = {
    "": set(schema.TOP_LEVEL_STRINGS),
    "geometry": set(schema.GEOMETRY_KEYS),
    "material": set(schema.MATERIAL_KEYS) | {OPEN_TABLES["material"]},
    "material.prony": set(schema.PRONY_KEYS),
    "material.soft_inclusion": set(schema.SOFT_INCLUSION_KEYS),
    "material.options": {OPEN_TABLES["material.options"]},
    "tool": set(schema.TOOL_KEYS),
    "tool.shaft_friction": set(schema.SHAFT_FRICTION_SIGNS) | {"preset"},
    "fracture": set(schema.FRACTURE_KEYS),
    "loading": set(schema.LOADING_KEYS),
    "output": set(schema.OUTPUT_KEYS),
    "solver": set(schema.SOLVER_KEYS),
    "solver.snes": {OPEN_TABLES["solver.snes"]},
    "solver.contact": set(schema.CONTACT_KEYS),
}

NEO_HOOKEAN = {"model": "neo_hookean", "shear_modulus_Pa": 1000.0, "bulk_modulus_Pa": 1.0e5}
LOADING = {"time_s": [0.0, 1.0], "value": [0.0, 1.0]}
#: Scenarios that state only what they must, one for each ``applies`` of the reference.
EXAMPLES = {
    "block": {"geometry": {"kind": "axisymmetric_block", "radius_mm": 20.0, "height_mm": 20.0},
              "material": NEO_HOOKEAN, "tool": {"kind": "smooth_punch", "radius_mm": 4.0}, "loading": LOADING},
    "slab": {"geometry": {"kind": "plane_slab", "width_mm": 20.0, "height_mm": 10.0, "thickness_mm": 5.0},
             "material": NEO_HOOKEAN, "tool": {"kind": "smooth_punch", "radius_mm": 4.0}, "loading": LOADING},
    "needle": {"geometry": {"kind": "axisymmetric_block", "radius_mm": 20.0, "height_mm": 20.0,
                            "channel_radius_mm": 0.3},
               "material": NEO_HOOKEAN, "tool": {"kind": "needle", "diameter_mm": 2.0}, "loading": LOADING},
}
EXAMPLES[""] = EXAMPLES["block"]
EXAMPLES["crack"] = EXAMPLES["needle"]
#: Tables that are absent unless stated: their examples state their required keys.
SUBTABLE_EXAMPLES = {
    "material.soft_inclusion": ("block", {"material": {**NEO_HOOKEAN, "soft_inclusion": {
        "y_mm": 10.0, "radius_mm": 2.0, "stiffness_ratio": 0.5}}}),
    "tool.shaft_friction": ("crack", {"tool": {"kind": "needle", "diameter_mm": 2.0, "shaft_friction": {
        "C_p_N_mm": 0.01, "D_p_N_mm": 0.018, "b_p_Ns_mm2": 2e-4, "C_n_N_mm": -0.012, "D_n_N_mm": -0.018,
        "b_n_Ns_mm2": -3e-4}}}),
}


def test_the_reference_documents_every_key_the_reader_accepts_and_no_other():
    documented = {}
    for key in KEYS:
        names = documented.setdefault(key.table, set())
        assert not names & set(key.names), f"[{key.table}] {key.names} documented twice"
        names.update(key.names)
    assert documented == ACCEPTED
    # every section and sub-table is a table of its own in the reference
    assert set(schema.SECTIONS) <= set(documented)


def _read(example: str, table: str) -> Scenario:
    data = copy.deepcopy(EXAMPLES[example])
    if table in SUBTABLE_EXAMPLES:
        example, changes = SUBTABLE_EXAMPLES[table]
        data = {**copy.deepcopy(EXAMPLES[example]), **copy.deepcopy(changes)}
    return Scenario.from_dict(data)


def _spec(scenario: Scenario, table: str):
    """What the reader made of ``table``: its spec object, or a mapping."""
    if table == "tool.shaft_friction":  # its preset is kept beside the values it resolves to
        return {**scenario.tool.shaft_friction, "preset": scenario.tool.shaft_friction_preset}
    node = scenario
    for part in filter(None, table.split(".")):
        node = getattr(node, part)
    return node


@pytest.mark.parametrize("key", [k for k in KEYS if not isinstance(k.default, Rule)],
                         ids=lambda k: f"[{k.table}] {', '.join(k.names)}")
def test_a_default_given_as_a_value_is_what_a_file_without_the_key_gets(key):
    scenario = _read(key.applies, key.table)
    spec = _spec(scenario, key.table)
    for name in key.names:
        if key.table == "material" and name == "viscous":
            # a preset's Prony series is kept unless viscous = false
            with_preset = Scenario.from_dict({**EXAMPLES["block"], "material": {"preset": "gokgol2012.animal1"}})
            assert with_preset.material.prony is not None
            continue
        value = spec.get(name) if isinstance(spec, Mapping) else getattr(spec, name)
        expected = tuple(key.default) if isinstance(key.default, list) else key.default
        assert value == expected, (key.table, name, value)


def test_the_committed_markdown_is_the_generated_one():
    assert DOCS.read_text() == markdown(), "run: python -m liverfx.scenario_reference > docs/scenario.md"
