"""Bad input never gives a traceback: generated broken scenario files and measured records.

Each example starts from a shipped scenario file (or a valid record) and breaks it: a key deleted, a key added
or misspelt, a value of the wrong type or out of range, the TOML (or CSV) text itself corrupted. Reading it
must give either a valid scenario (record) or a ScenarioError (DataError) of one line that names the file and,
for a broken key, that key; ``liverfx run`` then exits with 2. Serial: ranks would draw different examples.
"""

import copy
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from liverfx.analysis.data import DataError, read_record
from liverfx.scenario import Scenario, ScenarioError

pytestmark = pytest.mark.serial

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted((ROOT / "demos").glob("*.toml")) + sorted((ROOT / "liverfx" / "demos").glob("*.toml"))
#: 1,000 broken scenario files and 1,000 broken records per run of the suite (the examples are drawn anew each
#: run; a failure prints the example that broke the rule)
EXAMPLES = 1000
SETTINGS = settings(max_examples=EXAMPLES, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

WRONG_VALUES = st.sampled_from([
    "abc", "", True, -1.0, 0.0, -1, 0, 1e308, -1e308, math.nan, math.inf, [], [1.0, "x"], {}, {"a": 1},
    [[1.0, 2.0], [3.0]], 12345678901234567890, "1.0", [math.nan, 1.0],
])


def _paths(data, prefix=()):
    """Every key path of a nested table, tables and leaves alike."""
    for key, value in data.items():
        yield prefix + (key,)
        if isinstance(value, dict):
            yield from _paths(value, prefix + (key,))


def _parent(data, path):
    for key in path[:-1]:
        data = data[key]
    return data


@st.composite
def broken_scenarios(draw):
    """(the file's text, the key path the break touched or None for a text corruption)."""
    source = draw(st.sampled_from(SHIPPED))
    text = source.read_text()
    data = tomllib.loads(text)
    kind = draw(st.sampled_from(["delete", "add", "misspell", "value", "value", "text"]))
    if kind == "text":
        position = draw(st.integers(0, max(0, len(text) - 1)))
        junk = draw(st.sampled_from(["[", "]", "=", '"', "{", ",", "\n[x", "= =", "\x00", "#", "\n", "\\u12"]))
        cut = draw(st.integers(0, 3))
        return text[:position] + junk + text[position + cut:], None
    paths = list(_paths(data))
    path = draw(st.sampled_from(paths))
    table = _parent(data, path)
    if kind == "delete":
        del table[path[-1]]
    elif kind == "add":
        name = draw(st.sampled_from(["colour", "mesh_size", "C10", "diameter", "steps_", "speed_mm_s", "zz"]))
        table[name] = draw(WRONG_VALUES | st.floats(allow_nan=False))
        path = path[:-1] + (name,)
    elif kind == "misspell":
        key = path[-1]
        i = draw(st.integers(0, max(0, len(key) - 1)))
        wrong = key[:i] + draw(st.sampled_from(["x", "", "_", "m"])) + key[i + 1:]
        if wrong == key or wrong in table or not wrong:
            wrong = key + "_x"
        table[wrong] = table.pop(key)
        path = path[:-1] + (wrong,)
    else:
        table[path[-1]] = draw(WRONG_VALUES)
    return _toml(data), path


def _toml(data) -> str:
    import tomli_w

    return tomli_w.dumps(data)


def _one_line_naming(error: Exception, *names: str) -> str:
    message = str(error)
    assert "\n" not in message, message
    for name in names:
        assert name in message, (name, message)
    return message


@SETTINGS
@given(case=broken_scenarios())
def test_a_broken_scenario_file_is_a_scenario_or_one_line_naming_the_file_and_key(case, tmp_path):
    text, path = case
    file = tmp_path / "broken.toml"
    file.write_text(text, encoding="utf-8")
    try:
        Scenario.from_toml(file)
    except ScenarioError as error:
        message = _one_line_naming(error, str(file))
        if path is not None:  # the key, or the table the check of a deleted or changed key belongs to
            assert any(part in message for part in path), (path, message)
    # anything else propagates: a traceback is the failure this test looks for


def test_a_broken_scenario_stops_liverfx_run_with_exit_code_2(tmp_path, capsys):
    from liverfx import cli

    data = tomllib.loads((ROOT / "demos" / "gokgol_needle_2mm.toml").read_text())
    data["tool"]["diameter"] = data["tool"].pop("diameter_mm")
    file = tmp_path / "typo.toml"
    file.write_text(_toml(data))
    assert cli.main(["run", str(file), "--out", str(tmp_path / "out")]) == 2
    printed = capsys.readouterr().err.strip()
    assert "\n" not in printed and str(file) in printed and "did you mean diameter_mm" in printed
    assert not (tmp_path / "out").exists()  # stopped before anything was computed or written


def _record_text(rows: int = 8) -> list[list[str]]:
    t = np.linspace(0.0, 1.0, rows)
    return [["time_s", "displacement_mm", "force_N"]] + [[f"{a:.6g}", f"{2 * a:.6g}", f"{0.1 * a:.6g}"] for a in t]


@st.composite
def broken_records(draw):
    table = copy.deepcopy(_record_text(draw(st.integers(1, 12))))
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["header", "cell", "cell", "row", "time", "drop"]))
        if kind == "header" and table and table[0]:
            i = draw(st.integers(0, len(table[0]) - 1))
            table[0][i] = draw(st.sampled_from(["time", "force", "", "Force_N", "time_s", "displacement_mm", "x y"]))
        elif kind == "cell" and len(table) > 1 and table[0]:
            r = draw(st.integers(1, len(table) - 1))
            c = draw(st.integers(0, max(0, len(table[r]) - 1)))
            if table[r]:
                table[r][c] = draw(st.sampled_from(["", "nan", "inf", "-inf", "abc", "1,5", "1e999", "0x10", " ", '"1"']))
        elif kind == "row" and len(table) > 1:
            r = draw(st.integers(1, len(table) - 1))
            table[r] = table[r][:draw(st.integers(0, 2))] if draw(st.booleans()) else table[r] + ["7"]
        elif kind == "time" and len(table) > 2:
            r = draw(st.integers(2, len(table) - 1))
            if table[r] and table[r - 1]:
                table[r][0] = table[r - 1][0]
        elif kind == "drop":
            table = table[:draw(st.integers(0, len(table)))]
    text = "\n".join(",".join(row) for row in table)
    if draw(st.booleans()):
        text += "\n"
    return text.encode() if draw(st.integers(0, 9)) else b"\xff\xfe" + text.encode()


@SETTINGS
@given(content=broken_records())
def test_a_broken_record_is_a_record_or_one_line_naming_the_file(content, tmp_path):
    file = tmp_path / "broken.csv"
    file.write_bytes(content)
    try:
        record = read_record(file)
    except DataError as error:
        message = _one_line_naming(error, str(file))
        if "line " in message:  # a cell's error names its line and column as a person counts them
            line = int(message.split("line ")[1].split(",")[0].split(":")[0])
            assert 1 <= line <= content.count(b"\n") + 2, message  # + 2: the line after the last
        return
    assert np.all(np.diff(record.time_s) > 0) and np.all(np.isfinite(record.force_N))
