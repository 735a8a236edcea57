"""Measured records: a CSV of ``time_s,displacement_mm,force_N`` (and any extra columns), read and checked.

A record is what a needle robot or an indenter writes: one row per sample, time strictly increasing, the tool's
displacement into the tissue and the force on it. Extra columns are kept by name (``contact_length_mm`` for
Okamura's friction fit, tracked points, ...). Every column name carries its unit, as everywhere in liverfx; a
known quantity in another unit (``force_mN``, ``displacement_m``) is refused with the conversion to make, never
silently rescaled.

Every problem is a :class:`DataError`, one line naming the file, the line and the column (the command line turns it
into exit code 2). Reading is numpy's (a million rows in about a second); the slow, exact search for the faulty cell
runs only once a file is known to be bad.

:func:`check_against_scenario` says whether a record can come from a scenario's experiment: the scenario's loading
covers the record's time span, and the record's controlled column (the displacement, or the force under force
control) follows the scenario's loading up to a constant offset (the zero of the displacement reading, the load
cell's tare) within the record's own noise. A record that starts in the air follows the loading from its start,
and the scenario's ``[loading] onset_mm`` says where the tool meets the tissue (a fit parameter).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from liverfx.analysis.records import noise_dof, noise_std

#: The columns every record has, in this order of meaning (they may appear in any order in the file).
REQUIRED_COLUMNS = ("time_s", "displacement_mm", "force_N")
#: Quantity -> (the unit liverfx reads, other units people write and the factor to liverfx's unit).
_OTHER_UNITS = {"time": ("s", {"ms": 1e-3, "min": 60.0}), "displacement": ("mm", {"m": 1e3, "um": 1e-3, "cm": 10.0}),
                "force": ("N", {"mN": 1e-3, "kN": 1e3, "gf": 9.80665e-3})}
#: Samples a record file needs (a line needs two points; a noise estimate needs a few more).
MIN_RECORD_ROWS = 3


class DataError(ValueError):
    """A measured record that cannot be used; the message names the file, line and column."""


@dataclass(frozen=True)
class Record:
    """One measured record: numpy arrays in liverfx's units, one entry per sample."""

    source: str
    time_s: np.ndarray
    displacement_mm: np.ndarray
    force_N: np.ndarray
    #: any further columns of the file, by name
    extra: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.time_s.size)

    @property
    def columns(self) -> list[str]:
        return [*REQUIRED_COLUMNS, *self.extra]

    def column(self, name: str) -> np.ndarray:
        if name in REQUIRED_COLUMNS:
            return getattr(self, name)
        if name in self.extra:
            return self.extra[name]
        raise DataError(f"{self.source}: no column {name!r}; columns: {', '.join(self.columns)}")

    def __getitem__(self, name: str) -> np.ndarray:  # the analyses read any record by column name
        try:
            return self.column(name)
        except DataError as error:
            raise KeyError(str(error)) from None

    def at(self, times_s, name: str = "force_N") -> np.ndarray:
        """Column ``name`` linearly interpolated at ``times_s`` (within the record's span): how a long record
        meets a model's output steps."""
        times = np.asarray(times_s, dtype=float)
        start, end = float(self.time_s[0]), float(self.time_s[-1])
        span = end - start
        if times.size and (times.min() < start - 1e-9 * span or times.max() > end + 1e-9 * span):
            raise DataError(f"{self.source}: times {times.min():g} to {times.max():g} s reach outside the record "
                            f"({start:g} to {end:g} s)")
        return np.interp(times, self.time_s, self.column(name))

    def noise(self, name: str = "force_N") -> float:
        """The column's sample noise (its unit), from its high-frequency part (:func:`records.noise_std`)."""
        return noise_std(self.column(name))

    def noise_dof(self, name: str = "force_N") -> float:
        """The degrees of freedom of :meth:`noise` (:func:`records.noise_dof`: about a quarter of the rows)."""
        return noise_dof(self.column(name).size)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _unit_hint(name: str) -> str | None:
    quantity, _, unit = name.rpartition("_")
    if quantity in _OTHER_UNITS:
        wanted, others = _OTHER_UNITS[quantity]
        if unit in others:
            return (f"liverfx reads {quantity} in {wanted}: multiply the column by {others[unit]:g} and name it "
                    f"{quantity}_{wanted}")
    return None


def _header(source: str, line: str) -> list[str]:
    names = [name.strip() for name in line.rstrip("\r\n").split(",")]
    if all(_is_number(name) for name in names):
        raise DataError(f"{source}: line 1 holds numbers, not the header {','.join(REQUIRED_COLUMNS)} (add it as "
                        "the first line)")
    for i, name in enumerate(names):
        if not name:
            raise DataError(f"{source}: line 1, column {i + 1}: empty column name in the header")
        hint = _unit_hint(name)
        if hint is not None:
            raise DataError(f"{source}: line 1, column {i + 1} ({name}): {hint}")
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        raise DataError(f"{source}: line 1: column {duplicates[0]!r} appears twice in the header")
    missing = [name for name in REQUIRED_COLUMNS if name not in names]
    if missing:
        raise DataError(f"{source}: line 1: the header {','.join(names)!r} lacks {', '.join(missing)} (a record "
                        f"needs {','.join(REQUIRED_COLUMNS)}; extra columns are allowed)")
    return names


def _first_bad_cell(source: str, path: Path, names: list[str]) -> DataError:
    """The exact line and column of the first cell numpy could not read (the slow path, for a bad file only)."""
    with open(path, newline="", encoding="utf-8") as handle:
        reader = csv.reader(handle)
        next(reader)
        for line, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) != len(names):
                return DataError(f"{source}: line {line}: {len(row)} values for the {len(names)} columns of the "
                                 "header")
            for i, cell in enumerate(row):
                try:
                    value = float(cell)
                except ValueError:
                    return DataError(f"{source}: line {line}, column {i + 1} ({names[i]}): {cell.strip()!r} is not "
                                     "a number")
                if not math.isfinite(value):
                    return DataError(f"{source}: line {line}, column {i + 1} ({names[i]}): {cell.strip()!r} is not "
                                     "a finite number")
    return DataError(f"{source}: cannot be read as numbers")


def _data_lines(path: Path) -> np.ndarray:
    """File line number of each data row (blank lines skipped as numpy skips them)."""
    with open(path, encoding="utf-8") as handle:
        return np.array([n for n, text in enumerate(handle, start=1) if n > 1 and text.strip()], dtype=np.int64)


def read_record(path) -> Record:
    """Read and check the record at ``path`` (see the module docstring); raises :class:`DataError`."""
    path = Path(path)
    source = str(path)
    try:
        with open(path, encoding="utf-8") as handle:
            first = handle.readline()
            second = handle.readline()
    except OSError as error:
        raise DataError(f"{source}: cannot read the record ({error.strerror or error})") from None
    except UnicodeDecodeError:
        raise DataError(f"{source}: not a text (UTF-8) CSV file") from None
    if not first.strip():
        raise DataError(f"{source}: the file is empty (it needs the header {','.join(REQUIRED_COLUMNS)} and rows)")
    names = _header(source, first)
    if not second.strip():
        raise DataError(f"{source}: line 2: no data rows after the header")
    try:
        values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, encoding="utf-8")
    except ValueError:
        raise _first_bad_cell(source, path, names) from None
    if values.shape[1] != len(names):
        raise _first_bad_cell(source, path, names)
    bad = ~np.isfinite(values)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise DataError(f"{source}: line {_data_lines(path)[row]}, column {col + 1} ({names[col]}): "
                        f"{values[row, col]} is not a finite number")
    if values.shape[0] < MIN_RECORD_ROWS:
        raise DataError(f"{source}: {values.shape[0]} data row(s); a record needs at least {MIN_RECORD_ROWS}")
    columns = {name: values[:, i].copy() for i, name in enumerate(names)}
    time = columns["time_s"]
    steps = np.diff(time)
    if np.any(steps <= 0):
        row = int(np.argmax(steps <= 0)) + 1
        col = names.index("time_s") + 1
        raise DataError(f"{source}: line {_data_lines(path)[row]}, column {col} (time_s): {time[row]:g} s does not "
                        f"follow {time[row - 1]:g} s (time must strictly increase)")
    extra = {name: columns[name] for name in names if name not in REQUIRED_COLUMNS}
    return Record(source, time, columns["displacement_mm"], columns["force_N"], extra)


def write_record(path, record: Record) -> None:
    """Write ``record`` as a CSV :func:`read_record` reads back exactly (17 significant digits)."""
    names = record.columns
    table = np.column_stack([record.column(name) for name in names])
    np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt="%.17g")


def synthetic_record(scenario, *, noise_fraction: float, seed: int, samples: int = 96, tare: float = 0.0,
                     source: str | None = None, comm=None) -> tuple[Record, float]:
    """(a record with a known truth, its noise): ``scenario``'s model run at ``samples`` output steps, from t = 0,
    its response plus ``tare`` and Gaussian noise of ``noise_fraction`` times the response's largest magnitude
    (the same on every rank). For tests, benchmarks and demos; never mistaken for a measurement, since its
    source says ``synthetic``."""
    from mpi4py import MPI

    from liverfx.model import prepare

    model = prepare(scenario.with_changes({"loading.steps": samples}), comm=comm or MPI.COMM_WORLD)
    history = model.evaluate()
    columns = {name: np.concatenate([[0.0], history.column(name)]) for name in ("time_s", "displacement_mm",
                                                                                 "force_N")}
    # a release path takes a sliver of time (a fraction of a step) after its step: one at the last step would put
    # the record's end past the loading's
    columns["time_s"] = np.minimum(columns["time_s"], float(scenario.loading.end_time_s))
    response = columns[model.response]
    noise = noise_fraction * float(np.max(np.abs(response)))
    rng = np.random.default_rng(seed)
    columns[model.response] = response + tare + rng.normal(0.0, noise, response.size)
    return Record(source or f"synthetic-{seed}.csv", columns["time_s"], columns["displacement_mm"],
                  columns["force_N"]), noise


def check_against_scenario(record: Record, scenario, *, tolerance_sigmas: float = 6.0) -> float:
    """The constant offset (mm or N) between the record's controlled column and the scenario's loading, after
    checking that the loading covers the record's time span and that the column follows the loading within
    ``tolerance_sigmas`` times the record's own noise (or 0.1 % of the loading's range, whichever is larger).
    Raises :class:`DataError` naming both files."""
    loading = scenario.loading
    both = f"{record.source} and {scenario.source}"
    end = float(loading.end_time_s)
    if record.time_s[0] < -1e-9 * end or record.time_s[-1] > end * (1 + 1e-9):
        raise DataError(f"{both}: the record spans {record.time_s[0]:g} to {record.time_s[-1]:g} s, the "
                        f"scenario's [loading] 0 to {end:g} s")
    name = "displacement_mm" if loading.control == "displacement" else "force_N"
    measured = record.column(name)
    programmed = loading.value_at(record.time_s)
    offset = float(np.median(measured - programmed))
    deviation = np.abs(measured - programmed - offset)
    scale = float(np.ptp(loading.value))
    allowed = max(tolerance_sigmas * record.noise(name), 1e-3 * scale)
    worst = int(np.argmax(deviation))
    if deviation[worst] > allowed:
        raise DataError(f"{both}: the record's {name} departs from the scenario's [loading] by "
                        f"{deviation[worst]:.3g} {'mm' if name == 'displacement_mm' else 'N'} at "
                        f"{record.time_s[worst]:g} s (allowed {allowed:.3g}: {tolerance_sigmas:g} x its noise)")
    return offset
