"""Pictures: force-depth curves (matplotlib, Agg, no display) and the deformed tissue (pyvista, off-screen).

Every function here is collective over ``comm`` (default: ``MPI.COMM_WORLD``, or the mesh's communicator for
:func:`render_deformed`): rank 0 draws, every rank returns the path or raises the same error, so a failure on
rank 0 never leaves the other ranks waiting. Files are written atomically (a temporary file in the same folder,
then ``os.replace``), like :mod:`liverfx.io`.

The deformed-tissue picture needs pyvista (the optional ``viz`` extra, installed by scripts/setup) and an
off-screen OpenGL context: VTK's wheels use X when there is a display, else EGL, else OSMesa (Debian's
libosmesa6). VTK only ever runs in a child process (``python -m liverfx.viz``; why: see "off-screen rendering"
below). :func:`render_available` finds out once per process, with a test picture drawn by a child of rank 0.
:func:`render_deformed` draws without asking first; when its child fails, the same test picture tells whether
rendering works here at all, and it raises :class:`RenderUnavailable` saying what is missing, so that a driver
can record the reason and carry on.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Callable

import numpy as np

from liverfx.parallel import on_root as _on_root, world as _world

__all__ = ["RenderUnavailable", "plot_force_depth", "plot_columns", "plot_fit", "render_available",
           "render_unavailable_reason", "render_deformed"]

DEPTH_KEYS = ("depth_mm", "displacement_mm")


class RenderUnavailable(RuntimeError):
    """pyvista or an off-screen OpenGL context is missing; the message says which and how to get it."""


# --- collective helpers ----------------------------------------------------------------------------------------

def _atomic(path: str | Path, write: Callable[[str], None]) -> Path:
    """``write(temporary_name)`` then rename over ``path``; the temporary keeps the suffix (format by name)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(handle)
    try:
        write(temporary)
        if os.path.getsize(temporary) == 0:
            raise RuntimeError(f"{path}: the picture came out empty")
        from liverfx.filesystem import publish

        publish(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


# --- force-depth curves ------------------------------------------------------------------------------------------

def _column(data, names: Sequence[str], what: str) -> np.ndarray:
    """One column from rows (a sequence of mappings) or from a mapping of columns, by the first name present."""
    if isinstance(data, Mapping):
        for name in names:
            if name in data:
                return np.asarray(data[name], dtype=float)
        raise ValueError(f"{what}: no column {' or '.join(names)} among {sorted(data)}")
    rows = list(data)
    for name in names:
        if all(name in row for row in rows):
            return np.array([row[name] for row in rows], dtype=float)
    raise ValueError(f"{what}: the rows have no column {' or '.join(names)}")


def _curve(data, label: str) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(data, (tuple, list)) and len(data) == 2 and not isinstance(data[0], Mapping):
        depth, force = np.asarray(data[0], dtype=float), np.asarray(data[1], dtype=float)
    else:
        depth, force = _column(data, DEPTH_KEYS, label), _column(data, ("force_N",), label)
    if depth.ndim != 1 or depth.shape != force.shape or depth.size == 0:
        raise ValueError(f"{label}: depth and force must be non-empty 1-D arrays of one length, got shapes "
                         f"{depth.shape} and {force.shape}")
    return depth, force


def _curves(data) -> list[tuple[str | None, np.ndarray, np.ndarray]]:
    """One curve (rows, a mapping of columns, or a (depth_mm, force_N) pair) or a mapping label -> curve."""
    if isinstance(data, Mapping) and not any(key in data for key in (*DEPTH_KEYS, "force_N")):
        if not data:
            raise ValueError("plot_force_depth: no curves given")
        return [(str(label), *_curve(curve, str(label))) for label, curve in data.items()]
    return [(None, *_curve(data, "plot_force_depth"))]


def _phases(phases) -> list[tuple[str, float, float]]:
    if phases is None:
        return []
    items = phases.items() if isinstance(phases, Mapping) else ((p[0], p[1:]) for p in phases)
    result = []
    for name, span in items:
        start, end = (float(v) for v in span)
        if not end >= start:
            raise ValueError(f"plot_force_depth: phase {name!r} ends ({end}) before it starts ({start})")
        result.append((str(name), start, end))
    return result


def _new_figure(size=(7.0, 4.5)):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=size, dpi=120)  # no pyplot: no global backend, no display, no figure registry
    FigureCanvasAgg(figure)
    return figure


def _save_figure(figure, path) -> Path:
    return _atomic(path, lambda name: figure.savefig(name, format=Path(path).suffix.lstrip(".") or "png"))


def _separate_labels(figure, labels) -> None:
    """Move each annotation in ``labels`` (offset in points) down, in turn, until its box overlaps none placed
    before it: the peaks of several curves often sit side by side at one force."""
    renderer = figure.canvas.get_renderer()
    placed = []
    for label in labels:
        box = label.get_window_extent(renderer)
        for _ in range(len(labels)):
            if not any(box.overlaps(other) for other in placed):
                break
            x, y = label.xyann
            label.xyann = (x, y - (box.height + 2.0) * 72.0 / figure.dpi)
            box = label.get_window_extent(renderer)
        placed.append(box)


def plot_force_depth(data, path: str | Path, *, title: str, phases=None, markers: Mapping | None = None,
                     legend_location: str = "best", comm=None) -> Path:
    """Force (N) against depth (mm) to ``path`` (PNG, or the format of its suffix).

    ``data``: rows (mappings with ``depth_mm`` or ``displacement_mm`` and ``force_N``, as in insertion.csv and
    history.csv), a mapping of those columns, a ``(depth_mm, force_N)`` pair of arrays, or a mapping
    ``label -> one of these`` for several curves. ``phases``: ``{name: (start_mm, end_mm)}`` or
    ``[(name, start_mm, end_mm), ...]``, shaded and named (deformation, rupture, penetration). ``markers``:
    ``{label: (depth_mm, force_N)}`` points to mark (the puncture peak, say). ``legend_location``: matplotlib's
    ``loc`` ("best" does not see the markers' labels).
    """
    curves = _curves(data)
    spans = _phases(phases)
    points = {str(k): (float(v[0]), float(v[1])) for k, v in (markers or {}).items()}

    def draw():
        figure = _new_figure()
        axes = figure.add_subplot()
        colours = ("#4C72B0", "#DD8452", "#55A868", "#C44E52", "#8172B3", "#937860")
        for i, (name, start, end) in enumerate(spans):
            axes.axvspan(start, end, color=colours[i % len(colours)], alpha=0.12, lw=0)
            axes.text(0.5 * (start + end), 0.98, name, transform=axes.get_xaxis_transform(), ha="center",
                      va="top", fontsize=8, color="0.25")
        for label, depth, force in curves:
            axes.plot(depth, force, lw=1.6, label=label)
        labels = []
        for label, (x, y) in points.items():
            axes.plot([x], [y], "o", color="black", ms=4)
            labels.append(axes.annotate(label, (x, y), textcoords="offset points", xytext=(5, 5), fontsize=8))
        axes.set_xlabel("depth (mm)")
        axes.set_ylabel("force (N)")
        axes.set_title(title, fontsize=10)
        axes.grid(True, lw=0.4, alpha=0.5)
        if any(label is not None for label, _, _ in curves):
            axes.legend(fontsize=8, loc=legend_location)
        figure.tight_layout()
        _separate_labels(figure, labels)
        return str(_save_figure(figure, path))

    return Path(_on_root(comm, draw))


def plot_columns(data, path: str | Path, *, x: str, y: Sequence[str], title: str, xlabel: str | None = None,
                 ylabel: str | None = None, comm=None) -> Path:
    """Columns ``y`` of ``data`` (rows or a mapping of columns) against column ``x``: a history over time, say
    displacement_mm and a tracked point's displacement against time_s in the creep test."""
    xs = _column(data, (x,), "plot_columns")
    ys = [(name, _column(data, (name,), "plot_columns")) for name in y]

    def draw():
        figure = _new_figure()
        axes = figure.add_subplot()
        for name, values in ys:
            axes.plot(xs, values, lw=1.6, label=name)
        axes.set_xlabel(xlabel or x)
        axes.set_ylabel(ylabel or (y[0] if len(y) == 1 else ""))
        axes.set_title(title, fontsize=10)
        axes.grid(True, lw=0.4, alpha=0.5)
        if len(y) > 1:
            axes.legend(fontsize=8)
        figure.tight_layout()
        return str(_save_figure(figure, path))

    return Path(_on_root(comm, draw))


def plot_fit(x, measured, fitted, path: str | Path, *, title: str, xlabel: str, ylabel: str, band=None,
             label: str = "fit", comm=None) -> Path:
    """Measured points, the fitted curve (with its 95 % band of half-width ``band``, if given) and, below, the
    residual measured - fitted: the picture of a fit."""
    x, measured, fitted = (np.asarray(a, dtype=float) for a in (x, measured, fitted))
    if not (x.shape == measured.shape == fitted.shape) or x.ndim != 1:
        raise ValueError(f"plot_fit: x, measured and fitted must be 1-D arrays of one length, got {x.shape}, "
                         f"{measured.shape}, {fitted.shape}")
    half = None if band is None else np.broadcast_to(np.asarray(band, dtype=float), x.shape)

    def draw():
        figure = _new_figure((7.0, 5.5))
        top, bottom = figure.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": (3, 1)})
        if half is not None:
            top.fill_between(x, fitted - half, fitted + half, color="#4C72B0", alpha=0.2, lw=0,
                             label="95 % prediction band")
        size = 6 if x.size < 50 else 3  # a few points (a J(d) line) must be seen
        top.plot(x, measured, "o" if x.size < 50 else ".", color="0.3", ms=size, label="measured")
        top.plot(x, fitted, lw=1.6, color="#4C72B0", label=label)
        top.set_ylabel(ylabel)
        top.set_title(title, fontsize=10)
        top.grid(True, lw=0.4, alpha=0.5)
        top.legend(fontsize=8)
        bottom.axhline(0.0, color="0.5", lw=0.8)
        bottom.plot(x, measured - fitted, "o" if x.size < 50 else ".", color="#C44E52", ms=size)
        bottom.set_xlabel(xlabel)
        bottom.set_ylabel("residual")
        bottom.grid(True, lw=0.4, alpha=0.5)
        figure.tight_layout()
        return str(_save_figure(figure, path))

    return Path(_on_root(comm, draw))


def plot_diagnosis(diagnosis, path: str | Path, *, comm=None) -> Path:
    """The picture of a model-discrepancy diagnosis (:mod:`liverfx.analysis.discrepancy`): the record, the base
    fit and the final fit, the phases shaded; below, both residuals with the record's noise band. A diagnosis of
    several records has one column per record."""
    from liverfx.analysis.residuals import phases_of

    unit = diagnosis.unit
    shades = {"ramp": "#DD8452", "hold": "#55A868", "unloading": "#8172B3", "deformation": "#DD8452",
              "rupture": "#C44E52", "penetration": "#4C72B0"}
    count = len(diagnosis.record_sources)

    def draw():
        figure = _new_figure((7.5 * count, 6.0))
        axes_grid = np.asarray(figure.subplots(2, count, sharex="col", gridspec_kw={"height_ratios": (3, 2)}),
                               dtype=object).reshape(2, count)
        added = " + ".join(diagnosis.missing_effects)
        for index in range(count):
            top, bottom = axes_grid[:, index]
            base, final = diagnosis.base_fit.records[index], diagnosis.final_fit.records[index]
            noise = diagnosis.noises[index]
            phases = phases_of(diagnosis.phases, index)
            for axes in (top, bottom):
                for phase in phases:
                    axes.axvspan(phase.t0_s, phase.t1_s, color=shades.get(phase.name, "0.8"), alpha=0.08, lw=0)
                axes.grid(True, lw=0.4, alpha=0.5)
            for phase in phases:
                top.text(0.5 * (phase.t0_s + phase.t1_s), 1.0, phase.name, transform=top.get_xaxis_transform(),
                         ha="center", va="bottom", fontsize=8, color="0.3")
            top.plot(base.time_s, base.measured, "o", color="0.3", ms=3, label="measured")
            top.plot(base.time_s, base.fitted, lw=1.4, color="#C44E52", label=f"base fit: {diagnosis.base_model}")
            if added:
                top.plot(final.time_s, final.fitted, lw=1.6, color="#4C72B0", label=f"final fit: + {added}")
            top.set_ylabel(diagnosis.response)
            top.legend(fontsize=8)
            top.set_title(f"{Path(diagnosis.record_sources[index]).name}: missing "
                          f"{', '.join(diagnosis.missing_effects) or 'nothing'}", fontsize=10, pad=14)
            bottom.axhspan(-2 * noise, 2 * noise, color="0.6", alpha=0.25, lw=0, label="+-2 x the record's noise")
            bottom.plot(base.time_s, base.residual, "o-", color="#C44E52", ms=3, lw=0.8,
                        label=f"base (RMSE {base.rmse:.3g} {unit})")
            if added:
                bottom.plot(final.time_s, final.residual, "o-", color="#4C72B0", ms=3, lw=0.8,
                            label=f"final (RMSE {final.rmse:.3g} {unit})")
            bottom.set_xlabel("time_s")
            bottom.set_ylabel(f"residual ({unit})")
            bottom.legend(fontsize=8)
        figure.tight_layout()
        return str(_save_figure(figure, path))

    return Path(_on_root(comm, draw))


# --- off-screen rendering ----------------------------------------------------------------------------------------
#
# VTK runs in a child process (``python -m liverfx.viz``), never in the simulation's process, for two reasons
# seen on Debian 12: the PyPI VTK wheel is built with the old libstdc++ string ABI and, once dolfinx is loaded,
# VTK's std::regex code (the scalar bar's tick labels) binds to dolfinx's instantiations and aborts with
# std::bad_alloc; and a missing or broken OpenGL library crashes VTK outright. The child imports numpy and
# pyvista only (no dolfinx, no MPI), reads the assembled mesh from a .npz file and writes the PNG.

RENDER_TIMEOUT_S = 300

_probe_result: tuple[str | None] | None = None


def _child(arguments: list[str], timeout_s: float) -> subprocess.CompletedProcess:
    package_root = str(Path(__file__).resolve().parents[1])
    environment = dict(os.environ)
    environment["PYTHONPATH"] = os.pathsep.join(p for p in (package_root, environment.get("PYTHONPATH")) if p)
    return subprocess.run([sys.executable, "-m", "liverfx.viz", *arguments], capture_output=True, text=True,
                          timeout=timeout_s, stdin=subprocess.DEVNULL, env=environment)


def _last_words(done: subprocess.CompletedProcess) -> str:
    lines = [line for line in (done.stderr + "\n" + done.stdout).splitlines()
             if line.strip() and "bad X server connection" not in line]
    return " | ".join(lines[-3:])


def _pyvista_missing() -> str | None:
    if importlib.util.find_spec("pyvista") is None:
        return (f"pyvista is not installed for {sys.executable}: install liverfx's 'viz' extra "
                "(scripts/setup does; or pip install 'pyvista>=0.44,<0.50' 'vtk>=9.4')")
    return None


def _probe_locally() -> str | None:
    """The reason rendering is unavailable for this Python, or None when a test picture came out."""
    missing = _pyvista_missing()
    if missing is not None:
        return missing
    try:
        done = _child(["--probe"], timeout_s=120)
    except subprocess.TimeoutExpired:
        return "a test render with pyvista did not finish within 120 s (the off-screen OpenGL hangs)"
    if done.returncode == 0:
        return None
    how = f"died from signal {-done.returncode}" if done.returncode < 0 else f"failed (exit {done.returncode})"
    return (f"pyvista is installed but a test render {how}: no usable OpenGL context (no display, no EGL and no "
            f"OSMesa; on Debian install libosmesa6). Its last words: {_last_words(done)}")


def render_unavailable_reason(comm=None) -> str | None:
    """Why :func:`render_deformed` cannot work here, or None (collective; decided on rank 0, once per process,
    by a test picture unless a picture has already been rendered or failed for want of OpenGL)."""
    global _probe_result
    if _probe_result is None:
        comm = _world(comm)
        reason = _probe_locally() if comm.rank == 0 else None
        _probe_result = (comm.bcast(reason, root=0),)
    return _probe_result[0]


def render_available(comm=None) -> bool:
    """True when pyvista can render off-screen here (collective)."""
    return render_unavailable_reason(comm) is None


def _owned_cell_values(function) -> np.ndarray:
    from liverfx import _compat

    space = function.function_space
    num_owned = space.mesh.topology.index_map(space.mesh.topology.dim).size_local
    dofs = _compat._cell_dofs(space)[:num_owned, 0]
    return np.asarray(function.x.array[dofs], dtype=float)


def _aligned(scalar_p1, vector_p1_space) -> np.ndarray:
    """A scalar P1 function's values in the order of a vector P1 space's dof blocks (the same in practice;
    checked, and matched by coordinates otherwise)."""
    x_scalar = scalar_p1.function_space.tabulate_dof_coordinates()
    x_vector = vector_p1_space.tabulate_dof_coordinates()
    values = np.asarray(scalar_p1.x.array, dtype=float)
    if x_scalar.shape == x_vector.shape and np.allclose(x_scalar, x_vector):
        return values
    order_scalar = np.lexsort(x_scalar[:, :2].T[::-1])
    order_vector = np.lexsort(x_vector[:, :2].T[::-1])
    result = np.empty(x_vector.shape[0])
    result[order_vector] = values[order_scalar]
    return result


def _local_piece(mesh, displacement, scalar) -> dict:
    """This rank's owned cells on P1 points: connectivity, reference points, displacement and the scalar."""
    import dolfinx.fem
    import ufl

    from liverfx import _compat
    from liverfx.forms import compile_expression

    if mesh.geometry.dim != 2:
        raise ValueError(f"render_deformed draws 2-D meshes, got geometric dimension {mesh.geometry.dim}")
    space = _compat.vector_space(mesh, 1)
    u1 = dolfinx.fem.Function(space)
    if isinstance(displacement, dolfinx.fem.Function):
        u1.interpolate(displacement)
    else:  # a UFL expression of the displacement (a component of a mixed unknown, say)
        u1.interpolate(compile_expression(displacement, _compat.interpolation_points(space)))
    topology, cell_types, points = _compat.vtk_mesh(space)
    num_points = points.shape[0]
    values = u1.x.array.reshape(-1, 2)[:num_points]
    piece = {"topology": np.asarray(topology, dtype=np.int64), "cell_types": np.asarray(cell_types, dtype=np.uint8),
             "points": np.asarray(points, dtype=float),
             "displacement": np.column_stack([values, np.zeros(num_points)])}
    num_owned = mesh.topology.index_map(mesh.topology.dim).size_local

    if scalar is None:
        piece["point_scalar"] = np.linalg.norm(values, axis=1)
    elif isinstance(scalar, (np.ndarray, list, tuple)):
        cell_values = np.asarray(scalar, dtype=float).ravel()
        if cell_values.size != num_owned:
            raise ValueError(f"render_deformed: an array scalar must hold one value per owned cell ({num_owned} "
                             f"on rank {mesh.comm.rank}), got {cell_values.size}")
        piece["cell_scalar"] = cell_values
    elif isinstance(scalar, dolfinx.fem.Function):
        scalar_space = scalar.function_space
        if scalar_space.dofmap.index_map_bs != 1 or len(scalar.ufl_shape) != 0:
            raise ValueError(f"render_deformed: the scalar must be a scalar field, got shape {scalar.ufl_shape}")
        if scalar_space.dofmap.dof_layout.num_dofs == 1:  # one value per cell (DG0)
            piece["cell_scalar"] = _owned_cell_values(scalar)
        else:
            p1 = dolfinx.fem.Function(_compat.function_space(mesh, "Lagrange", 1))
            p1.interpolate(scalar)
            piece["point_scalar"] = _aligned(p1, space)[:num_points]
    else:  # a UFL expression, evaluated at each cell's midpoint (von Mises per element, as Kobayashi's Fig. 10)
        expression = ufl.as_ufl(scalar)
        if expression.ufl_shape != ():
            raise ValueError(f"render_deformed: the scalar must be a scalar expression, got shape "
                             f"{expression.ufl_shape}")
        dg0 = dolfinx.fem.Function(_compat.function_space(mesh, "DG", 0))
        dg0.interpolate(compile_expression(expression, _compat.interpolation_points(dg0.function_space)))
        piece["cell_scalar"] = _owned_cell_values(dg0)
    return piece


def _assemble(pieces: list[dict]) -> dict:
    """One mesh from every rank's piece (point indices offset per rank), as arrays for the render child."""
    topologies, offset = [], 0
    for piece in pieces:
        topology = piece["topology"].copy()
        if topology.size:
            cells = topology.reshape(-1, int(topology[0]) + 1)
            cells[:, 1:] += offset
            topology = cells.ravel()
        topologies.append(topology)
        offset += piece["points"].shape[0]
    kinds = {("cell_scalar" if "cell_scalar" in p else "point_scalar") for p in pieces}
    if len(kinds) != 1:
        raise ValueError("render_deformed: the ranks gave the scalar on different entities")
    kind = kinds.pop()
    return {"topology": np.concatenate(topologies), "cell_types": np.concatenate([p["cell_types"] for p in pieces]),
            "points": np.concatenate([p["points"] for p in pieces]),
            "displacement": np.concatenate([p["displacement"] for p in pieces]),
            kind: np.concatenate([p[kind] for p in pieces])}


def _render_or_explain(arrays: dict, options: dict, path: Path) -> tuple[str, str | None]:
    """(the picture's path, None), or (None, why rendering is unavailable here). A render that fails is explained
    by a test picture only then: the probe costs a child process of its own (about 2 s), so a run that renders
    does not pay for it first. Raises RuntimeError when rendering works but this picture failed."""
    missing = _pyvista_missing()
    if missing is not None:
        return None, missing
    try:
        return _render_in_child(arrays, options, path), None
    except RuntimeError:
        reason = _probe_locally()
        if reason is None:
            raise
        return None, reason


def _render_in_child(arrays: dict, options: dict, path: Path) -> str:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".liverfx-render-", dir=path.parent) as folder:
        data = Path(folder) / "scene.npz"
        np.savez(data, options=np.array(json.dumps(options)), **arrays)
        try:
            done = _child(["--render", str(data), str(path)], timeout_s=RENDER_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            raise RuntimeError(f"{path}: pyvista did not finish the picture within {RENDER_TIMEOUT_S} s") from None
    if done.returncode != 0:
        how = f"died from signal {-done.returncode}" if done.returncode < 0 else f"failed (exit {done.returncode})"
        raise RuntimeError(f"{path}: the pyvista render {how}: {_last_words(done)}")
    return str(path)


def render_deformed(mesh, displacement, scalar_cells_or_points, path: str | Path, *,
                    scalar_name: str = "von Mises (kPa)", crack_points_mm=None, title: str | None = None,
                    tool_outline_mm=None, window_size: tuple[int, int] = (1200, 900), cmap: str = "viridis",
                    clip_percentiles: tuple[float, float] | None = (1.0, 99.0), log_scale: bool = False,
                    close_up_mm: tuple[float, float, float, float] | None = None, comm=None) -> Path:
    """A PNG of the 2-D ``mesh`` warped by ``displacement`` (mm, true scale) and coloured by a scalar.

    ``displacement``: a vector Function (any Lagrange degree, a ``sub(0)`` of a mixed unknown too) or a UFL
    vector expression. ``scalar_cells_or_points``: a DG0 Function or an array with one value per owned cell of
    this rank (cell colours), another scalar Function (interpolated to P1: point colours), a UFL scalar
    expression (evaluated at each cell's midpoint), or None (the displacement magnitude). Its unit is the
    caller's, named by ``scalar_name``. ``crack_points_mm``: reference positions of the crack's nodes, drawn in
    red where they are now (at the nearest mesh node's displaced position), joined in the order given.
    ``tool_outline_mm``: a polyline ((n, 2) array) of the tool's current outline, or a list of them, drawn in
    black. The reference boundary is drawn in grey, and the axes carry a scale in mm.
    ``clip_percentiles``: the colour range spans these percentiles of the scalar (a contact tip's stress is
    hundreds of times the field's), values beyond take the end colours, and the colour bar's title says so with
    the true maximum; None spans the whole range. ``log_scale``: colours by the logarithm (when every value is
    positive). ``close_up_mm``: (x0, x1, y0, y1), a second panel of that window beside the whole mesh (the
    tool's tip and the crack, say).

    Collective over ``comm`` (default: the mesh's): the pieces are gathered to rank 0, which renders. Raises
    :class:`RenderUnavailable` on every rank when pyvista or an off-screen OpenGL is missing.
    """
    global _probe_result
    comm = comm if comm is not None else mesh.comm
    if _probe_result is not None and _probe_result[0] is not None:
        raise RenderUnavailable(_probe_result[0])
    try:
        piece, error = _local_piece(mesh, displacement, scalar_cells_or_points), None
    except (ValueError, TypeError) as exc:  # rank-local checks: every rank must learn of them, or gather hangs
        piece, error = None, exc
    failures = comm.allgather(None if error is None else f"rank {comm.rank}: {error}")
    if error is not None:
        raise error
    if any(failures):
        raise ValueError("; ".join(f for f in failures if f))
    pieces = comm.gather(piece, root=0)
    if clip_percentiles is not None:
        low, high = (float(p) for p in clip_percentiles)
        if not 0.0 <= low < high <= 100.0:
            raise ValueError(f"render_deformed: clip_percentiles must be 0 <= low < high <= 100, got "
                             f"{clip_percentiles!r}")
        clip_percentiles = [low, high]
    options = {"scalar_name": scalar_name, "title": title, "window_size": [int(v) for v in window_size],
               "cmap": cmap, "clip_percentiles": clip_percentiles, "log_scale": bool(log_scale),
               "close_up_mm": None if close_up_mm is None else [float(v) for v in close_up_mm]}
    if close_up_mm is not None and not (len(close_up_mm) == 4 and close_up_mm[1] > close_up_mm[0]
                                        and close_up_mm[3] > close_up_mm[2]):
        raise ValueError(f"render_deformed: close_up_mm must be (x0, x1, y0, y1) with x1 > x0 and y1 > y0, got "
                         f"{close_up_mm!r}")
    extras = {}
    if crack_points_mm is not None and len(crack_points_mm):
        extras["crack_points_mm"] = np.asarray(crack_points_mm, dtype=float).reshape(-1, 2)
    if tool_outline_mm is not None and len(tool_outline_mm):
        lines = [tool_outline_mm] if np.ndim(tool_outline_mm[0]) == 1 else list(tool_outline_mm)
        for i, line in enumerate(lines):
            extras[f"tool_outline_mm_{i}"] = np.asarray(line, dtype=float).reshape(-1, 2)
    drawn, reason = _on_root(comm, lambda: _render_or_explain({**_assemble(pieces), **extras}, options, path))
    _probe_result = (reason,)
    if reason is not None:
        raise RenderUnavailable(reason)
    return Path(drawn)


# --- the render child process ---------------------------------------------------------------------------------

def _probe_render() -> int:
    import pyvista

    plotter = pyvista.Plotter(off_screen=True, window_size=(64, 48))
    try:
        plane = pyvista.Plane(i_resolution=2, j_resolution=2)
        plotter.add_mesh(plane, scalars=plane.points[:, 0], scalar_bar_args={"title": "x (mm)"})
        image = plotter.screenshot(return_img=True)
        window = plotter.render_window.GetClassName()
    finally:
        plotter.close()
    if image is None or image.size == 0 or image.max() == image.min():
        print(f"{window} rendered an empty image")
        return 4
    print(f"ok: {window}, pyvista {pyvista.__version__}")
    return 0


def _draw(data_path: str, path: str) -> int:
    import pyvista

    with np.load(data_path) as data:
        arrays = {key: data[key] for key in data.files}
    options = json.loads(str(arrays.pop("options")))
    scalar_name = options["scalar_name"]
    grid = pyvista.UnstructuredGrid(arrays["topology"], arrays["cell_types"], arrays["points"])
    warped = grid.copy()
    warped.points = grid.points + arrays["displacement"]
    values = arrays["cell_scalar"] if "cell_scalar" in arrays else arrays["point_scalar"]
    if "cell_scalar" in arrays:
        warped.cell_data[scalar_name] = values
    else:
        warped.point_data[scalar_name] = values
    log_scale = bool(options["log_scale"]) and bool(np.all(values > 0))
    clim, said = None, []
    if options["clip_percentiles"] is not None:
        low, high = options["clip_percentiles"]
        clim = [float(v) for v in np.percentile(values, [low, high])]
        if clim[1] > clim[0]:
            said.append(f"colours over percentiles {low:g}-{high:g}")
        else:
            clim = None
    if log_scale:
        said.append("log scale")
    said.append(f"max {float(np.max(values)):.3g}")
    bar_title = f"{scalar_name} ({', '.join(said)})"
    # P1 cells are polygons already: as PolyData faces they give the boundary without a surface filter
    boundary = pyvista.PolyData(grid.points, grid.cells).extract_feature_edges(
        boundary_edges=True, feature_edges=False, manifold_edges=False, non_manifold_edges=False)
    crack = None
    if "crack_points_mm" in arrays:
        from scipy.spatial import cKDTree

        _, nearest = cKDTree(grid.points[:, :2]).query(arrays["crack_points_mm"])
        crack = warped.points[nearest] + np.array([0.0, 0.0, 0.01])  # in front of the surface
    tools = [np.column_stack([line, np.full(len(line), 0.02)])
             for key, line in sorted(arrays.items()) if key.startswith("tool_outline_mm_")]
    close_up = options["close_up_mm"]
    width, height = options["window_size"]

    def scene(bounds, bar: bool, clip: bool):
        shown = warped.clip_box(bounds, invert=False) if clip else warped.copy()
        edges = boundary.clip_box(bounds, invert=False) if clip and boundary.n_points else boundary.copy()
        if edges.n_points:
            plotter.add_mesh(edges, color="#999999", line_width=1.0)
        plotter.add_mesh(shown, scalars=scalar_name, cmap=options["cmap"], clim=clim, log_scale=log_scale,
                         show_edges=True, edge_color="#595959", line_width=0.3, show_scalar_bar=bar,
                         scalar_bar_args={"title": bar_title, "color": "black", "vertical": False,
                                          "position_x": 0.15, "position_y": 0.02, "width": 0.7, "height": 0.08,
                                          "fmt": "%.3g", "title_font_size": 14, "label_font_size": 12})
        if crack is not None:
            plotter.add_points(crack.copy(), color="red", point_size=9, render_points_as_spheres=True)
            if len(crack) > 1:
                plotter.add_mesh(pyvista.lines_from_points(crack), color="red", line_width=3)
        for tool in tools:
            plotter.add_mesh(pyvista.lines_from_points(tool), color="black", line_width=3.0,
                             render_lines_as_tubes=True)
        if clip:  # a second renderer's cube axes lose their labels: rulers along the window's lower and left edges
            x0, x1, y0, y1 = bounds[:4]
            for a, b, title in (([x0, y0, 0.0], [x1, y0, 0.0], "x (mm)"), ([x0, y1, 0.0], [x0, y0, 0.0], "y (mm)")):
                ruler = plotter.add_ruler(a, b, title=title, label_color="black", tick_color="black",
                                          font_size_factor=0.6, label_size_factor=0.8)
                ruler.SetRange(a[0], b[0]) if a[1] == b[1] else ruler.SetRange(a[1], b[1])  # coordinates, not lengths
        else:
            plotter.show_bounds(mesh=shown, xtitle="x (mm)", ytitle="y (mm)", show_zaxis=False,
                                show_zlabels=False, location="front", color="black", font_size=10, use_2d=True)
        plotter.view_xy()
        plotter.enable_parallel_projection()
        x0, x1, y0, y1 = bounds[:4]
        aspect = (width / (2 if close_up else 1)) / height
        camera = plotter.camera
        # room for the scale's labels and the colour bar below, the title above
        scale = 0.7 * max(y1 - y0, (x1 - x0) / aspect)
        centre = (0.5 * (x0 + x1), 0.5 * (y0 + y1) - 0.14 * scale)
        camera.focal_point = (*centre, 0.0)
        camera.position = (*centre, 10.0 * max(x1 - x0, y1 - y0))
        camera.up = (0.0, 1.0, 0.0)
        camera.parallel_scale = scale

    whole = list(warped.bounds)
    plotter = pyvista.Plotter(off_screen=True, window_size=options["window_size"], shape=(1, 2) if close_up else (1, 1),
                              border=False)
    try:
        plotter.set_background("white")
        scene(whole, bar=True, clip=False)
        if options["title"]:
            plotter.add_text(options["title"], font_size=11, color="black", position="upper_left")
        if close_up:
            plotter.subplot(0, 1)
            x0, x1, y0, y1 = close_up
            scene([x0, x1, y0, y1, -1.0, 1.0], bar=False, clip=True)
            plotter.add_text("close-up", font_size=11, color="black", position="upper_left")
        _atomic(path, lambda name: plotter.screenshot(name))
    finally:
        plotter.close()
    return 0


def _main(arguments: list[str]) -> int:
    from vtkmodules.vtkCommonCore import vtkLogger

    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)  # "no X server" warnings before the EGL/OSMesa fallback
    if arguments[:1] == ["--probe"]:
        return _probe_render()
    if arguments[:1] == ["--render"] and len(arguments) == 3:
        return _draw(arguments[1], arguments[2])
    print("usage: python -m liverfx.viz --probe | --render SCENE.npz OUT.png", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
