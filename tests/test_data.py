"""Measured records (liverfx.analysis.data): reading, the checks with their one-line errors, scenario matching."""

from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from liverfx.analysis.data import DataError, Record, check_against_scenario, read_record, write_record
from liverfx.scenario import Scenario

DEMOS = Path(__file__).resolve().parents[1] / "demos"


@pytest.fixture
def folder(tmp_path):
    """A folder of this rank's own (every rank writes and reads its own files)."""
    path = tmp_path / f"rank{MPI.COMM_WORLD.rank}"
    path.mkdir()
    return path


def written(folder, text, name="record.csv") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


GOOD = "time_s,displacement_mm,force_N,contact_length_mm\n0,0,0.01,0\n0.5,1,0.2,0\n1.0,2,0.5,1.5\n1.5,3,0.9,2.5\n"


def test_a_good_record_reads_with_its_extra_columns(folder):
    record = read_record(written(folder, GOOD))
    assert len(record) == 4 and record.columns == ["time_s", "displacement_mm", "force_N", "contact_length_mm"]
    np.testing.assert_array_equal(record.force_N, [0.01, 0.2, 0.5, 0.9])
    np.testing.assert_array_equal(record.column("contact_length_mm"), [0, 0, 1.5, 2.5])
    np.testing.assert_allclose(record.at([0.25, 1.25]), [0.105, 0.7])
    with pytest.raises(DataError, match=r"times 0 to 2 s reach outside the record \(0 to 1.5 s\)"):
        record.at([0.0, 2.0])
    with pytest.raises(DataError, match="no column 'depth_mm'; columns: time_s, displacement_mm"):
        record.column("depth_mm")


def test_columns_may_come_in_any_order(folder):
    record = read_record(written(folder, "force_N,time_s,displacement_mm\n1,0,0\n2,1,1\n3,2,2\n"))
    np.testing.assert_array_equal(record.time_s, [0, 1, 2])
    np.testing.assert_array_equal(record.force_N, [1, 2, 3])


@pytest.mark.parametrize("text, message", [
    ("", r"record.csv: the file is empty"),
    ("time_s,displacement_mm,force_N\n", r"record.csv: line 2: no data rows after the header"),
    ("0,0,0\n1,1,1\n2,2,2\n", r"record.csv: line 1 holds numbers, not the header time_s,displacement_mm,force_N"),
    ("time_s,force_N\n0,0\n1,1\n2,2\n", r"line 1: the header 'time_s,force_N' lacks displacement_mm"),
    ("time_s,displacement_mm,force_mN\n0,0,0\n", r"line 1, column 3 \(force_mN\): liverfx reads force in N: "
                                                 r"multiply the column by 0.001 and name it force_N"),
    ("time_s,displacement_m,force_N\n0,0,0\n", r"column 2 \(displacement_m\): liverfx reads displacement in mm"),
    ("time_s,force_N,displacement_mm,force_N\n0,0,0,0\n", r"line 1: column 'force_N' appears twice"),
    ("time_s,,force_N\n0,0,0\n", r"line 1, column 2: empty column name"),
    ("time_s,displacement_mm,force_N\n0,0,0\n1,one,1\n2,2,2\n", r"line 3, column 2 \(displacement_mm\): 'one' is "
                                                                r"not a number"),
    ("time_s,displacement_mm,force_N\n0,0,0\n1,1,\n2,2,2\n", r"line 3, column 3 \(force_N\): '' is not a number"),
    ("time_s,displacement_mm,force_N\n0,0,0\n\n1,1,nan\n2,2,2\n", r"line 4, column 3 \(force_N\): nan is not a finite"),
    ("time_s,displacement_mm,force_N\n0,0,0\n1,1\n2,2,2\n", r"line 3: 2 values for the 3 columns of the header"),
    ("time_s,displacement_mm,force_N\n0,0,0\n", r"1 data row\(s\); a record needs at least 3"),
    ("time_s,displacement_mm,force_N\n0,0,0\n1,1,1\n1,2,2\n3,3,3\n", r"line 4, column 1 \(time_s\): 1 s does not follow "
                                                                      r"1 s \(time must strictly increase\)"),
    ("time_s,displacement_mm,force_N\n0,0,0\n2,1,1\n1,2,2\n", r"line 4, column 1 \(time_s\): 1 s does not follow 2 s"),
])
def test_a_malformed_record_is_one_line_naming_file_line_and_column(folder, text, message):
    with pytest.raises(DataError, match=message) as raised:
        read_record(written(folder, text))
    assert "\n" not in str(raised.value)


def test_a_missing_or_binary_file_is_a_data_error(folder):
    with pytest.raises(DataError, match="nothing.csv: cannot read the record"):
        read_record(folder / "nothing.csv")
    (folder / "binary.csv").write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(DataError, match="binary.csv: not a text"):
        read_record(folder / "binary.csv")


def test_a_long_record_round_trips_exactly_and_its_noise_is_estimated(folder):
    rng = np.random.default_rng(7)
    n = 200_000
    time = np.arange(n) * 2e-3
    force = 0.5 * np.sin(time) + rng.normal(0.0, 5e-3, n)
    record = Record("synthetic", time, 3.0 * time, force, {"contact_length_mm": np.full(n, 31.0)})
    path = folder / "long.csv"
    write_record(path, record)
    back = read_record(path)
    for name in record.columns:
        np.testing.assert_array_equal(back.column(name), record.column(name))
    assert back.noise("force_N") == pytest.approx(5e-3, rel=0.02)


def kobayashi_creep() -> Scenario:
    return Scenario.from_toml(DEMOS / "kobayashi_in_vitro_creep.toml")  # force control: 0.45 N at 18 s, to 48 s


def creep_record(offset_N=0.0, noise_N=1e-3, end_s=48.0, bump_N=0.0) -> Record:
    rng = np.random.default_rng(3)
    time = np.linspace(0.0, end_s, 2401)
    force = kobayashi_creep().loading.value_at(time) + offset_N + rng.normal(0.0, noise_N, time.size)
    force[time > 30.0] += bump_N
    return Record("creep.csv", time, 0.2 * np.sqrt(time), force)


def test_a_record_of_the_scenarios_experiment_matches_up_to_its_tare():
    assert check_against_scenario(creep_record(offset_N=0.02), kobayashi_creep()) == pytest.approx(0.02, abs=2e-4)


def test_a_synthetic_record_ends_with_its_loading_when_a_release_ends_the_run(comm):
    """A release path takes a sliver of a step after its step: at the last step it ends the run 0.25 ms past
    the loading's end (a coarse needle, 8 mm in 2 s, releasing 0.5 mm at a time); the record stops at the end."""
    from test_shaft_friction import needle

    from liverfx.analysis.data import synthetic_record
    from liverfx.model import prepare

    scenario = needle(**{"loading.time_s": [0.0, 2.0], "loading.value": [0.0, 8.0], "loading.steps": 8,
                         "geometry.mesh_size_mm": 3.0, "geometry.refine_size_mm": 0.75,
                         "fracture.increment_mm": 0.5})
    assert prepare(scenario, comm=comm).evaluate().time_s[-1] > 2.0 + 1e-4
    record, _ = synthetic_record(scenario, noise_fraction=0.01, seed=1, samples=8, comm=comm)
    assert record.time_s[-1] == 2.0 and np.all(np.diff(record.time_s) > 0)
    check_against_scenario(record, scenario)


@pytest.mark.parametrize("record, message", [
    (creep_record(end_s=60.0), r"creep.csv and .*kobayashi_in_vitro_creep.toml: the record spans 0 to 60 s, the "
                               r"scenario's \[loading\] 0 to 48 s"),
    (creep_record(bump_N=0.05), r"creep.csv and .*: the record's force_N departs from the scenario's \[loading\] "
                                r"by 0.05\d* N at 3\d.* s"),
])
def test_a_record_that_does_not_follow_its_scenario_is_refused_naming_both_files(record, message):
    with pytest.raises(DataError, match=message):
        check_against_scenario(record, kobayashi_creep())


def test_a_record_gives_its_columns_by_name_to_the_analyses(folder):
    record = read_record(written(folder, GOOD))
    np.testing.assert_array_equal(record["displacement_mm"], [0, 1, 2, 3])
    with pytest.raises(KeyError, match="no column 'depth_mm'"):
        record["depth_mm"]
