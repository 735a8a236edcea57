"""Pictures: the force-depth plot and the off-screen render write real PNGs, serially and under MPI."""

from pathlib import Path

import dolfinx
import dolfinx.fem
import dolfinx.mesh
import numpy as np
import pytest
import ufl

from liverfx import _compat, viz

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def shared_tmp(comm, tmp_path) -> Path:
    """rank 0's tmp_path on every rank (each rank's pytest makes its own)."""
    return Path(comm.bcast(str(tmp_path), root=0))


def png_pixels(path: Path) -> tuple[int, int, np.ndarray]:
    """(width, height, 8-bit RGB pixels) of a PNG file."""
    from matplotlib.image import imread

    assert path.read_bytes()[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    image = imread(path)
    rgb = np.round(np.asarray(image)[:, :, :3] * (255 if image.dtype.kind == "f" else 1)).astype(int)
    return image.shape[1], image.shape[0], rgb


def test_plot_force_depth_writes_a_png(tmp_path, comm):
    folder = shared_tmp(comm, tmp_path)
    depth = np.linspace(0.0, 20.0, 81)
    force = np.where(depth < 8.0, 0.02 * depth ** 2, 0.4 + 0.05 * (depth - 8.0))
    rows = [{"time_s": d / 3.0, "depth_mm": d, "force_N": f} for d, f in zip(depth, force)]
    path = viz.plot_force_depth(rows, folder / "sub" / "force_depth.png", title="2 mm needle",
                                phases={"deformation": (0.0, 8.0), "penetration": (8.0, 20.0)},
                                markers={"puncture": (8.0, 1.28)}, comm=comm)
    assert path == folder / "sub" / "force_depth.png"
    assert path.stat().st_size > 5000
    width, height, pixels = png_pixels(path)
    assert (width, height) == (840, 540)
    assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 20        # a drawing, not a blank page
    assert not list(path.parent.glob(".*"))                            # no temporary left behind


def test_plot_force_depth_accepts_several_curves_and_history_columns(tmp_path, comm):
    folder = shared_tmp(comm, tmp_path)
    history = {"time_s": [0.0, 1.0, 2.0], "displacement_mm": [0.0, 1.0, 2.0], "force_N": [0.0, 0.1, 0.3]}
    path = viz.plot_force_depth({"2 mm": history, "3 mm": ([0.0, 2.0], [0.0, 0.5])}, folder / "two.png",
                                title="needles", comm=comm)
    assert path.stat().st_size > 0
    with pytest.raises(ValueError, match="force_N"):
        viz.plot_force_depth([{"depth_mm": 1.0}], folder / "bad.png", title="x", comm=comm)
    with pytest.raises(ValueError, match="one length"):
        viz.plot_force_depth(([0.0, 1.0], [0.0]), folder / "bad.png", title="x", comm=comm)
    assert not (folder / "bad.png").exists()


def test_plot_columns(tmp_path, comm):
    folder = shared_tmp(comm, tmp_path)
    rows = [{"time_s": t, "displacement_mm": t ** 0.5, "track0_uy_mm": 0.5 * t ** 0.5} for t in range(10)]
    path = viz.plot_columns(rows, folder / "creep.png", x="time_s", y=["displacement_mm", "track0_uy_mm"],
                            title="creep", ylabel="mm", comm=comm)
    assert path.stat().st_size > 5000


def test_render_availability_is_agreed_and_explained(comm):
    available = viz.render_available(comm)
    assert comm.allgather(available) == [available] * comm.size
    reason = viz.render_unavailable_reason(comm)
    assert (reason is None) == available
    if reason is not None:
        assert "pyvista" in reason


def _beam(comm):
    mesh = dolfinx.mesh.create_rectangle(comm, [np.array([-10.0, 0.0]), np.array([10.0, 20.0])], [8, 8],
                                         dolfinx.mesh.CellType.triangle)
    space = _compat.vector_space(mesh, 2)
    u = dolfinx.fem.Function(space)
    u.interpolate(lambda x: np.vstack([0.1 * x[1], -0.004 * x[1] ** 2]))
    return mesh, u


def test_render_deformed(tmp_path, comm):
    if not viz.render_available(comm):
        pytest.skip(viz.render_unavailable_reason(comm))
    folder = shared_tmp(comm, tmp_path)
    mesh, u = _beam(comm)
    dg0 = dolfinx.fem.Function(_compat.function_space(mesh, "DG", 0))
    dg0.interpolate(lambda x: x[1])
    crack = np.column_stack([np.zeros(5), np.linspace(20.0, 15.0, 5)])
    path = viz.render_deformed(mesh, u, dg0, folder / "deformed.png", scalar_name="height (mm)",
                               crack_points_mm=crack, title="test", window_size=(400, 300))
    assert path == folder / "deformed.png"
    width, height, pixels = png_pixels(path)
    assert (width, height) == (400, 300)
    red = (pixels[:, :, 0] > 200) & (pixels[:, :, 1] < 60) & (pixels[:, :, 2] < 60)
    assert red.sum() > 20, "the crack points are not drawn"
    assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 50, "no colour map"
    assert not [p for p in folder.iterdir() if p.name.startswith(".")], "temporary files left behind"

    p1 = dolfinx.fem.Function(_compat.function_space(mesh, "Lagrange", 1))
    p1.interpolate(lambda x: x[0])
    path = viz.render_deformed(mesh, u, p1, folder / "points.png", window_size=(200, 150))
    assert png_pixels(path)[:2] == (200, 150)


def test_a_close_up_a_tool_outline_and_a_log_scale(tmp_path, comm):
    """The insertion demo's picture: a second panel framing a window, the needle's outline (from its own signed
    distance) in black, a scalar spanning four decades coloured by its logarithm."""
    if not viz.render_available(comm):
        pytest.skip(viz.render_unavailable_reason(comm))
    from liverfx.geometry.tools import Needle, outline_mm

    folder = shared_tmp(comm, tmp_path)
    mesh, u = _beam(comm)
    stress = dolfinx.fem.Function(_compat.function_space(mesh, "DG", 0))
    stress.interpolate(lambda x: 10.0 ** (x[1] / 5.0))  # 1 to 10^4
    needle = outline_mm(Needle(4.0, 30.0), 12.0, (0.0, 4.0), 24.0)
    black = {}
    for name, outline in (("with", needle), ("without", None)):
        path = viz.render_deformed(mesh, u, stress, folder / f"{name}.png", scalar_name="stress (kPa)",
                                   tool_outline_mm=outline, log_scale=True, close_up_mm=(0.0, 8.0, 8.0, 16.0),
                                   window_size=(800, 300))
        width, height, pixels = png_pixels(path)
        assert (width, height) == (800, 300)
        coloured = pixels.std(axis=2) > 30  # colour-map pixels, not the grey or black lines on white
        assert coloured[:, :400].sum() > 1000 and coloured[:, 400:].sum() > 1000, "one panel is empty"
        dark = pixels.max(axis=2) < 40  # the outline, and the labels of both drawings
        black[name] = np.array([dark[:, :400].sum(), dark[:, 400:].sum()])
    added = black["with"] - black["without"]
    assert added[1] > added[0] > 50, "the needle is not drawn in both panels, larger in the close-up"
    for bad, message in (({"clip_percentiles": (50.0, 10.0)}, "clip_percentiles"),
                         ({"close_up_mm": (0.0, 8.0, 16.0, 8.0)}, "close_up_mm")):
        with pytest.raises(ValueError, match=message):
            viz.render_deformed(mesh, u, stress, folder / "never.png", **bad)


def test_local_pieces_carry_the_right_values(comm):
    """What rank 0 draws: P1 points with the displacement there, the scalar on cells or points, and all the
    owned cells of every rank exactly once (needs no pyvista)."""
    mesh, u = _beam(comm)
    owned = mesh.topology.index_map(2).size_local

    def exact(points):
        return np.column_stack([0.1 * points[:, 1], -0.004 * points[:, 1] ** 2])

    dg0 = dolfinx.fem.Function(_compat.function_space(mesh, "DG", 0))
    dg0.interpolate(lambda x: x[1])
    piece = viz._local_piece(mesh, u, dg0)
    points = piece["points"]
    assert np.allclose(piece["displacement"][:, :2], exact(points))
    cells = piece["topology"].reshape(-1, 4)
    assert np.all(cells[:, 0] == 3) and len(cells) == owned and np.all(piece["cell_types"] == 5)
    midpoints = points[cells[:, 1:]].mean(axis=1)
    assert np.allclose(piece["cell_scalar"], midpoints[:, 1])

    p1 = dolfinx.fem.Function(_compat.function_space(mesh, "Lagrange", 1))
    p1.interpolate(lambda x: x[0] - 2.0 * x[1])
    assert np.allclose(viz._local_piece(mesh, u, p1)["point_scalar"], points[:, 0] - 2.0 * points[:, 1])
    x = ufl.SpatialCoordinate(mesh)
    assert np.allclose(viz._local_piece(mesh, u, x[0] * x[1])["cell_scalar"], midpoints[:, 0] * midpoints[:, 1])
    values = np.arange(owned, dtype=float)
    assert np.array_equal(viz._local_piece(mesh, u, values)["cell_scalar"], values)
    magnitude = viz._local_piece(mesh, u, None)["point_scalar"]
    assert np.allclose(magnitude, np.linalg.norm(exact(points), axis=1))
    with pytest.raises(ValueError, match="scalar field"):
        viz._local_piece(mesh, u, u)

    pieces = comm.gather(piece, root=0)
    if comm.rank == 0:
        scene = viz._assemble(pieces)
        total_cells = sum(len(p["cell_types"]) for p in pieces)
        assert total_cells == 2 * 8 * 8 and len(scene["cell_scalar"]) == total_cells
        connectivity = scene["topology"].reshape(-1, 4)[:, 1:]
        assert connectivity.max() < len(scene["points"])
        centres = scene["points"][connectivity].mean(axis=1)
        assert np.allclose(scene["cell_scalar"], centres[:, 1])        # offsets kept every cell on its points
        assert len(np.unique(np.round(centres, 9), axis=0)) == total_cells  # no cell twice (ghosts left out)


def test_render_deformed_rejects_a_wrong_array_on_every_rank(tmp_path, comm):
    if not viz.render_available(comm):
        pytest.skip(viz.render_unavailable_reason(comm))
    mesh, u = _beam(comm)
    wrong = np.zeros(3) if comm.rank == comm.size - 1 else np.zeros(mesh.topology.index_map(2).size_local)
    with pytest.raises(ValueError, match="one value per owned cell"):
        viz.render_deformed(mesh, u, wrong, shared_tmp(comm, tmp_path) / "never.png")


def test_render_unavailable_is_raised_with_the_reason(tmp_path, comm, monkeypatch):
    monkeypatch.setattr(viz, "_probe_result", ("pyvista is not installed (test)",))
    mesh, u = _beam(comm)
    with pytest.raises(viz.RenderUnavailable, match="not installed"):
        viz.render_deformed(mesh, u, None, tmp_path / "never.png")
    assert not (tmp_path / "never.png").exists()


def test_probe_explains_what_is_missing(monkeypatch):
    import subprocess

    monkeypatch.setattr(viz.importlib.util, "find_spec", lambda name: None)
    assert "pyvista is not installed" in viz._probe_locally()
    monkeypatch.setattr(viz.importlib.util, "find_spec", lambda name: object())
    crashed = subprocess.CompletedProcess(["python"], -11, stdout="", stderr="vtkEGLRenderWindow: no EGL device\n")
    monkeypatch.setattr(viz, "_child", lambda arguments, timeout_s: crashed)
    reason = viz._probe_locally()
    assert "signal 11" in reason and "libosmesa6" in reason and "no EGL device" in reason


def test_a_picture_costs_one_child_and_a_failed_one_is_explained_by_the_test_picture(tmp_path, comm, monkeypatch):
    """render_deformed draws without a test picture first (it costs a child process of its own); when the
    render child fails, the test picture decides: rendering unavailable (RenderUnavailable with the reason, on
    every rank) or this picture failed (RuntimeError)."""
    import subprocess

    folder = shared_tmp(comm, tmp_path)
    mesh, u = _beam(comm)
    calls = []
    outcome = {}

    def child(arguments, timeout_s):
        calls.append(arguments[0])
        if arguments[0] == "--render" and outcome["render"] == 0:
            Path(arguments[2]).write_bytes(b"png")
        return subprocess.CompletedProcess(arguments, outcome[arguments[0].lstrip("-")], "", "no OpenGL")

    monkeypatch.setattr(viz, "_child", child)
    monkeypatch.setattr(viz, "_pyvista_missing", lambda: None)
    for render, probe, expected in [(0, 0, None), (-11, -11, viz.RenderUnavailable), (1, 0, RuntimeError)]:
        monkeypatch.setattr(viz, "_probe_result", None)
        outcome.update(render=render, probe=probe)
        calls.clear()
        if expected is None:
            assert viz.render_deformed(mesh, u, None, folder / "a.png") == folder / "a.png"
            assert viz.render_available(comm)  # learnt from the picture, without a test picture
        else:
            with pytest.raises(expected, match="signal 11" if probe else "exit 1"):
                viz.render_deformed(mesh, u, None, folder / "a.png")
        if comm.rank == 0:
            assert calls == (["--render"] if expected is None else ["--render", "--probe"])
    assert viz._probe_result is None  # the last failure was the picture's, not the renderer's: nothing learnt
    assert viz.render_unavailable_reason(comm) is None


def test_marker_labels_side_by_side_are_moved_apart():
    """Two peaks at one force half a millimetre apart (the 3 and 4 mm needles of --all-needles): their labels
    would overlap; the second is moved down until they do not."""
    figure = viz._new_figure()
    axes = figure.add_subplot()
    axes.plot([0.0, 20.0], [0.0, 3.0])
    labels = [axes.annotate(name, (x, 2.95), textcoords="offset points", xytext=(5, 5), fontsize=8)
              for name, x in (("4 mm peak", 16.4), ("3 mm peak", 17.0))]
    figure.tight_layout()
    renderer = figure.canvas.get_renderer()
    assert labels[0].get_window_extent(renderer).overlaps(labels[1].get_window_extent(renderer))
    viz._separate_labels(figure, labels)
    first, second = (label.get_window_extent(renderer) for label in labels)
    assert not first.overlaps(second)
    assert labels[0].xyann == (5, 5) and labels[1].xyann[0] == 5 and labels[1].xyann[1] < 5
