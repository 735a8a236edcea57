"""The progress bar of long runs: drawn on a terminal only, on rank 0 only, the table lines kept whole."""

import io

from mpi4py import MPI

from liverfx.progress import StepProgress


def test_a_terminal_gets_the_bar_to_the_end_and_the_table_lines_whole():
    bar_stream, table = io.StringIO(), io.StringIO()
    with StepProgress(8.0, description="punch", stream=bar_stream, show=True) as progress:
        for step in range(1, 5):
            progress.line(f"row {step}", stream=table)
            progress.advance(2.0 * step)
    if MPI.COMM_WORLD.rank == 0:
        assert table.getvalue().splitlines() == ["row 1", "row 2", "row 3", "row 4"]
        drawn = bar_stream.getvalue()
        assert "punch 100%" in drawn and "8/8 s simulated" in drawn and "left]" in drawn
    else:  # one bar and one table, from rank 0
        assert table.getvalue() == "" and bar_stream.getvalue() == ""


def test_a_log_gets_the_table_and_no_bar():
    bar_stream, table = io.StringIO(), io.StringIO()  # a StringIO is not a terminal
    with StepProgress(8.0, stream=bar_stream) as progress:
        progress.line("row 1", stream=table)
        progress.advance(8.0)
    assert bar_stream.getvalue() == ""
    assert table.getvalue() == ("row 1\n" if MPI.COMM_WORLD.rank == 0 else "")
