"""The peer side by side: liverfx and FElupe on the same smooth punch, in the same run (issue 13's figure 7).

    .venv/bin/python benchmarks/peer.py --setup-peer        # once: FElupe in benchmarks/.venv-felupe (PyPI)
    .venv/bin/python benchmarks/peer.py [--mesh-factors 3 2 1.5 1.1 1 0.7] [--out benchmarks/results/peer-DATE]

Problem (``demos/mooney_rivlin_smooth_punch.toml`` with width 5 mm and 12 increments to 6 mm): Gokgol's animal #1
Mooney-Rivlin cylinder, radius 30 mm, height 40 mm, fixed base, top face u_z(r) = -d exp(-(r/5 mm)^2) with u_r
free, bulk modulus 100 x 2 (C10 + C01). The converged reference (issue 13: two independent codes agree to
1.4e-4): F = 0.028849, 0.071898 and 0.132897 N at d = 2, 4 and 6 mm.

For each mesh factor (the scenario's mesh sizes, 2 and 1 mm, times it), liverfx builds and solves its mesh twice,
with P2 displacements (row ``liverfx``) and with Taylor-Hood, P2 displacements and P1 pressure (``liverfx-TH``: the
element for a bulk modulus 100 times the shear's; FElupe's own mixed fields are not tried here); the
same vertices and triangles go to FElupe (``benchmarks/peer/felupe_smooth_punch.py``, run by the peer's own
venv, never under liverfx's numpy), which adds the midpoints: both solve P2 triangles on one mesh, each with its
own default quadrature (liverfx degree 5, FElupe's QuadraticTriangle order 2; on one mesh the two forces differ
by up to 1 %, with errors of opposite sign, which decides which mesh counts as within 0.5 %), its own linear
solver (liverfx MUMPS, FElupe its default, scipy's spsolve: FElupe's faster option, PyPardiso, is not
installed) and Newton tolerances. liverfx runs each mesh once untimed first (its form cache and gmsh's import;
FElupe compiles nothing). Printed per
factor and code: dofs, Newton iterations, seconds per increment, the set-up (mesh to first increment; liverfx
with a warm form cache and the mesh built by gmsh, FElupe from the given mesh), the solve, their sum (the time
from after the imports to the last force), and the largest error against the reference at 2, 4 and 6 mm. Then,
for each code, the coarsest factor within 0.5 % at all three depths and its time, and the ratios FElupe / liverfx
for each liverfx formulation (goal: at least 5). Imports are reported on their own line.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
import time
from pathlib import Path

start = time.perf_counter()
import numpy as np  # noqa: E402

from liverfx import _compat  # noqa: E402
from liverfx.model import Model  # noqa: E402
from _problems import run_child, smooth_punch  # noqa: E402

IMPORT_S = time.perf_counter() - start
HERE = Path(__file__).resolve().parent
PEER_VENV = HERE / ".venv-felupe"
PEER_REQUIREMENTS = ("felupe==11.3.0", "tensortrax==0.29.0")
REFERENCE_N = {2.0: 0.028849, 4.0: 0.071898, 6.0: 0.132897}
TOLERANCE = 5e-3
GOAL_RATIO = 5.0


def setup_peer() -> None:
    subprocess.run(["/usr/bin/python3", "-m", "venv", "--clear", str(PEER_VENV)], check=True)
    subprocess.run([str(PEER_VENV / "bin/pip"), "install", "--quiet", *PEER_REQUIREMENTS], check=True)
    print(f"FElupe installed in {PEER_VENV}")


def largest_error(depths, forces) -> float:
    return max(abs(float(np.interp(d, depths, forces)) / f - 1.0) for d, f in REFERENCE_N.items())


#: liverfx's rows: the displacement formulation (P2, as FElupe's) and Taylor-Hood (P2 displacement, P1 pressure:
#: the element for a bulk modulus 100 times the shear's), both on the same mesh
LIVERFX_FORMULATIONS = {"liverfx": "displacement", "liverfx-TH": "mixed"}
CODES = (*LIVERFX_FORMULATIONS, "felupe")


def run_liverfx(factor: float, formulation: str = "displacement") -> tuple[dict, np.ndarray, np.ndarray, dict]:
    scenario = smooth_punch(mesh_factor=factor).with_changes({"solver.formulation": formulation})
    Model(scenario).evaluate()  # warms the form cache and the gmsh import; not timed
    start = time.perf_counter()
    model = Model(scenario)
    setup_s = time.perf_counter() - start
    start = time.perf_counter()
    history = model.evaluate()
    solve_s = time.perf_counter() - start
    points, cells = _compat.vertices_and_cells(model.prepared.problem.mesh)
    values = model.values
    law = {name: float(values[f"material.{name}_Pa"]) * 1e-6 for name in ("C10", "C01", "C20", "C11", "C02")}
    law["bulk"] = float(values["material.bulk_modulus_Pa"]) * 1e-6
    depths, forces = history.column("displacement_mm"), history.column("force_N")
    iterations = history.column("newton_iterations")
    row = {"dofs": model.prepared.dofs, "setup_s": setup_s, "solve_s": solve_s, "increments": len(depths),
           "newton_iterations": int(np.sum(iterations)), "depths_mm": depths.tolist(), "forces_N": forces.tolist(),
           "error": largest_error(depths, forces)}
    geometry = model.scenario.geometry
    return row, points, cells, {"law_MPa": law, "height_mm": float(geometry.height_mm), "width_mm": 5.0,
                                "depths_mm": depths.tolist()}


def run_felupe(python: Path, points, cells, setup: dict) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        np.savez(folder / "mesh.npz", points=points, cells=cells)
        (folder / "setup.json").write_text(json.dumps(setup))
        run_child([str(python), str(HERE / "peer/felupe_smooth_punch.py"), str(folder / "mesh.npz"),
                   str(folder / "setup.json"), str(folder / "out.json")], "peer.py: FElupe")
        result = json.loads((folder / "out.json").read_text())
    rows = result.pop("rows")
    depths = np.array([r["depth_mm"] for r in rows])
    forces = np.array([r["force_N"] for r in rows])
    error = float("inf") if result["failed_at_mm"] is not None else largest_error(depths, forces)
    result.update(solve_s=float(sum(r["wall_s"] for r in rows)), increments=max(len(rows), 1),
                  newton_iterations=int(sum(r["newton_iterations"] for r in rows)), depths_mm=depths.tolist(),
                  forces_N=forces.tolist(), error=error)
    return result


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--setup-peer", action="store_true", help=f"install FElupe into {PEER_VENV} and stop")
    parser.add_argument("--peer-python", type=Path, default=PEER_VENV / "bin/python")
    parser.add_argument("--mesh-factors", type=float, nargs="+", default=[3.0, 2.0, 1.5, 1.1, 1.0, 0.7])
    parser.add_argument("--out", type=Path, help="write OUT.txt and OUT.json")
    args = parser.parse_args()
    if args.setup_peer:
        setup_peer()
        return
    if not args.peer_python.exists():
        raise SystemExit(f"peer.py: no FElupe at {args.peer_python}: run `benchmarks/peer.py --setup-peer` first "
                         "(or give --peer-python)")
    from _report import Report

    report = Report()
    say = report.say
    results = []
    for factor in args.mesh_factors:
        row = {"mesh_factor": factor}
        for code, formulation in LIVERFX_FORMULATIONS.items():
            row[code], points, cells, setup = run_liverfx(factor, formulation)
        row["felupe"] = run_felupe(args.peer_python, points, cells, setup)
        results.append(row)
    peer_version = results[0]["felupe"]["felupe"]
    say(f"\nsmooth punch, 12 increments to 6 mm, P2 triangles on liverfx's mesh; FElupe {peer_version} "
        f"(numpy {results[0]['felupe']['numpy']}) in its own venv")
    say(f"imports: liverfx (dolfinx, PETSc) {IMPORT_S:.2f} s; FElupe (tensortrax) "
        f"{results[0]['felupe']['import_s']:.2f} s; not counted below")
    say(f"{'factor':>7} {'code':<11}{'dofs':>7}{'Newton':>8}{'s/incr':>8}{'set-up s':>10}{'solve s':>9}"
        f"{'total s':>9}{'error':>9}  F at 2/4/6 mm (N)")
    for r in results:
        for code in CODES:
            c = r[code]
            if c.get("failed_at_mm") is not None:
                say(f"{r['mesh_factor']:>7.2f} {code:<11}{c['dofs']:>7}  no convergence at {c['failed_at_mm']:g} mm "
                    f"(the increments before it: {c['newton_iterations']} Newton iterations, {c['solve_s']:.2f} s)")
                continue
            at = [float(np.interp(d, c["depths_mm"], c["forces_N"])) for d in REFERENCE_N]
            say(f"{r['mesh_factor']:>7.2f} {code:<11}{c['dofs']:>7}{c['newton_iterations']:>8}"
                f"{c['solve_s'] / c['increments']:>8.3f}{c['setup_s']:>10.2f}{c['solve_s']:>9.2f}"
                f"{c['setup_s'] + c['solve_s']:>9.2f}{100 * c['error']:>8.2f}%  "
                + " / ".join(f"{f:.6f}" for f in at))
    say(f"reference: {' / '.join(f'{f:.6f}' for f in REFERENCE_N.values())} N")
    summary = {}
    for code in CODES:
        within = [r for r in results if r[code]["error"] <= TOLERANCE]
        if within:
            coarsest = max(within, key=lambda r: r["mesh_factor"])
            summary[code] = coarsest[code]["setup_s"] + coarsest[code]["solve_s"]
            say(f"{code}: coarsest mesh within {100 * TOLERANCE:.1f} %: factor {coarsest['mesh_factor']:.2f}, "
                f"{summary[code]:.2f} s after the imports")
        else:
            say(f"{code}: no mesh here within {100 * TOLERANCE:.1f} % (give finer --mesh-factors)")
    ratios = {}
    for code in LIVERFX_FORMULATIONS:
        if code in summary and "felupe" in summary:
            ratios[code] = ratio = summary["felupe"] / summary[code]
            verdict = "met" if ratio >= GOAL_RATIO else f"missed by {GOAL_RATIO / ratio:.2f}x"
            say(f"time to {100 * TOLERANCE:.1f} %, FElupe / {code} ({LIVERFX_FORMULATIONS[code]}): {ratio:.2f} "
                f"(goal at least {GOAL_RATIO:g}): {verdict}")
    summary["ratios"] = ratios
    report.write(args.out, {"import_s": IMPORT_S, "results": results, "time_to_tolerance_s": summary})


if __name__ == "__main__":
    main()
