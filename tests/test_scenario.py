"""Scenario files: the shipped demos parse, defaults resolve as documented, and every mistake is named."""

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from liverfx.materials.presets import GOKGOL_TOUGHNESS_J_M2
from liverfx.scenario import GOKGOL_TIP_ANGLE_DEG, Scenario, ScenarioError

DEMOS = Path(__file__).resolve().parents[1] / "demos"
DEMO_FILES = sorted(DEMOS.glob("*.toml"))
SOURCE = "demos/x.toml"

NEEDLE = {
    "geometry": {"kind": "axisymmetric_block", "radius_mm": 30.0, "height_mm": 40.0},
    "material": {"preset": "gokgol2012.animal1"},
    "tool": {"kind": "needle", "diameter_mm": 2.0},
    "loading": {"time_s": [0.0, 1.0], "value": [0.0, 5.0]},
}
SLAB = {
    "geometry": {"kind": "plane_slab", "width_mm": 60.0, "height_mm": 60.0, "thickness_mm": 20.0},
    "material": {"model": "linear_elastic", "E_Pa": 3000.0, "poisson": 0.45},
    "tool": {"kind": "round_probe", "diameter_mm": 2.0},
    "loading": {"control": "force", "time_s": [0.0, 18.0, 48.0], "value": [0.0, 0.45, 0.45]},
}


def test_demo_files_are_shipped():
    names = {path.stem for path in DEMO_FILES}
    expected = {"kobayashi_in_vitro_creep", "kobayashi_in_vivo", "kobayashi_in_vivo_vena_cava",
                "gokgol_indentation", "gokgol_ramp_hold", "gokgol_needle_2mm", "gokgol_needle_3mm",
                "gokgol_needle_4mm", "gokgol_needle_5mm", "mooney_rivlin_flat_punch", "mooney_rivlin_smooth_punch"}
    assert expected <= names, sorted(expected - names)
    readme = (DEMOS / "README.md").read_text()
    for name in names:
        assert f"{name}.toml" in readme, f"demos/README.md does not list {name}.toml"


@pytest.mark.parametrize("path", DEMO_FILES, ids=lambda p: p.stem)
def test_every_demo_parses_and_round_trips(path, tmp_path):
    scenario = Scenario.from_toml(path)
    assert scenario.source == str(path)
    assert scenario.output.dir == f"results/{path.stem}"
    data = scenario.to_dict()
    json.loads(json.dumps(data))
    again = Scenario.from_dict(data, source=str(path))
    assert again == scenario
    written = tmp_path / "scenario.toml"
    written.write_text(scenario.to_toml())
    assert Scenario.from_toml(written) == scenario
    assert written.read_text().startswith(f"# {scenario.title or scenario.name}: as run, every default filled in")
    two_lines = scenario.with_changes({"title": "first line\nsecond line"})  # the header comment stays one line
    written.write_text(two_lines.to_toml())
    assert Scenario.from_toml(written) == two_lines
    law = scenario.material.build()
    assert law is not None
    if scenario.geometry.has_inclusion:
        assert scenario.material.build_inclusion() is not None


def test_kobayashi_in_vitro_protocol():
    s = Scenario.from_toml(DEMOS / "kobayashi_in_vitro_creep.toml")
    assert s.loading.control == "force" and s.loading.value_unit == "N"
    assert s.loading.value_at(9.0) == pytest.approx(0.225)           # 0.025 N/s
    assert s.loading.value_at(18.0) == pytest.approx(0.45)
    assert s.loading.value_at(40.0) == pytest.approx(0.45)           # the 30 s hold
    assert s.loading.end_time_s == pytest.approx(48.0)
    assert s.output.track_points_mm == ((0.0, 36.0),)                # 36 mm from the wall at y = 0
    assert (s.geometry.width_mm, s.geometry.height_mm, s.geometry.thickness_mm) == (60.0, 60.0, 20.0)
    assert s.geometry.mode == "plane_stress"
    assert s.material.preset == "kobayashi2009.table1b" and s.material.model == "kobayashi_fractional"
    assert not s.has_crack


def test_kobayashi_in_vivo_pair_differs_only_by_the_vena_cava():
    plain = Scenario.from_toml(DEMOS / "kobayashi_in_vivo.toml")
    cava = Scenario.from_toml(DEMOS / "kobayashi_in_vivo_vena_cava.toml")
    assert not plain.geometry.has_inclusion and cava.geometry.has_inclusion
    assert plain.loading == cava.loading and plain.tool == cava.tool
    rate = plain.loading.value_at(1.0) / 1.0
    assert rate == pytest.approx(5.0)
    inclusion = cava.material.inclusion()
    assert inclusion.parameters["E0_Pa"] == pytest.approx(cava.material.parameters["E0_Pa"] * 1e-3)
    assert inclusion.parameters["eps0"] == cava.material.parameters["eps0"]   # not a stiffness: unscaled


@pytest.mark.parametrize("diameter", [2, 3, 4, 5])
def test_gokgol_needles(diameter):
    s = Scenario.from_toml(DEMOS / f"gokgol_needle_{diameter}mm.toml")
    assert s.tool.diameter_mm == diameter
    assert s.tool.tip_angle_deg == GOKGOL_TIP_ANGLE_DEG[float(diameter)]
    assert s.fracture.toughness_J_m2 == GOKGOL_TOUGHNESS_J_M2[float(diameter)]
    assert s.tool.friction_coefficient == 0.8
    assert s.loading.value_at(1.0) == pytest.approx(3.0)             # 3 mm/s
    assert s.loading.value_at(s.loading.end_time_s) == pytest.approx(20.0)
    assert s.material.viscous


def test_gokgol_ramp_hold_and_indentation():
    ramp = Scenario.from_toml(DEMOS / "gokgol_ramp_hold.toml")
    assert ramp.loading.value_at(0.5) == pytest.approx(10.0)
    assert ramp.loading.value_at(126.0) == pytest.approx(20.0)
    assert ramp.loading.end_time_s - 1.0 == pytest.approx(125.0)
    assert np.allclose(np.diff(ramp.loading.step_times_s()), 1.0)
    indentation = Scenario.from_toml(DEMOS / "gokgol_indentation.toml")
    assert indentation.tool.diameter_mm == 6.0 and indentation.tool.kind == "round_probe"
    assert indentation.loading.value_at(10.0) == pytest.approx(5.0)  # 0.5 mm/s


def test_mooney_rivlin_cylinders():
    for name in ("mooney_rivlin_flat_punch", "mooney_rivlin_smooth_punch"):
        s = Scenario.from_toml(DEMOS / f"{name}.toml")
        assert (s.geometry.radius_mm, s.geometry.height_mm) == (30.0, 40.0)
        assert s.material.model == "mooney_rivlin_5"


# --- loading --------------------------------------------------------------------------------------------------

def test_value_at_is_piecewise_linear_and_holds_past_the_end():
    loading = Scenario.from_dict(SLAB).loading
    assert loading.value_at(0.0) == 0.0
    assert loading.value_at(4.5) == pytest.approx(0.1125)
    assert loading.value_at(33.0) == pytest.approx(0.45)
    assert loading.value_at(100.0) == pytest.approx(0.45)
    values = loading.value_at(np.array([0.0, 9.0, 18.0, 30.0]))
    assert np.allclose(values, [0.0, 0.225, 0.45, 0.45])
    data = copy.deepcopy(SLAB)
    data["loading"].update(time_s=[0.0, 1.0, 3.0], value=[0.0, 2.0, -2.0], control="displacement")
    loading = Scenario.from_dict(data).loading
    assert loading.value_at(2.0) == pytest.approx(0.0)
    assert loading.value_at(2.5) == pytest.approx(-1.0)


def test_step_times():
    data = copy.deepcopy(SLAB)
    data["loading"]["steps"] = 4
    loading = Scenario.from_dict(data).loading
    assert np.allclose(loading.step_times_s(), [12.0, 24.0, 36.0, 48.0])
    data["loading"]["max_step_s"] = 5.0
    loading = Scenario.from_dict(data).loading
    times = loading.step_times_s()
    assert loading.num_steps == 10 and len(times) == 10
    assert np.max(np.diff(np.concatenate([[0.0], times]))) <= 5.0
    assert times[-1] == 48.0
    data["loading"]["max_step_s"] = 100.0                             # never fewer than `steps`
    assert Scenario.from_dict(data).loading.num_steps == 4


# --- defaults -------------------------------------------------------------------------------------------------

def test_defaults():
    s = Scenario.from_dict(NEEDLE)
    g = s.geometry
    assert g.mode == "axisymmetric" and g.mesh_size_mm == 2.0 and g.refine_size_mm == 0.5
    assert s.tool.tip_angle_deg == 12.0 and s.tool.friction_coefficient == 0.0 and s.tool.radius_mm == 1.0
    assert s.has_crack and s.fracture.toughness_J_m2 == 110.83
    assert s.loading.control == "displacement" and s.loading.steps == 50 and s.loading.max_step_s is None
    assert s.output.dir == "results/scenario" and s.output.track_points_mm == ()
    assert s.solver.formulation == "displacement" and s.solver.degree == 2 and s.solver.quadrature_degree is None
    assert s.solver.max_cutbacks == 6
    assert s.solver.contact.penalty_scale == 100.0 and dict(s.solver.snes) == {}
    assert s.material.viscous and s.material.parameters["bulk_modulus_Pa"] > 0
    assert s.title == "" and s.name == "scenario"

    slab = Scenario.from_dict(SLAB)
    assert slab.geometry.mode == "plane_stress" and slab.fracture is None
    assert slab.geometry.x_range_mm == (-30.0, 30.0)


def test_preset_overrides_and_viscous_switch():
    data = copy.deepcopy(NEEDLE)
    data["material"].update(bulk_modulus_Pa=5.0e4, viscous=False)
    material = Scenario.from_dict(data).material
    assert material.parameters["bulk_modulus_Pa"] == 5.0e4 and material.parameters["C10_Pa"] == 417.31
    assert material.prony is None
    data["material"] = {"preset": "gokgol2012.animal1", "prony": {"alpha": [0.5], "tau_s": [2.0]}}
    material = Scenario.from_dict(data).material
    assert dict(material.prony) == {"alpha": (0.5,), "tau_s": (2.0,)}
    assert type(material.build()).__name__ == "Prony"


def test_structured_slab_and_fracture_switch():
    data = copy.deepcopy(SLAB)
    data["geometry"].update(structured=True, mesh_size_mm=6.0)
    assert Scenario.from_dict(data).geometry.refine_size_mm is None
    data["geometry"] = {**SLAB["geometry"], "coarse": True, "half": True}
    geometry = Scenario.from_dict(data).geometry
    assert geometry.coarse and geometry.mesh_size_mm == 6.0 and geometry.x_range_mm == (0.0, 30.0)
    block = copy.deepcopy(NEEDLE)
    block["geometry"].update(channel_radius_mm=0.1, refine_depth_mm=25.0, refine_band_mm=1.0)
    geometry = Scenario.from_dict(block).geometry
    assert geometry.x_range_mm == (0.1, 30.0) and geometry.refine_depth_mm == 25.0
    assert Scenario.from_dict(Scenario.from_dict(block).to_dict()) == Scenario.from_dict(block)
    data = copy.deepcopy(NEEDLE)
    data["tool"].update(diameter_mm=1.47, tip_angle_deg=20.0)
    data["fracture"] = {"enabled": False}
    s = Scenario.from_dict(data)
    assert not s.has_crack and s.fracture.toughness_J_m2 is None


def test_file_errors_name_the_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[geometry]\nkind = "plane_slab"\nwidth_mm = 60\n[loading\n')
    with pytest.raises(ScenarioError, match=r"bad\.toml: not valid TOML"):
        Scenario.from_toml(path)
    text = (DEMOS / "gokgol_indentation.toml").read_text().replace("time_s = [0.0, 40.0]",
                                                                 "time_s = [0, 2, 1]")
    text = text.replace("value = [0.0, 20.0]", "value = [0.0, 10.0, 20.0]")
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        Scenario.from_toml(path)
    assert str(info.value) == f"{path}: [loading] time_s must increase, got [0, 2, 1]"
    with pytest.raises(ScenarioError, match="cannot read"):
        Scenario.from_toml(tmp_path / "missing.toml")


# --- validation: each error names the file, the key path and the value ----------------------------------------

def _set(section, key, value, base=NEEDLE):
    data = copy.deepcopy(base)
    if section is None:
        data[key] = value
    elif "." in section:
        outer, inner = section.split(".")
        data.setdefault(outer, {}).setdefault(inner, {})[key] = value
    else:
        data.setdefault(section, {})[key] = value
    return data


def _drop(section, key, base=NEEDLE):
    data = copy.deepcopy(base)
    del data[section][key]
    return data


CASES = [
    # (id, data, substrings the message must contain)
    ("unknown section", _set(None, "geomtry", {"kind": "x"}), ["[geomtry]", "did you mean [geometry]"]),
    ("unknown key", _set("tool", "radius", 3.0), ["[tool] radius", "did you mean radius_mm", "got 3.0"]),
    ("wrong type", _set("geometry", "height_mm", "40"), ["[geometry] height_mm", "number", "got '40'"]),
    ("out of range", _set("geometry", "mesh_size_mm", -1.0), ["[geometry] mesh_size_mm", ">", "got -1.0"]),
    ("mesh too coarse", _set("geometry", "mesh_size_mm", 25.0), ["[geometry] mesh_size_mm", "got 25.0"]),
    ("refine above mesh", _set("geometry", "refine_size_mm", 3.0), ["[geometry] refine_size_mm", "got 3.0"]),
    ("bad kind", _set("geometry", "kind", "cube"), ["[geometry] kind", "plane_slab", "got 'cube'"]),
    ("mode of block", _set("geometry", "mode", "plane_stress"), ["[geometry] mode", "got 'plane_stress'"]),
    ("slab key on block", _set("geometry", "width_mm", 60.0), ["[geometry] width_mm", "plane_slab", "got 60.0"]),
    ("block key on slab", _set("geometry", "radius_mm", 30.0, SLAB), ["[geometry] radius_mm", "got 30.0"]),
    ("missing thickness", _drop("geometry", "thickness_mm", SLAB), ["[geometry] thickness_mm", "required"]),
    ("structured misfit", _set("geometry", "structured", True, _set("geometry", "mesh_size_mm", 7.0, SLAB)),
     ["[geometry] mesh_size_mm", "whole squares", "got 7.0"]),
    ("structured odd columns", _set("geometry", "structured", True, _set("geometry", "mesh_size_mm", 20.0, SLAB)),
     ["[geometry] mesh_size_mm", "even number of columns", "got 20.0"]),
    ("refine on a grid", _set("geometry", "refine_size_mm", 1.0, _set("geometry", "coarse", True, SLAB)),
     ["[geometry] refine_size_mm", "coarse = true", "got 1.0"]),
    ("coarse and mesh size", _set("geometry", "mesh_size_mm", 3.0, _set("geometry", "coarse", True, SLAB)),
     ["[geometry] mesh_size_mm", "fixed by coarse", "got 3.0"]),
    ("coarse and structured", _set("geometry", "structured", True, _set("geometry", "coarse", True, SLAB)),
     ["[geometry] structured", "coarse", "got True"]),
    ("refine deeper than the block", _set("geometry", "refine_depth_mm", 50.0),
     ["[geometry] refine_depth_mm", "<= 40", "got 50.0"]),
    ("side condition", _set("geometry", "side_condition", "clamped"),
     ["[geometry] side_condition", "free, roller", "got 'clamped'"]),
    ("channel on a slab", _set("geometry", "channel_radius_mm", 0.1, SLAB),
     ["[geometry] channel_radius_mm", "axisymmetric_block", "got 0.1"]),
    ("channel too wide", _set("geometry", "channel_radius_mm", 30.0), ["[geometry] channel_radius_mm", "got 30.0"]),
    ("tool inside the channel", _set("geometry", "channel_radius_mm", 1.0),
     ["[tool] diameter_mm", "channel", "got 2.0"]),
    ("half slab track point", _set("output", "track_points_mm", [[-5.0, 30.0]], _set("geometry", "half", True, SLAB)),
     ["[output] track_points_mm[0]", "x in [0, 30]", "got [-5.0, 30.0]"]),
    ("half an inclusion", _set("geometry", "inclusion_center_mm", [0.0, 30.0], SLAB),
     ["[geometry] inclusion_center_mm", "inclusion_semi_axes_mm", "got [0.0, 30.0]"]),
    ("inclusion outside", _set("geometry", "inclusion_semi_axes_mm", [10.0, 5.0],
                               _set("geometry", "inclusion_center_mm", [25.0, 30.0], SLAB)),
     ["[geometry] inclusion_center_mm", "outside", "got [25.0, 30.0]"]),
    ("ratio without inclusion", _set("material", "inclusion_stiffness_ratio", 0.01, SLAB),
     ["[material] inclusion_stiffness_ratio", "no inclusion", "got 0.01"]),
    ("unknown preset", _set("material", "preset", "gokgol2012.animal9"),
     ["[material] preset", "did you mean gokgol2012.animal", "got 'gokgol2012.animal9'"]),
    ("preset contradicts model", _set("material", "model", "neo_hookean"),
     ["[material] model", "mooney_rivlin_5", "got 'neo_hookean'"]),
    ("no model", _drop("material", "preset"), ["[material] model", "required"]),
    ("misspelt parameter", _set("material", "C10", 400.0), ["[material] C10", "did you mean C10_Pa", "got 400.0"]),
    ("parameter type", _set("material", "C10_Pa", "400"), ["[material] C10_Pa", "number", "got '400'"]),
    ("parameter range", _set("material", "E_Pa", -5.0, SLAB), ["[material] E_Pa", "(0, inf]", "got -5.0"]),
    ("missing parameter", _drop("material", "E_Pa", SLAB), ["[material] E_Pa", "required"]),
    ("cross-parameter check", _set("material", "C01_Pa", -417.31), ["[material]", "C10_Pa + C01_Pa", "-417.31"]),
    ("prony sum", _set("material.prony", "tau_s", [1.0, 2.0], _set("material.prony", "alpha", [0.6, 0.5])),
     ["[material.prony]", "sum(alpha)", "got {'alpha': [0.6, 0.5]"]),
    ("prony lengths", _set("material.prony", "tau_s", [1.0], _set("material.prony", "alpha", [0.2, 0.3])),
     ["[material.prony] tau_s", "as many values as alpha", "got [1.0]"]),
    ("prony key", _set("material.prony", "beta", [0.2], _set("material.prony", "alpha", [0.2])),
     ["[material.prony]", "beta", "got [0.2]"]),
    ("prony on fractional", _set("material", "prony", {"alpha": [0.2], "tau_s": [1.0]},
                                 _set("material", "preset", "kobayashi2009.table1a")),
     ["[material.prony]", "kobayashi_fractional", "0.2"]),
    ("viscous without preset", _set("material", "viscous", False, SLAB), ["[material] viscous", "got False"]),
    ("unknown law option", _set("material.options", "smoothing", 2.0), ["[material.options] smoothing", "2.0"]),
    ("bad law option value", _set("material.options", "volumetric", "cubic"), ["[material.options] volumetric", "got 'cubic'"]),
    ("needle without diameter", _drop("tool", "diameter_mm"), ["[tool]", "needle needs diameter_mm"]),
    ("radius and diameter", _set("tool", "radius_mm", 1.0), ["[tool] diameter_mm", "both", "got 2.0"]),
    ("tool too wide", _set("tool", "diameter_mm", 60.0), ["[tool] diameter_mm", "as wide", "got 60.0"]),
    ("tip angle unknown", _set("tool", "diameter_mm", 1.5), ["[tool] tip_angle_deg", "1.5 mm", "required"]),
    ("tip angle range", _set("tool", "tip_angle_deg", 190.0), ["[tool] tip_angle_deg", "< 180", "got 190.0"]),
    ("tip angle on probe", _set("tool", "tip_angle_deg", 20.0, SLAB), ["[tool] tip_angle_deg", "got 20.0"]),
    ("tip radius on a probe", _set("tool", "tip_radius_mm", 0.1, SLAB),
     ["[tool] tip_radius_mm", "needles only", "got 0.1"]),
    ("tip radius as wide as the needle", _set("tool", "tip_radius_mm", 1.0),
     ["[tool] tip_radius_mm", "< 1", "got 1.0"]),
    ("negative friction", _set("tool", "friction_coefficient", -0.1), ["[tool] friction_coefficient", "-0.1"]),
    ("friction on a punch", _set("tool", "friction_coefficient", 0.5, _set("tool", "kind", "flat_punch")),
     ["[tool] friction_coefficient", "bonded", "got 0.5"]),
    ("fracture on a probe", _set("fracture", "toughness_J_m2", 100.0, SLAB),
     ["[fracture]", "needles only", "round_probe", "100.0"]),
    ("toughness not in Table 2", _set("tool", "tip_angle_deg", 20.0, _set("tool", "diameter_mm", 1.5)),
     ["[fracture] toughness_J_m2", "1.5 mm", "required"]),
    ("toughness range", _set("fracture", "toughness_J_m2", 0.0), ["[fracture] toughness_J_m2", "got 0.0"]),
    ("toughness while disabled", _set("fracture", "toughness_J_m2", 90.0, _set("fracture", "enabled", False)),
     ["[fracture] toughness_J_m2", "enabled = false", "got 90.0"]),
    ("release substeps", _set("fracture", "release_substeps", 0), ["[fracture] release_substeps", ">= 1", "got 0"]),
    ("release ratio step", _set("fracture", "release_ratio_step", 0.0),
     ["[fracture] release_ratio_step", "> 0", "got 0.0"]),
    ("release substeps while disabled", _set("fracture", "release_substeps", 8, _set("fracture", "enabled", False)),
     ["[fracture] release_substeps", "enabled = false", "got 8"]),
    ("precut range", _set("fracture", "precut_mm", -1.0), ["[fracture] precut_mm", ">= 0", "got -1.0"]),
    ("precut while disabled", _set("fracture", "precut_mm", 2.0, _set("fracture", "enabled", False)),
     ["[fracture] precut_mm", "enabled = false", "got 2.0"]),
    ("enabled type", _set("fracture", "enabled", "yes"), ["[fracture] enabled", "got 'yes'"]),
    ("time not increasing", _set("loading", "value", [0, 1, 2], _set("loading", "time_s", [0, 2, 1])),
     ["[loading] time_s must increase, got [0, 2, 1]"]),
    ("time not from 0", _set("loading", "time_s", [1.0, 2.0]), ["[loading] time_s", "start at 0", "got [1.0, 2.0]"]),
    ("one breakpoint", _set("loading", "time_s", [0.0]), ["[loading] time_s", "at least 2", "got [0.0]"]),
    ("lengths differ", _set("loading", "value", [0.0, 1.0, 2.0]),
     ["[loading] value", "as many values as time_s", "got [0.0, 1.0, 2.0]"]),
    ("value not from 0", _set("loading", "value", [1.0, 2.0]), ["[loading] value", "start at 0", "got [1.0, 2.0]"]),
    ("through the block", _set("loading", "value", [0.0, 45.0]), ["[loading] value", "height", "got [0.0, 45.0]"]),
    ("bad control", _set("loading", "control", "velocity"), ["[loading] control", "got 'velocity'"]),
    ("steps zero", _set("loading", "steps", 0), ["[loading] steps", ">= 1", "got 0"]),
    ("steps float", _set("loading", "steps", 2.5), ["[loading] steps", "integer", "got 2.5"]),
    ("max step", _set("loading", "max_step_s", 0.0), ["[loading] max_step_s", "got 0.0"]),
    ("nan value", _set("loading", "value", [0.0, float("nan")]), ["[loading] value", "finite", "nan"]),
    ("track point outside", _set("output", "track_points_mm", [[0.0, 99.0]]),
     ["[output] track_points_mm[0]", "outside", "got [0.0, 99.0]"]),
    ("track point shape", _set("output", "track_points_mm", [[0.0, 1.0, 2.0]]),
     ["[output] track_points_mm", "pairs", "got [[0.0, 1.0, 2.0]]"]),
    ("output key", _set("output", "directory", "out"), ["[output] directory", "did you mean dir", "got 'out'"]),
    ("formulation", _set("solver", "formulation", "hybrid"), ["[solver] formulation", "got 'hybrid'"]),
    ("fallback line search", _set("solver", "fallback_line_search", "newton"),
     ["[solver] fallback_line_search", "cp", "got 'newton'"]),
    ("mixed needs a split", _set("solver", "formulation", "mixed"),
     ["[solver] formulation", "Prony", "got 'mixed'"]),
    ("mixed degree", _set("solver", "degree", 1, _set("solver", "formulation", "mixed")),
     ["[solver] degree", "Taylor-Hood", "got 1"]),
    ("mixed with a log barrier", _set("material.options", "volumetric", "log_barrier", _set(
        "material", "viscous", False, _set("solver", "formulation", "mixed"))),
     ["[material.options] volumetric", "quadratic", "got 'log_barrier'"]),
    ("snes dash", _set("solver.snes", "-snes_rtol", 1e-8), ["[solver.snes] -snes_rtol", "leading '-'", "1e-08"]),
    ("snes value", _set("solver.snes", "snes_rtol", [1e-8]), ["[solver.snes] snes_rtol", "got [1e-08]"]),
    ("contact key", _set("solver.contact", "penalty", 10.0), ["[solver.contact] penalty", "penalty_scale", "10.0"]),
    ("contact range", _set("solver.contact", "penalty_scale", -1.0), ["[solver.contact] penalty_scale", "-1.0"]),
    ("title type", _set(None, "title", 3), ["title", "string", "got 3"]),
    ("missing section", {k: v for k, v in NEEDLE.items() if k != "loading"}, ["[loading]", "missing"]),
]


@pytest.mark.parametrize("data, expected", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_validation_errors_name_file_key_and_value(data, expected):
    with pytest.raises(ScenarioError) as info:
        Scenario.from_dict(data, source=SOURCE)
    message = str(info.value)
    assert message.startswith(f"{SOURCE}: "), message
    for text in expected:
        assert text in message, f"{text!r} not in {message!r}"


def test_base_cases_are_valid():
    """The cases above fail because of their one change, not because the bases are invalid."""
    Scenario.from_dict(NEEDLE, source=SOURCE)
    Scenario.from_dict(SLAB, source=SOURCE)


def test_channel_energy_fraction_and_penalty_smoothing_keys():
    from liverfx.fracture import channel_opening_energy_N, J_M2_TO_N_MM

    path = Path(__file__).parents[1] / "liverfx" / "demos" / "insertion_node_release.toml"
    s = Scenario.from_toml(path)
    r0 = s.geometry.channel_radius_mm
    stored = channel_opening_energy_N(s.material.build(), r0, s.tool.radius_mm)
    assert stored == pytest.approx(0.05 * s.fracture.toughness_J_m2 * J_M2_TO_N_MM * np.pi * s.tool.diameter_mm,
                                   rel=1e-6)
    assert "channel_radius_mm" not in s.to_dict()["geometry"] and Scenario.from_dict(s.to_dict()) == s
    smoothed = s.with_changes({"solver.contact.penalty_smoothing_mm": 0.02})
    assert smoothed.solver.contact.penalty_smoothing_mm == 0.02
    augmented = smoothed.with_changes({"solver.contact.augmentations": 10})  # 0.02 = twice the tolerance
    assert augmented.solver.contact.augmentations == 10
    with pytest.raises(ScenarioError, match=r"\[solver.contact\] penalty_smoothing_mm must be at most twice "
                                            r"penetration_tolerance_mm \(0.005 mm\).*got 0.02"):
        augmented.with_changes({"solver.contact.penetration_tolerance_mm": 0.005})
    with pytest.raises(ScenarioError, match=r"\[fracture\] channel_energy_fraction and \[geometry\] channel_radius_mm"):
        s.with_changes({"geometry.channel_radius_mm": 0.3})
    with pytest.raises(ScenarioError, match=r"\[fracture\] channel_energy_fraction must be < 1"):
        s.with_changes({"fracture.channel_energy_fraction": 1.0})
    slab = Scenario.from_toml(Path(__file__).parents[1] / "demos" / "kobayashi_in_vitro_creep.toml")
    with pytest.raises(ScenarioError, match=r"\[fracture\] applies to needles only"):
        slab.with_changes({"fracture.channel_energy_fraction": 0.05})


# --- the specs check themselves -------------------------------------------------------------------------------

MR_PARAMETERS = Scenario.from_dict(NEEDLE).material.parameters

#: (id, section, the spec's field changes, the same change to the file): a spec constructed with a bad value raises
#: the message the file gives, but for the file's name.
SPEC_CASES = [
    ("mesh size", "geometry", {"mesh_size_mm": -1.0}, {"geometry.mesh_size_mm": -1.0}),
    ("refine depth", "geometry", {"refine_depth_mm": 50.0}, {"geometry.refine_depth_mm": 50.0}),
    ("side condition", "geometry", {"side_condition": "clamped"}, {"geometry.side_condition": "clamped"}),
    ("cross-parameter", "material", {"parameters": {**MR_PARAMETERS, "C01_Pa": -417.31}},
     {"material.C01_Pa": -417.31}),
    ("parameter range", "material", {"parameters": {**MR_PARAMETERS, "bulk_modulus_Pa": -1.0}},
     {"material.bulk_modulus_Pa": -1.0}),
    ("prony sum", "material", {"prony": {"alpha": (0.6, 0.5), "tau_s": (1.0, 2.0)}},
     {"material.prony.alpha": [0.6, 0.5], "material.prony.tau_s": [1.0, 2.0]}),
    ("law option", "material", {"options": {"volumetric": "cubic"}}, {"material.options.volumetric": "cubic"}),
    ("tip angle", "tool", {"tip_angle_deg": 190.0}, {"tool.tip_angle_deg": 190.0}),
    ("friction", "tool", {"friction_coefficient": -0.1}, {"tool.friction_coefficient": -0.1}),
    ("release substeps", "fracture", {"release_substeps": 0}, {"fracture.release_substeps": 0}),
    ("toughness", "fracture", {"toughness_J_m2": 0.0}, {"fracture.toughness_J_m2": 0.0}),
    ("time", "loading", {"time_s": (0.0, 2.0, 1.0), "value": (0.0, 1.0, 2.0)},
     {"loading.time_s": [0.0, 2.0, 1.0], "loading.value": [0.0, 1.0, 2.0]}),
    ("steps", "loading", {"steps": 0}, {"loading.steps": 0}),
    ("output dir", "output", {"dir": ""}, {"output.dir": ""}),
    ("formulation", "solver", {"formulation": "hybrid"}, {"solver.formulation": "hybrid"}),
    ("fallback line search", "solver", {"fallback_line_search": "none "}, {"solver.fallback_line_search": "none "}),
    ("snes", "solver", {"snes": {"-snes_rtol": 1e-8}}, {"solver.snes": {"-snes_rtol": 1e-8}}),
    ("contact", "solver.contact", {"penalty_scale": -1.0}, {"solver.contact.penalty_scale": -1.0}),
]


@pytest.mark.parametrize("section, spec_changes, file_changes", [c[1:] for c in SPEC_CASES],
                         ids=[c[0] for c in SPEC_CASES])
def test_a_spec_constructed_with_a_bad_value_raises_the_files_message(section, spec_changes, file_changes):
    import dataclasses
    import types

    scenario = Scenario.from_dict(NEEDLE, source=SOURCE)
    spec = scenario
    for name in section.split("."):
        spec = getattr(spec, name)
    values = {k: types.MappingProxyType(v) if isinstance(v, dict) else v for k, v in spec_changes.items()}
    with pytest.raises(ScenarioError) as direct:
        dataclasses.replace(spec, **values)
    with pytest.raises(ScenarioError) as read:
        scenario.with_changes(file_changes)
    assert str(read.value) == f"{SOURCE}: {direct.value}"


def test_a_scenario_checks_its_sections_against_each_other():
    import dataclasses

    scenario = Scenario.from_dict(NEEDLE, source=SOURCE)
    with pytest.raises(ScenarioError, match=r"^demos/x\.toml: \[tool\] radius_mm makes the tool \(radius 30 mm\) as "
                       r"wide as the geometry .*, got 30\.0$"):
        dataclasses.replace(scenario, tool=dataclasses.replace(scenario.tool, radius_mm=30.0))
    with pytest.raises(ScenarioError, match=r"\[loading\] value reaches 45 mm, through the whole height 40 mm"):
        dataclasses.replace(scenario, loading=dataclasses.replace(scenario.loading, value=(0.0, 45.0)))
    slab = Scenario.from_dict(SLAB, source=SOURCE)
    with pytest.raises(ScenarioError, match=r"\[fracture\] applies to needles only, not \[tool\] kind = 'round_probe'"):
        dataclasses.replace(slab, fracture=scenario.fracture)


def test_reading_every_shipped_scenario_builds_no_law(monkeypatch):
    """The scenario is plain data: it checks a file with the laws' declarations and checks on numbers (and
    derives a channel radius from the law's closed forms on numbers), never with a law object."""
    from liverfx.materials import presets
    from liverfx.materials.base import ParametrisedMaterial
    from liverfx.materials.prony import Prony

    def refuse(self, *args, **kwargs):
        raise AssertionError(f"a scenario built a law: {type(self).__name__}")

    for law_class in (ParametrisedMaterial, Prony, *presets.MODELS.values()):
        monkeypatch.setattr(law_class, "__init__", refuse)
    insertion = Path(__file__).resolve().parents[1] / "liverfx" / "demos" / "insertion.toml"
    for path in [*DEMO_FILES, insertion, insertion.with_name("insertion_node_release.toml")]:
        scenario = Scenario.from_toml(path)
        assert Scenario.from_dict(scenario.to_dict(), source=str(path)) == scenario
        scenario.material.inclusion()
    changed = Scenario.from_toml(insertion).with_changes({"fracture.toughness_J_m2": 50.0, "material.C10_Pa": 300.0})
    assert changed.geometry.channel_radius_mm > 0.0
    with pytest.raises(AssertionError, match="built a law"):  # the guard is in place
        changed.material.build()


def test_a_section_given_whole_replaces_it():
    scenario = Scenario.from_dict(NEEDLE, source=SOURCE)
    elastic = scenario.with_changes({"material": {"model": "linear_elastic", "E_Pa": 3000.0, "poisson": 0.45}})
    assert elastic.material.model == "linear_elastic"
    assert dict(elastic.material.parameters) == {"E_Pa": 3000.0, "poisson": 0.45}
    assert elastic.tool == scenario.tool
    with pytest.raises(ScenarioError, match=r"\[material\] C10_Pa is not a parameter of model 'linear_elastic'"):
        scenario.with_changes({"material": {"model": "linear_elastic", "C10_Pa": 3000.0}})
