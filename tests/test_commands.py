"""The ``liverfx`` subcommands: exit codes 0 / 1 / 2, one-line errors, the numbers in --json, the picture in --out."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

import liverfx
from liverfx import cli
from liverfx.analysis.data import Record, write_record
from liverfx.papers import GOKGOL_TOUGHNESS_J_M2
from liverfx.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]

COARSE_PUNCH = """title = "coarse smooth punch"
[geometry]
kind = "axisymmetric_block"
radius_mm = 30.0
height_mm = 40.0
mesh_size_mm = 5.0
refine_size_mm = 2.5
[material]
preset = "gokgol2012.animal1"
viscous = false
[tool]
kind = "smooth_punch"
radius_mm = 10.0
[loading]
control = "displacement"
time_s = [0.0, 1.0]
value = [0.0, 6.0]
steps = 12
"""


@pytest.fixture
def folder(tmp_path):
    """Rank 0's tmp_path on every rank (rank 0 writes the outputs)."""
    return Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0))


@pytest.fixture
def punch_files(folder):
    """The coarse punch's scenario and a synthetic record of it: the model on 48 steps, a 10 mN tare, 1 mN noise."""
    scenario_path = folder / "punch.toml"
    if MPI.COMM_WORLD.rank == 0:
        scenario_path.write_text(COARSE_PUNCH)
    MPI.COMM_WORLD.barrier()
    scenario = Scenario.from_toml(scenario_path)
    history = liverfx.prepare(scenario.with_changes({"loading.steps": 48})).evaluate()
    rng = np.random.default_rng(2)
    time = np.concatenate([[0.0], history.time_s])
    force = np.concatenate([[0.0], history.force_N]) + 0.01 + rng.normal(0.0, 1e-3, time.size)
    record_path = folder / "punch.csv"
    if MPI.COMM_WORLD.rank == 0:
        write_record(record_path, Record("punch.csv", time, np.concatenate([[0.0], history.displacement_mm]),
                                         force))
    MPI.COMM_WORLD.barrier()
    return scenario_path, record_path


def test_fit_prints_the_report_and_writes_the_numbers_and_the_picture(punch_files, folder, capsys):
    scenario_path, record_path = punch_files
    code = cli.main(["fit", str(record_path), "--scenario", str(scenario_path), "--params", "C10_Pa",
                     "--json", str(folder / "fit.json"), "--out", str(folder / "fit")])
    assert code == 0
    MPI.COMM_WORLD.barrier()
    data = json.loads((folder / "fit.json").read_text())
    c10 = data["parameters"]["material.C10_Pa"]
    assert c10["unit"] == "Pa" and 0 < c10["stderr"] < 0.05 * c10["value"]
    assert data["parameters"]["tare_N"]["value"] == pytest.approx(0.01, abs=3 * data["parameters"]["tare_N"]["stderr"])
    assert data["controlled_offset"]["unit"] == "mm"
    assert (folder / "fit" / "fit.png").stat().st_size > 0 and (folder / "fit" / "result.json").exists()
    if MPI.COMM_WORLD.rank == 0:
        assert "material.C10_Pa" in capsys.readouterr().out


def test_fit_with_several_starts_shares_them_over_the_ranks(punch_files, folder):
    scenario_path, record_path = punch_files
    assert cli.main(["fit", str(record_path), "--scenario", str(scenario_path), "--params", "C10_Pa", "--starts", "2",
                     "--tare-N", "0.01", "--json", str(folder / "starts.json")]) == 0
    MPI.COMM_WORLD.barrier()
    data = json.loads((folder / "starts.json").read_text())
    assert data["success"] and data["parameters"]["material.C10_Pa"]["stderr"] > 0
    # one start with --tasks: each rank the whole model (its sensitivities are direct here: nothing to share)
    assert cli.main(["fit", str(record_path), "--scenario", str(scenario_path), "--params", "C10_Pa", "--tasks",
                     "--tare-N", "0.01", "--json", str(folder / "tasks.json")]) == 0
    MPI.COMM_WORLD.barrier()
    tasks = json.loads((folder / "tasks.json").read_text())["parameters"]["material.C10_Pa"]
    assert tasks["value"] == pytest.approx(data["parameters"]["material.C10_Pa"]["value"], rel=1e-6)


def test_fit_refuses_bad_input_with_exit_code_2(punch_files, folder, capsys):
    scenario_path, record_path = punch_files
    broken = folder / "broken.csv"
    if MPI.COMM_WORLD.rank == 0:
        broken.write_text("time_s,displacement_mm,force_N\n0,0,0\n0.5,x,1\n1,6,2\n")
    MPI.COMM_WORLD.barrier()
    assert cli.main(["fit", str(broken), "--scenario", str(scenario_path), "--params", "C10_Pa"]) == 2
    assert cli.main(["fit", str(record_path), "--scenario", str(scenario_path), "--params", "C10"]) == 2
    assert cli.main(["fit", str(record_path), "--scenario", str(folder / "none.toml"), "--params", "C10_Pa"]) == 2
    if MPI.COMM_WORLD.rank == 0:
        errors = capsys.readouterr().err.strip().splitlines()
        assert len(errors) == 3
        assert "broken.csv: line 3, column 2 (displacement_mm): 'x' is not a number" in errors[0]
        assert "'C10' is not a parameter of this model" in errors[1]
        assert "none.toml: cannot read the scenario file" in errors[2]


def test_toughness_line_reproduces_gokgols_table_2_line(folder):
    diameters, toughness = zip(*sorted(GOKGOL_TOUGHNESS_J_M2.items()))
    arguments = ["toughness", "--diameters-mm", *map(str, diameters), "--toughness-J-m2", *map(str, toughness),
                 "--json", str(folder / "line.json"), "--out", str(folder / "line")]
    assert cli.main(arguments) == 0
    MPI.COMM_WORLD.barrier()
    assert (folder / "line" / "fit.png").stat().st_size > 0
    parameters = json.loads((folder / "line.json").read_text())["parameters"]
    # the printed -29.03 (the fit gives -29.025)
    assert parameters["slope_J_m2_per_mm"]["value"] == pytest.approx(-29.03, abs=0.0051)
    assert round(parameters["intercept_J_m2"]["value"], 1) == 164.0
    assert round(parameters["intercept_J_m2"]["stderr"], 1) == 10.4


def test_toughness_of_a_double_insertion_with_a_known_rupture_and_crack_area(folder, capsys):
    """Records without a force drop (the first rises straight into a constant cutting force of 0.5 N over the
    free pass): the stage and the crack area given, J is their work over the area."""
    u = np.linspace(0.0, 20.0, 401)
    free = 0.02 * u
    first = np.where(u <= 8.0, (free[160] + 0.5) * (u / 8.0) ** 2, free + 0.5)
    if MPI.COMM_WORLD.rank == 0:
        for name, force in (("first.csv", first), ("second.csv", free)):
            np.savetxt(folder / name, np.c_[u / 3.0, u, force], delimiter=",", comments="",
                       header="time_s,displacement_mm,force_N")
    MPI.COMM_WORLD.barrier()
    records = [str(folder / "first.csv"), str(folder / "second.csv"), "--diameter-mm", "2"]
    assert cli.main(["toughness", *records]) == 2
    assert cli.main(["toughness", *records, "--rupture-mm", "8", "--crack-area-mm2", "60",
                     "--json", str(folder / "double.json")]) == 0
    MPI.COMM_WORLD.barrier()
    measured = json.loads((folder / "double.json").read_text())["measured"]
    assert measured["fracture_work_N_mm"]["value"] == pytest.approx(0.5 * 12.0, rel=1e-9)
    assert measured["toughness_J_m2"]["value"] == pytest.approx(0.5 * 12.0 / 60.0 * 1e3, rel=1e-9)
    assert measured["rupture_displacement_mm"]["value"] == 8.0
    assert cli.main(["toughness", *records, "--rupture-mm", "25"]) == 2
    assert cli.main(["toughness", *records, "--rupture-mm", "8", "--stage-start", "drop-bottom"]) == 2
    # a first insertion whose rupture falls over 1 mm to the cutting force: the stage from the drop's bottom
    falling = np.where(u <= 8.0, 0.3 * u, np.where(u <= 9.0, 2.4 - 1.72 * (u - 8.0), free + 0.5))
    if MPI.COMM_WORLD.rank == 0:
        np.savetxt(folder / "falling.csv", np.c_[u / 3.0, u, falling], delimiter=",", comments="",
                   header="time_s,displacement_mm,force_N")
    MPI.COMM_WORLD.barrier()
    assert cli.main(["toughness", str(folder / "falling.csv"), str(folder / "second.csv"), "--diameter-mm", "2",
                     "--stage-start", "drop-bottom", "--json", str(folder / "bottom.json")]) == 0
    MPI.COMM_WORLD.barrier()
    bottom = json.loads((folder / "bottom.json").read_text())["measured"]
    assert bottom["rupture_displacement_mm"]["value"] == 8.0 and bottom["stage_start_mm"]["value"] == 9.0
    assert bottom["fracture_work_N_mm"]["value"] == pytest.approx(0.5 * 11.0, rel=1e-9)
    if MPI.COMM_WORLD.rank == 0:
        errors = capsys.readouterr().err.strip().splitlines()
        assert errors[0].startswith("liverfx toughness: first insertion: no rupture found")
        assert errors[1] == ("liverfx toughness: double insertion: rupture_displacement_mm must lie in the first "
                             "insertion's 0..20 mm, got 25.0")
        assert errors[2].startswith("liverfx toughness: double insertion: rupture_displacement_mm starts the stage "
                                    "where it is given; stage_start='drop_bottom'")


def test_toughness_and_friction_refuse_bad_input_with_exit_code_2(folder, capsys):
    assert cli.main(["toughness", "--diameters-mm", "2", "3"]) == 2
    assert cli.main(["toughness", str(folder / "one.csv"), "--diameter-mm", "2"]) == 2
    assert cli.main(["friction", str(folder / "none.csv"), "--needle-mass-kg", "0.087"]) == 2
    if MPI.COMM_WORLD.rank == 0:
        errors = capsys.readouterr().err.strip().splitlines()
        assert errors[0] == ("liverfx toughness: the J(d) line needs both --diameters-mm and --toughness-J-m2")
        assert "a double insertion needs two records and --diameter-mm, got 1 record(s)" in errors[1]
        assert "none.csv: cannot read the record" in errors[2]


@pytest.mark.serial
def test_python_dash_m_liverfx_is_the_command():
    done = subprocess.run([sys.executable, "-m", "liverfx", "version"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.startswith("liverfx ")
    assert all(f"{name} " in done.stdout for name in ("dolfinx", "petsc", "gmsh", "numpy")), done.stdout
    assert "git commit " in done.stdout or "not run from a git checkout" in done.stdout
    done = subprocess.run([sys.executable, "-m", "liverfx", "fit", "--help"], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0 and "example: liverfx fit" in done.stdout


def test_presets_lists_every_parameter_set_with_its_source(tmp_path, capsys):
    from liverfx.materials.presets import PRESETS, preset_parameters
    from liverfx.scenario import SHAFT_FRICTION_PRESETS

    path = Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0)) / "presets.json"  # rank 0 writes it
    assert cli.main(["presets", "--json", str(path)]) == 0
    sets = json.loads(path.read_text())
    assert sorted(sets["material"]) == PRESETS and sorted(sets["shaft_friction"]) == sorted(SHAFT_FRICTION_PRESETS)
    for name, entry in sets["material"].items():
        model, parameters, prony = preset_parameters(name)
        assert (entry["model"], entry["parameters"], entry["prony"]) == (model, parameters, prony)
        paper = "Kobayashi et al. 2009" if name.startswith("kobayashi2009") else "Gokgol et al. 2012"
        assert entry["source"].startswith(paper), entry["source"]
    assert sets["shaft_friction"]["okamura2004.bovine_liver"]["source"].startswith("Okamura et al. 2004")
    if MPI.COMM_WORLD.rank == 0:
        printed = capsys.readouterr().out
        assert all(f"  {name}: " in printed for name in [*PRESETS, *SHAFT_FRICTION_PRESETS])
    assert cli.main(["presets", "--json", str(path / "under-a-file.json")]) == 2
    if MPI.COMM_WORLD.rank == 0:
        assert f"liverfx presets: cannot write {path}/under-a-file.json" in capsys.readouterr().err


def test_mesh_writes_and_measures_a_scenarios_mesh_without_solving(tmp_path, capsys):
    from liverfx.drivers.run import build_mesh

    folder = Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0))
    scenario = ROOT / "demos" / "mooney_rivlin_flat_punch.toml"
    assert cli.main(["mesh", str(scenario), "--out", str(folder)]) == 0
    figures = json.loads((folder / "mesh.json").read_text())
    tagged = build_mesh(Scenario.from_toml(scenario))
    assert (figures["cells"], figures["vertices"]) == (tagged.info["cells"], tagged.info["vertices"])
    assert figures["cell_groups"] == {"tissue": figures["cells"]}
    assert set(figures["facet_groups"]) == {"axis", "base", "outer", "top_inner", "top_outer"}
    assert all(count > 0 for count in figures["facet_groups"].values())
    assert figures["displacement_dofs"] > 2 * figures["vertices"]  # degree 2: edge dofs too
    assert (folder / "mesh.msh").read_text().startswith("$MeshFormat")
    xdmf = (folder / "mesh.xdmf").read_text()
    assert 'Name="cell_groups"' in xdmf and 'Name="facet_groups"' in xdmf
    if MPI.COMM_WORLD.rank == 0:
        assert f"{figures['cells']} cells" in capsys.readouterr().out
    assert cli.main(["mesh", str(folder / "missing.toml")]) == 2
    assert cli.main(["mesh", str(scenario), "--out", str(folder / "mesh.msh" / "sub")]) == 2  # under a file
    if MPI.COMM_WORLD.rank == 0:
        assert "liverfx mesh: cannot write the mesh files to" in capsys.readouterr().err
    assert not [p.name for p in folder.iterdir() if p.name.startswith(".")]  # no temporary left
