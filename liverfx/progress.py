"""A progress bar with the time left for long runs, beside the table of steps that logs keep.

The bar follows the simulated time (the end of the loading is known before the first step; the steps near a
rupture are shorter in time but slower to solve, so the time left is an estimate that corrects itself). It is
drawn on rank 0 only and only when its stream is a terminal, through tqdm; the table lines go through tqdm so
that they do not break the bar. In a log (output redirected, a batch job) only the table is written.
"""

from __future__ import annotations

import sys

from mpi4py import MPI


class StepProgress:
    """``line(text)`` prints a table line, ``advance(time_s)`` moves the bar to the simulated ``time_s``."""

    def __init__(self, end_time_s: float, *, description: str = "", comm=None, stream=None,
                 show: bool | None = None):
        comm = comm or MPI.COMM_WORLD
        self._root = comm.rank == 0
        self._stream = stream or sys.stderr
        if show is None:
            show = self._stream.isatty()
        self._bar = None
        if self._root and show:
            from tqdm import tqdm

            self._bar = tqdm(total=float(end_time_s), desc=description, unit="s", file=self._stream,
                             bar_format="{desc} {percentage:3.0f}%|{bar}| {n:.3g}/{total:.3g} s simulated "
                                        "[{elapsed} elapsed, {remaining} left]", dynamic_ncols=True, leave=True)
        self._done_s = 0.0

    def line(self, text: str, stream=None) -> None:
        if not self._root:
            return
        stream = stream or sys.stdout
        if self._bar is not None:
            self._bar.write(text, file=stream)
        else:
            print(text, file=stream, flush=True)

    def advance(self, time_s: float) -> None:
        if self._bar is not None and time_s > self._done_s:
            self._bar.update(float(time_s) - self._done_s)
            self._done_s = float(time_s)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> "StepProgress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
