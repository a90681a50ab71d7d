"""`granseg cases` and `granseg case show CASE`."""
from __future__ import annotations

import json

from ..cases import list_cases, load_case
from ._common import add_case_argument


def register(sub):
    p = sub.add_parser("cases", help="list the built-in cases")
    p.set_defaults(func=_list)
    p = sub.add_parser("case", help="inspect a case")
    csub = p.add_subparsers(dest="case_command", metavar="ACTION", required=True)
    s = csub.add_parser("show", help="print the resolved case with every derived number")
    add_case_argument(s)
    s.add_argument("--json", action="store_true", help="print the canonical case dictionary as JSON")
    s.set_defaults(func=_show)


def _list(args):
    for name, desc in list_cases():
        print(f"{name:10s} {desc}")
    return 0


def _show(args):
    case = load_case(args.case)
    if args.json:
        print(json.dumps(case.to_dict(), indent=1))
        return 0
    c = case.cell
    print(f"case {case.name}: {case.description}")
    print(f"  experiment   U = {case.U} m/s, F = {case.F} Hz, t_dagger = {case.t_dagger}, t0 = {case.t0} s"
          f"   [{case.sources.get('experiment', '')}]")
    for s in case.species:
        print(f"  species {s.name}    {s.material}, r = {s.radius * 1e3:.3f} mm, rho = {s.density:.0f} kg/m^3, "
              f"nu = {s.nu:.3f} (cell), {s.nu_window:.3f} (window)")
    print(f"  cell         L = {c.L * 1e3:g} mm, Y = {c.Y * 1e3:g} mm, Z = {c.Z * 1e3:g} mm, R_inner = "
          f"{c.R_inner * 1e3:g} mm, d = {c.d * 1e3:g} mm, s = {c.s_curve * 1e3:g}/{c.s_straight * 1e3:g} mm "
          f"(curve/straight), chain s = {c.s_chain * 1e3:g} mm, window x = {c.x1 * 1e3:g}-{c.x2 * 1e3:g} mm")
    w = case.walls
    print(f"  walls        camera side (z=+Z/2) {w.camera_side}, far side (z=-Z/2) {w.far_side}, "
          f"bumps {w.bumps}, chain {w.chain}   [{case.sources.get('walls', '')}]")
    gh = case.gravity
    print(f"  gravity      {gh.describe() if gh is not None else 'none (zero gravity)'}")
    print("  impacts (Table 1)               e     mu_f  beta0  e_eff(eq 13)")
    from ..cases import BODY_KEYS, SPECIES_KEYS
    bodies = BODY_KEYS
    for i, a in enumerate(SPECIES_KEYS):
        for b in bodies[i:]:
            im = case.impact(a, b)
            print(f"    {a} - {b:12s} {case.material_of(a):8s}/{case.material_of(b):9s} {im.e:5.2f} {im.mu_f:5.2f} "
                  f"{im.beta0:5.2f}  {im.e_eff:6.3f}")
    print("  derived")
    for k, (v, unit) in case.derived().items():
        print(f"    {k:40s} {v:12.6g} {unit}")
    return 0
