"""`granseg mesh CASE --scene track|window|box --out DIR`: write the boundary meshes of a scene as binary STL."""
from __future__ import annotations

from ._common import add_case_argument


def register(sub):
    p = sub.add_parser("mesh", help="write the scene's boundaries (rods, strips, walls) as binary STL files [m]")
    add_case_argument(p)
    from ..geometry import Scene
    p.add_argument("--scene", choices=Scene.kinds(), default="track",
                   help="full race track, periodic window, or fully periodic box (no boundaries: writes nothing)")
    p.add_argument("--out", default="meshes", help="output directory (created); default ./meshes")
    p.add_argument("--n-periods", type=int, default=None,
                   help="window only: length in common rod periods (default: nearest to the paper's x2 - x1)")
    p.add_argument("--n-arc", type=int, default=8, help="facets per rod half circle (default 8)")
    p.add_argument("--n-z", type=int, default=1, help="facets along a rod axis (default 1)")
    p.add_argument("--max-edge", type=float, default=4e-3, help="largest side-wall panel edge [m] (default 0.004)")
    p.set_defaults(func=_mesh)


def _mesh(args):
    from ..cases import load_case
    from ..geometry import Scene
    from ..geometry.mesh import read_stl, write_scene_meshes

    case = load_case(args.case)
    scene = Scene.build(args.scene, case, n_periods=args.n_periods)
    from ..outdir import claim
    out = claim(args.out, "meshes")
    paths = write_scene_meshes(case, scene, out, n_arc=args.n_arc, n_z=args.n_z, max_edge=args.max_edge)
    print(f"case {case.name}, scene {scene.kind}: {scene.notes}")
    for line in scene.describe():
        print(line)
    for name, path in paths.items():
        V, F = read_stl(path)
        lo, hi = V.min(axis=0) * 1e3, V.max(axis=0) * 1e3
        print(f"  {str(path):50s} {len(F):6d} triangles {path.stat().st_size / 1024:8.1f} kB  "
              f"x {lo[0]:.2f}..{hi[0]:.2f}  y {lo[1]:.2f}..{hi[1]:.2f}  z {lo[2]:.2f}..{hi[2]:.2f} mm")
    if not paths:
        print(f"  no boundary meshes written: the {scene.kind} scene has no walls or rods")
    return 0
