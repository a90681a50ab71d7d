"""YADE adapter: the periodic window (and single impacts) in YADE 2023.02a, with ViscElMat contacts.

YADE's Python is Debian's system python3, not granseg's venv, so YADE runs as an external process
(``yade -n -x script.py``, ``-j N`` threads), exactly like LIGGGHTS. The rendered script reads plain ``.npy``
arrays and a JSON file from ``RUN_DIR/input`` and writes one ``.npy`` frame set per output time into
``RUN_DIR/yade_out``; `collect` converts them into the common ``frames/`` (and ``vtk/``). The adapter follows
granseg.engines.base: precompute (the rod calibration step), prepare_window, execute, collect, impacts.

Contacts (Walton's e, mu_f, beta0 of Table 1, through ``case.impact``) use ``ViscElMat`` with per-pair
``tc, en, et`` and friction angle passed through ``MatchMaker`` objects. YADE builds the contact from them as

    kn = mY (pi^2 + ln^2 en) / tc^2        cn = -2 mY ln(en) / tc
    ks = (2/7) mY (pi^2 + ln^2 et) / tc^2  cs = -(4/7) mY ln(et) / tc

with mY = m1 m2 / (m1 + m2), where a massless body (facet, rod) takes the other body's mass. Against a wall the
real effective mass is the sphere mass m = 2 mY, so naively a wall contact lasts about sqrt(2) tc and gives
e ~ en^(1/sqrt 2). YADE also clips the attractive end of the dashpot force (so e > en) and cancels the shear
force once the normal force vanishes (so beta != et). Rather than patching formulas, `yade_pair_settings` finds,
per pair, the settings (tc, en, et) for which an exact replica of YADE's contact law and leapfrog step
(`replica_impact`) reproduces the targets e and beta0 with the real effective masses; the single-impact tests
check the result against YADE itself. Rods are exact cylinders by default (ChainedCylinder segments, the one
cylinder body that is exact across periodic images in 2023.02a; the script sets their bounds, see
templates/yade/_rods.py.j2): one contact with the exact normal, so the replica's settings hold as they are. The
former faceted rods (setting rod_shape=facets) make a sphere touch two or three facets at once, so for them the
rod calibration (granseg.engines.yade_calibration, an explicit cached step before prepare) corrects the rod
settings once more on YADE impacts averaged over the impact position.
Flat boundaries are thin Box panels shorter than half the periodic length.
"""
from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import re
import tempfile
from dataclasses import dataclass, asdict, field
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from . import hooke as _contact
from ..cases import BODY_KEYS
from ..errors import EngineError, EngineNotFound, GransegError, InstabilityError
from ..geometry.mesh import write_vtk_boundaries
from . import yade_calibration
from .base import Engine, EngineInput, ImpactOutcome, RunStats
from .process import probe_output, run_process
from .settings import Setting
from .yade_calibration import PSI_CAL_FRACTION, ROD_STRIPS

__all__ = ["YadeEngine", "YadePair", "yade_contact_table", "yade_pair_settings", "replica_impact",
           "viscel_constants", "render_template", "YADE_MATERIALS"]

#: Material ids inside every YADE script (index = material id): the two species, then the walls.
YADE_MATERIALS = BODY_KEYS          # one YADE material per body, in the order all engines use

#: fewest time steps per contact the calibration accepts (coarser steps make the impact outcome erratic)
MIN_STEPS_PER_CONTACT = 10.0

#: rod representations (setting 'rod_shape'): exact ChainedCylinder segments, or the faceted hemi-cylinders
ROD_SHAPES = ("cylinder", "facets")
ROD_SHAPE = "cylinder"

#: incoming tangential directions of ImpactSpec.direction
DIRECTIONS = ("curvature", "axis")



# ---------------------------------------------------------------- YADE's contact law, replicated
def viscel_constants(tc, en, et, m_yade):
    """kn [N/m], cn [kg/s], ks [N/m], cs [kg/s] that YADE's Ip2_ViscElMat_ViscElMat_ViscElPhys derives from the
    settings tc [s], en, et [-] for a pair whose YADE mass is m_yade [kg] (m1 m2/(m1+m2), massless -> the other)."""
    ln_n, ln_t = math.log(en), math.log(et)
    kn = m_yade * (math.pi ** 2 + ln_n ** 2) / tc ** 2
    cn = -2.0 * m_yade * ln_n / tc
    ks = 2.0 / 7.0 * m_yade * (math.pi ** 2 + ln_t ** 2) / tc ** 2
    cs = -4.0 / 7.0 * m_yade * ln_t / tc
    return kn, cn, ks, cs


def replica_impact(kn, cn, ks, cs, meff, mu, psi1, dt, vn=1.0, max_steps=1_000_000):
    """One oblique impact under YADE's Law2_ScGeom_ViscElPhys_Basic and leapfrog NewtonIntegrator, in contact
    coordinates (solid spheres: the contact-point tangential motion has mass (2/7) meff).

    Per step, as in YADE: the overlap d comes from the positions; if d < 0 the contact is gone; Fn = kn d + cn g_n,
    set to 0 if negative; the elastic shear force grows by ks dt g_t and is capped at mu Fn (no viscous shear while
    capped, else cs g_t is added); velocities then positions are advanced. The first overlap is half a step of
    approach (mean over impact phases).

    kn, ks [N/m]; cn, cs [kg/s]; meff [kg]; mu [-]; psi1 = |g_t| / |g_n| before impact [-]; dt [s]; vn [m/s].
    Returns (e, beta, duration [s]): normal and tangential restitution of the contact-point velocity.
    """
    gn, gt = vn, psi1 * vn
    d = 0.5 * vn * dt
    fs = 0.0
    inv_m, inv_mt = 1.0 / meff, 3.5 / meff
    steps = 0
    while d >= 0.0 and steps < max_steps:
        fn = kn * d + cn * gn
        if fn < 0.0:
            fn = 0.0
        fs += ks * dt * gt
        cap = mu * fn
        if abs(fs) > cap:
            fs = math.copysign(cap, fs)
            ft = fs
        else:
            ft = fs + cs * gt
        gn -= fn * inv_m * dt
        gt -= ft * inv_mt * dt
        d += gn * dt
        steps += 1
    if steps >= max_steps:
        raise GransegError("YADE contact replica did not separate; the contact settings are degenerate")
    return -gn / vn, (-gt / (psi1 * vn) if psi1 > 0 else float("nan")), steps * dt


@dataclass(frozen=True)
class YadePair:
    """ViscElMat settings of one pair and what they give.

    a, b: body keys (YADE_MATERIALS); i, j: YADE material ids; e, mu, beta0: Walton targets (beta0_used: the
    target after clipping to what the law can reach); meff: real effective mass [kg]; m_yade: the mass YADE uses
    [kg]; tc, en, et: the MatchMaker settings; kn, cn, ks, cs: resulting constants [N/m, kg/s];
    t_contact: real contact duration [s]; e_replica, beta_replica: replica outcomes at psi_cal; max_overlap [m] at
    v_ref; psi_cal: calibration psi_1 [-].
    """
    a: str
    b: str
    i: int
    j: int
    e: float
    mu: float
    beta0: float
    beta0_used: float
    meff: float
    m_yade: float
    tc: float
    en: float
    et: float
    kn: float
    cn: float
    ks: float
    cs: float
    t_contact: float
    e_replica: float
    beta_replica: float
    max_overlap: float
    psi_cal: float


def yade_pair_settings(e, mu, beta0, meff, m_yade, kn, dt, psi_cal):
    """Find ViscElMat settings (tc, en, et) giving restitution e and sticking tangential restitution beta0 for a
    pair of real effective mass meff and YADE mass m_yade [kg], at normal stiffness kn [N/m] and step dt [s].

    Normal: kn is kept, cn is root-found on the replica so that e comes out (this absorbs the clipped attractive
    force, the wall-mass mismatch and the finite step); tc and en then follow from YADE's formulas for m_yade.
    Tangential: with that tc, et is root-found so that the replica's beta at psi_1 = psi_cal equals beta0 (clipped
    to the reachable range [beta(et=0.999)..beta(et=0.001)], noted in beta0_used).
    Returns dict(tc, en, et, kn, cn, ks, cs, t_contact, e_replica, beta_replica, beta0_used).
    """
    def settings_from_cn(cn):
        tc = math.pi / math.sqrt(kn / m_yade - (cn / (2.0 * m_yade)) ** 2)
        en = math.exp(-cn * tc / (2.0 * m_yade))
        return tc, en

    def e_of_cn(cn):
        tc, en = settings_from_cn(cn)
        k, c, _, _ = viscel_constants(tc, en, 0.5, m_yade)
        return replica_impact(k, c, 0.0, 0.0, meff, 0.0, 0.0, dt)[0]

    # cn up to 0.9 of YADE's own critical value keeps the formulas invertible
    cn_max = 0.9 * 2.0 * math.sqrt(kn * m_yade)
    if e >= 1.0:
        cn = 0.0
    else:
        lo, hi = 0.0, cn_max
        if not (e_of_cn(hi) < e < e_of_cn(lo) + 1e-12):
            raise GransegError(f"restitution e = {e} is out of reach of YADE's ViscElMat at this stiffness and step "
                               f"(dt = {dt:.3g} s); fix: check the pair's e in the case (0 < e <= 1), or raise the "
                               "setting 'steps_per_contact'")
        cn = brentq(lambda c: e_of_cn(c) - e, lo, hi, xtol=1e-14 * cn_max + 1e-30, rtol=1e-12)
    tc, en = settings_from_cn(cn)
    en = min(en, 1.0 - 1e-12)

    def beta_of_et(et):
        k, c, ks, cs = viscel_constants(tc, en, et, m_yade)
        return replica_impact(k, c, ks, cs, meff, mu, psi_cal, dt)[1]

    et_lo, et_hi = 1e-3, 0.999
    b_lo, b_hi = beta_of_et(et_lo), beta_of_et(et_hi)
    target = min(max(beta0, b_lo), b_hi)
    if target == b_lo:
        et = et_lo
    elif target == b_hi:
        et = et_hi
    else:
        et = brentq(lambda x: beta_of_et(x) - target, et_lo, et_hi, xtol=1e-12)
    k, c, ks, cs = viscel_constants(tc, en, et, m_yade)
    e_r, b_r, t_contact = replica_impact(k, c, ks, cs, meff, mu, psi_cal, dt)
    return dict(tc=tc, en=en, et=et, kn=k, cn=c, ks=ks, cs=cs, t_contact=t_contact, e_replica=e_r,
                beta_replica=b_r, beta0_used=target)


def yade_contact_table(case, knobs=None, rod_offsets=None):
    """Per-pair ViscElMat settings for a case, and the time step.

    rod_offsets: {(a, b): (de, dbeta)} shifts of the replica's targets for rod pairs, from `calibrate_rod_pairs`
    (YADE's faceted rods give two contacts at once, which the replica does not know about).

    Stiffness follows the same hard-sphere-like criterion as the LIGGGHTS backend (granseg.engines.hooke: largest overlap
    `overlap_fraction` of the smaller radius at `impact_speed_factor` * U, or a prescribed `contact_time`), with the
    real effective mass of each pair; dt = shortest real contact time / `steps_per_contact`.
    knobs: contact knobs (granseg.engines.hooke.CONTACT_SETTINGS); others are ignored here.
    Returns (pairs: list of YadePair, dt [s], notes: list of str).
    """
    k = _contact.resolve_knobs(knobs)
    if float(k["steps_per_contact"]) < MIN_STEPS_PER_CONTACT:
        raise GransegError(f"setting 'steps_per_contact' = {k['steps_per_contact']} is too coarse for YADE's explicit "
                           f"contacts (the calibration needs >= {MIN_STEPS_PER_CONTACT:g} steps per contact); "
                           "fix: use the default 50, or at least 20")
    v_ref = float(k["impact_speed"]) if k["impact_speed"] else float(k["impact_speed_factor"]) * case.U
    entries = _contact.pair_table(case)
    sp = {s.name: s for s in case.species}
    stiff = []
    for p in entries:
        imp = p.impact
        if k["contact_time"]:
            kn = _contact.kn_for_contact_time(p.meff, imp.e, float(k["contact_time"]))
        else:
            kn = _contact.kn_for_overlap(p.meff, imp.e, v_ref, float(k["overlap_fraction"]) * p.r_min)
        stiff.append(kn)
    # first dt from the ideal oscillators, then refined from the replica durations
    t_ideal = [math.pi / math.sqrt(kn / p.meff) for kn, p in zip(stiff, entries)]
    dt = min(t_ideal) / float(k["steps_per_contact"])
    out, notes = [], []
    for p, kn in zip(entries, stiff):
        imp = p.impact
        ma = sp[p.a].mass
        m_yade = ma * sp[p.b].mass / (ma + sp[p.b].mass) if p.b in sp else 0.5 * ma
        psi_cal = PSI_CAL_FRACTION * _contact.psi1_crossover(imp.e, imp.mu_f, imp.beta0)
        de, db = (rod_offsets or {}).get((p.a, p.b), (0.0, 0.0))
        s = yade_pair_settings(min(imp.e + de, 0.999), imp.mu_f, imp.beta0 + db, p.meff, m_yade, kn, dt, psi_cal)
        if abs(s["beta0_used"] - (imp.beta0 + db)) > 1e-9:
            notes.append(f"{p.a}-{p.b}: beta0 = {imp.beta0} is outside what ViscElMat reaches here; "
                         f"using {s['beta0_used']:.4f}")
        w0 = math.sqrt(kn / p.meff)
        out.append(YadePair(a=p.a, b=p.b, i=p.i, j=p.j, e=imp.e, mu=imp.mu_f, beta0=imp.beta0,
                            beta0_used=s["beta0_used"], meff=p.meff, m_yade=m_yade, tc=s["tc"], en=s["en"],
                            et=s["et"], kn=s["kn"], cn=s["cn"], ks=s["ks"], cs=s["cs"], t_contact=s["t_contact"],
                            e_replica=s["e_replica"], beta_replica=s["beta_replica"],
                            max_overlap=v_ref * _contact.max_overlap_factor(imp.e) / w0, psi_cal=psi_cal))
    return out, dt, notes


# ---------------------------------------------------------------- rendering and running
def render_template(name, **context):
    """Render templates/yade/<name> (Jinja2, StrictUndefined) with `context`; returns the script text."""
    import jinja2
    from granseg.templates import template_dir
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(template_dir() / "yade")),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True)
    return env.get_template(name).render(**context)


def _contact_context(case, pairs):
    """Template context shared by every YADE script: material densities and MatchMaker rows."""
    sp = {s.name: s for s in case.species}
    # walls and rods are massless bodies in the scripts: their material density is never used
    densities = [(k, float(sp[k].density) if k in sp else 1000.0) for k in YADE_MATERIALS]
    rows = []
    seen = set()
    for p in pairs:
        rows.append((p.i, p.j, p.tc, p.en, p.et, math.atan(p.mu)))
        seen.add((p.i, p.j))
    # wall-wall pairs never get a contact (boundaries share a mask excluded by avoidSelfInteractionMask and have
    # no geometry functor between them); the entries only keep every MatchMaker lookup defined
    n = len(YADE_MATERIALS)
    tc0 = min(p.tc for p in pairs)
    for i in range(n):
        for j in range(i, n):
            if (i, j) not in seen:
                rows.append((i, j, tc0, 0.5, 0.5, 0.0))
    return dict(materials=list(YADE_MATERIALS), densities=densities, pair_rows=rows)


@functools.lru_cache(maxsize=8)
def _probe(argv):
    """Output of a probe command (cached: precompute and prepare ask for the version)."""
    return probe_output(list(argv), timeout=60)


def _yade_traceback(text, limit=40):
    """The Python traceback (or last lines) in YADE's output, for error messages."""
    lines = text.splitlines()
    for k, line in enumerate(lines):
        if line.startswith("Traceback (most recent call last)"):
            return "\n".join(lines[k:k + limit])
    return "\n".join(lines[-limit:])


def run_yade_script(script, cwd, threads=1, log_path=None, on_line=None, timeout=None):
    """Run `yade -n -x script` (plus `-j threads`) in `cwd` and return its combined output.

    on_line(line) is called for each output line (progress parsing). The output is written to log_path (default:
    a temporary file, removed afterwards). timeout [s]: stop YADE past it. Raises EngineNotFound if the command is
    missing and EngineError with YADE's traceback if the script fails.
    """
    eng = YadeEngine()
    eng.check_available()
    cmd = eng.command() + ["-n", "-j", str(int(threads)), "-x", str(script)]
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", str(int(threads)))
    # Spinning OpenMP workers collapse when the machine is busier than its cores (measured, Test II window, 2
    # threads at a load of 7 on 2 cores: 27.5 s spinning vs 5.0 s passive); a user may export another policy.
    env.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    # YADE's Python writes to a file, not a terminal: unbuffered, so progress lines arrive as they are printed
    env["PYTHONUNBUFFERED"] = "1"
    with contextlib.ExitStack() as stack:
        if log_path is None:
            tmp = stack.enter_context(tempfile.TemporaryDirectory(prefix="granseg-yade-"))
            log = Path(tmp) / "log.txt"
        else:
            log = Path(log_path)
        try:
            fin = run_process(cmd, cwd, log, on_line=on_line, timeout=timeout, env=env)
        except FileNotFoundError:
            raise EngineNotFound(f"engine 'yade': command '{cmd[0]}' not found. Fix: apt-get install yade, or set "
                                 "GRANSEG_YADE_COMMAND to the full command") from None
        text = log.read_text(errors="replace")
    if fin.timed_out:
        raise EngineError(f"YADE ran longer than {timeout} s and was stopped; output tail:\n{_yade_traceback(text)}")
    rc = fin.returncode
    if rc != 0 or "Traceback (most recent call last)" in text:
        where = f" (full output: {log_path})" if log_path else ""
        raise EngineError(f"YADE script {script} failed with exit code {rc}{where}:\n{_yade_traceback(text)}")
    return text


# ---------------------------------------------------------------- single impacts
def impact_outcome(rec, spec, radii):
    """Walton's e and beta of one measured impact (walton_model.md).

    g = v1 - v2 - (r1 w1 + r2 w2) x n, n from the target to the sphere; e = -n.g'/n.g, beta = -t.g'/t.g with t the
    unit tangential direction of the incoming g. Returns (e, beta, psi1).
    """
    n = np.asarray(spec["n"], float)
    r1 = radii[spec["sphere"]]

    def g(state1, state2):
        v1, w1 = np.asarray(state1["vel"]), np.asarray(state1["angVel"])
        if state2 is None:
            return v1 - np.cross(r1 * w1, n)
        r2 = radii[spec["other"]]
        v2, w2 = np.asarray(state2["vel"]), np.asarray(state2["angVel"])
        return v1 - v2 - np.cross(r1 * w1 + r2 * w2, n)

    g0 = np.asarray(spec["v"], float)               # target at rest, no spin before
    g1 = g(rec["sphere"], rec.get("other"))
    gt0 = g0 - n * (g0 @ n)
    t = gt0 / np.linalg.norm(gt0) if np.linalg.norm(gt0) > 0 else np.zeros(3)
    e = -(g1 @ n) / (g0 @ n)
    beta = -(g1 @ t) / (g0 @ t) if np.linalg.norm(gt0) > 0 else float("nan")
    return float(e), float(beta), float(np.linalg.norm(gt0) / abs(g0 @ n))


def run_impacts(case, impacts, workdir, knobs=None, vn=None, rod_strips=None, rod_offsets=None, rod_shape=None):
    """Run a batch of single impacts in one YADE process and measure e and beta of each.

    impacts: list of dicts with keys sphere ("A"/"B"), target ("A"/"B" for a free sphere at rest, or a wall key:
    "bumps"/"chain" -> rod of diameter case.cell.d along z as in the window (rod_shape: "cylinder" or "facets",
    default the setting of knobs, else ROD_SHAPE), "camera_side"/"far_side" -> flat facet), psi1 [-]
    (|g_t|/|g_n| before impact), optional phi [rad] (azimuth of the normal in the xy plane, default pi/2: the crest
    of a rod), direction ("axis", the default: tangential velocity along z; "curvature": in the xy plane, along
    n x z), for a rod z [m] (impact point along the rod axis, |z| < 5 r), and, for
    a flat wall, box (True: thin Box panels, as in the window; False: facets) and edge_offset [m]: hit two
    coplanar panels this far from their shared edge (default: one panel). vn: normal approach speed [m/s] (default 2U).
    Returns list of dicts: the spec plus e, beta, psi1, max_contacts (largest number of simultaneous contacts) and
    the final-normal, energy-balance and spin measures of `final_measures`.
    """
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    pairs, dt, _ = yade_contact_table(case, knobs, rod_offsets=rod_offsets)
    sp = {s.name: s for s in case.species}
    radii = {k: s.radius for k, s in sp.items()}
    vn = 2.0 * case.U if vn is None else float(vn)
    r_max = max(radii.values())
    specs = []
    for k, im in enumerate(impacts):
        phi = float(im.get("phi", math.pi / 2))
        n = np.array([math.cos(phi), math.sin(phi), 0.0])
        direction = im.get("direction", "axis")
        if direction not in DIRECTIONS:
            raise GransegError(f"impact direction '{direction}' unknown; use one of {list(DIRECTIONS)}")
        t = np.array([0.0, 0.0, 1.0]) if direction == "axis" else np.array([n[1], -n[0], 0.0])
        v = -vn * n + float(im["psi1"]) * vn * t
        origin = np.array([30.0 * r_max * k, 0.0, 0.0])   # impacts far apart along x
        target = im["target"]
        spec = dict(sphere=im["sphere"], n=n.tolist(), t=t.tolist(), v=v.tolist(), psi1=float(im["psi1"]),
                    t_pre=3.0 * dt)
        if target in sp:
            spec.update(target="sphere", other=target, contact=origin.tolist())
        elif target in _contact.ROD_KEYS:
            R = 0.5 * case.cell.d
            z = np.array([0.0, 0.0, float(im.get("z", 0.0))])
            spec.update(target="rod", axis=origin.tolist(), rod_radius=R, gap=0.0,
                        contact=(origin + R * n + z).tolist(), mat=YADE_MATERIALS.index(target))
        elif target in _contact.WALL_KEYS:
            spec.update(target="plane", contact=origin.tolist(), mat=YADE_MATERIALS.index(target),
                        edge_offset=im.get("edge_offset"), box=bool(im.get("box", False)))
        else:
            raise GransegError(f"impact target '{target}' unknown; use A, B or one of {list(_contact.WALL_KEYS)}")
        specs.append(spec)
    t_max = max(p.t_contact for p in pairs)
    steps = int(math.ceil((6.0 * dt + 2.5 * t_max) / dt))
    ctx = _contact_context(case, pairs)
    strips = int(rod_strips or (knobs or {}).get("rod_strips") or ROD_STRIPS)
    shape = rod_shape or (knobs or {}).get("rod_shape") or ROD_SHAPE
    if shape not in ROD_SHAPES:
        raise GransegError(f"rod_shape '{shape}' unknown; use one of {list(ROD_SHAPES)}")
    script = render_template("impact.py.j2", impacts=specs, dt=dt, steps=steps, out_file="impacts_out.json",
                             rod_strips=strips, rod_shape=shape,
                             species={k: (radii[k], YADE_MATERIALS.index(k)) for k in radii},
                             script_name="impact.py", yade_version="2023.02a",
                             **ctx)
    (workdir / "impact.py").write_text(script)
    run_yade_script("impact.py", workdir, threads=1, log_path=workdir / "log.txt", timeout=600)
    recs = json.loads((workdir / "impacts_out.json").read_text())
    out = []
    for spec, rec in zip(specs, recs):
        e, beta, psi1 = impact_outcome(rec, spec, radii)
        row = {**spec, "e": e, "beta": beta, "psi1": psi1, "max_contacts": rec["max_contacts"],
               **final_measures(rec, spec, case)}
        if spec["target"] == "rod":
            row["normal_turn_deg"], row["energy_vs_walton"] = rod_normal_turn(rec, spec, radii, case)
        out.append(row)
    return out


def final_measures(rec, spec, case):
    """The measures a soft contact needs besides the first-touch e and beta (as liggghts.measure_impacts):
    e_final, psi2_final along the final normal (the line of centres at separation, traced back from the free
    flight after it; flat walls keep n), e_energy (the e Walton's operator needs to dissipate the measured kinetic
    energy, translational + rotational, given psi2_final) and impulse_spin (the friction impulse from the sphere's
    spin change, (7/2) J_t / (m* |g_n|), Walton's psi1 - psi2: it does not depend on the normal). Incoming state
    from the spec (target at rest, no spin). Returns a dict of those four [-] (NaN where no separation is found)."""
    from ..walton import energy_restitution
    from .liggghts import _separation_normal
    sp = {s.name: s for s in case.species}
    s1 = sp[spec["sphere"]]
    m1, r1 = s1.mass, s1.radius
    n, t_hat, v0 = (np.asarray(spec[k], float) for k in ("n", "t", "v"))
    x1, v1, w1 = (np.asarray(rec["sphere"][k], float) for k in ("pos", "vel", "angVel"))
    gn0 = float(v0 @ n)
    psi1 = float(np.linalg.norm(v0 - n * gn0) / abs(gn0))
    if spec["target"] == "sphere":
        s2 = sp[spec["other"]]
        m2, r2 = s2.mass, s2.radius
        x2, v2, w2 = (np.asarray(rec["other"][k], float) for k in ("pos", "vel", "angVel"))
        meff = m1 * m2 / (m1 + m2)
        vc = (m1 * v1 + m2 * v2) / (m1 + m2)
        ek1 = (0.5 * m1 * (v1 - vc) @ (v1 - vc) + 0.5 * m2 * (v2 - vc) @ (v2 - vc)
               + 0.2 * (m1 * r1 * r1 * w1 @ w1 + m2 * r2 * r2 * w2 @ w2))
        nf = _separation_normal(x1 - x2, v1 - v2, r1 + r2, False)
        spin = lambda nn: np.cross(r1 * w1 + r2 * w2, nn)                  # noqa: E731
        vrel = v1 - v2
    else:
        w2, meff = np.zeros(3), m1
        ek1 = 0.5 * m1 * v1 @ v1 + 0.2 * m1 * r1 * r1 * w1 @ w1
        nf = (_separation_normal(x1 - np.asarray(spec["axis"], float), v1, spec["rod_radius"] + r1, True)
              if spec["target"] == "rod" else n)
        spin = lambda nn: np.cross(r1 * w1, nn)                            # noqa: E731
        vrel = v1
    ek0 = 0.5 * meff * float(v0 @ v0)
    j_spin = 3.5 * 0.4 * m1 * r1 * float(np.linalg.norm(w1)) / (meff * abs(gn0))
    if nf is None:
        return dict(e_final=float("nan"), psi2_final=float("nan"), e_energy=float("nan"), impulse_spin=j_spin)
    gf = vrel - spin(nf)
    tf = t_hat - (t_hat @ nf) * nf
    tf = tf / np.linalg.norm(tf)
    psi2_f = float((gf @ tf) / abs(gn0))
    return dict(e_final=float(-(gf @ nf) / gn0), psi2_final=psi2_f,
                e_energy=energy_restitution(psi1, psi2_f, (ek0 - ek1) / (0.5 * meff * gn0 * gn0)),
                impulse_spin=j_spin)


def rod_normal_turn(rec, spec, radii, case):
    """How far the contact normal of a rod impact turned between first touch and separation, and the kinetic
    energy after the impact (translation + spin) over what Walton's operator gives for the same incoming velocity
    (e, beta(psi_1) of the pair). A sphere sliding across a rod's curvature during a soft contact meets the rod
    over a range of normals, so e and beta measured about the first-touch normal mix normal and tangential
    motion; the energy ratio does not depend on a normal. Returns (turn [deg], energy ratio [-])."""
    from ..walton import walton_beta
    n0 = np.asarray(spec["n"], float)
    p = np.asarray(rec["sphere"]["pos"], float) - np.asarray(spec["axis"], float)
    p[2] = 0.0
    n1 = p / np.linalg.norm(p)
    turn = math.degrees(math.acos(max(-1.0, min(1.0, float(n0 @ n1)))))
    sp = {s.name: s for s in case.species}[spec["sphere"]]
    m, r = sp.mass, sp.radius
    inertia = 0.4 * m * r * r
    imp = case.impact(spec["sphere"], BODY_KEYS[spec["mat"]])
    g0 = np.asarray(spec["v"], float)
    gn0, gt0 = g0 @ n0, g0 - n0 * (g0 @ n0)
    psi1 = float(np.linalg.norm(gt0) / abs(gn0))
    beta = float(walton_beta(psi1, imp.e, imp.mu_f, imp.beta0)) if psi1 > 0 else 0.0
    # Walton: g_n' = -e g_n; g_t' = -beta g_t; a solid sphere on a fixed body takes 2/7 of the tangential change
    # in v and the rest in spin (no initial spin)
    v_n, v_t = -imp.e * gn0, gt0 + (2.0 / 7.0) * (-beta - 1.0) * gt0
    dv_t = v_t - gt0
    w = m * np.linalg.norm(dv_t) * r / inertia
    ke_w = 0.5 * m * (v_n ** 2 + float(v_t @ v_t)) + 0.5 * inertia * w ** 2
    v1, w1 = np.asarray(rec["sphere"]["vel"]), np.asarray(rec["sphere"]["angVel"])
    ke = 0.5 * m * float(v1 @ v1) + 0.5 * inertia * float(w1 @ w1)
    return turn, ke / ke_w


def calibrate_rod_pairs(case, knobs, workdir, iterations=2):
    """The rod correction on YADE itself (granseg.engines.yade_calibration.calibrate, with this module's
    `run_impacts`); knobs: YADE settings (defaults for the rest). Returns (offsets, history)."""
    return yade_calibration.calibrate(case, YadeEngine().resolve_knobs(knobs), workdir, run_impacts, iterations)


def _rod_correction(knobs):
    """Whether the rod calibration step applies: faceted rods only (cylinders give one exact contact)."""
    return bool(knobs["rod_calibration"]) and knobs["rod_shape"] == "facets"


# ---------------------------------------------------------------- the engine adapter
@dataclass
class YadeInput(EngineInput):
    """What prepare wrote for YADE and execute/collect read back. script: the window script, relative to the run
    (YADE runs from the run directory); dt [s], n_steps, frame_every (steps between frames), threads (-j N);
    vtk: write VTK files of particles and boundaries; notes: contact-table remarks; out_dir: YADE's own frame
    folder, relative to the run (converted into frames/ by collect)."""
    script: str
    dt: float
    n_steps: int
    frame_every: int
    threads: int = 1
    vtk: bool = True
    notes: list = field(default_factory=list)
    out_dir: str = "yade_out"

    def input_file(self, run):
        """The file a user opens to see the engine's input (`granseg deck`)."""
        return run.path / self.script


class YadeEngine(Engine):
    """YADE backend of `granseg run --engine yade --scene window` (the full track is not available in YADE)."""
    name = "yade"
    command_env = "GRANSEG_YADE_COMMAND"
    default_command = "yade"
    install_hint = "apt-get install yade (Debian/Ubuntu package 'yade')"
    Input = YadeInput
    settings = [
        *_contact.CONTACT_SETTINGS,
        Setting("np", "int", 1, "YADE threads (-j N, --np); at most the machine's cores unless --oversubscribe",
                ge=1),
        Setting("n_frames", "int", 100, "output frames over the run (ignored if output_interval is set)", ge=1),
        Setting("output_interval", "float", None, "time between frames; default duration / n_frames", "s", gt=0,
                optional=True),
        Setting("rod_shape", "choice", ROD_SHAPE,
                "rods as exact cylinders (one contact) or as faceted hemi-cylinders (the former default)",
                choices=ROD_SHAPES),
        Setting("rod_strips", "int", ROD_STRIPS, "facets only: strips per rod half-circle (edges on the cylinder)",
                ge=1),
        Setting("rod_calibration", "bool", True,
                "facets only: correct rod-pair settings on YADE impacts before the run (about 12 s, cached)"),
        # YADE's default 0.5 is 5x slower
        Setting("verlet_fraction", "float", 0.1, "collider bound enlargement / smallest radius", gt=0, le=1),
        Setting("panel_fraction", "float", 0.45,
                "wall panel length / Lx (below 0.5: YADE's periodic collider)", gt=0, lt=0.5),
        Setting("vtk", "bool", True, "write vtk/particles_NNNNNN.vtu for each frame"),
        Setting("max_overlap_fraction", "float", 0.2,
                "abort if any overlap exceeds this fraction of the smaller radius", gt=0),
    ]

    def estimate(self, case, scene, n_spheres, duration_s, knobs):
        """Frames, output bytes, memory and wall time before a run starts: a frame file 92 B/sphere, YADE's own
        frame file ~100 B/sphere, a VTK file 100 B/sphere; time at the measured 2.7e6 particle-steps/s (README,
        one thread) and the contact model's dt (which also checks the contact settings against the case now);
        memory about 3 kB/sphere plus 0.3 GB (not measured per sphere)."""
        if case.gravity is not None:   # the YADE scripts run at zero gravity: refuse rather than drop it
            raise GransegError(f"case {case.name} has a [gravity] history ({case.gravity.model}), which the YADE "
                               "engine does not take; fix: use --engine reference or --engine liggghts")
        dt = _contact.hooke_parameters(case, knobs).dt
        if knobs["output_interval"]:
            n_frames = int(duration_s / knobs["output_interval"]) + 2
        else:
            n_frames = knobs["n_frames"] + 1
        out = n_frames * ((192.0 + (100.0 if knobs["vtk"] else 0.0)) * n_spheres + 2000)
        time_s = n_spheres * duration_s / dt / 2.7e6
        knob = "output_interval" if knobs["output_interval"] else "n_frames"
        return dict(n_frames=n_frames, output_bytes=out, output_knob=knob, mem_bytes=0.3e9 + 3e3 * n_spheres,
                    time_s=time_s, dt_s=dt)

    def scene_hint(self, kind):
        return "the full race track is not available in YADE" if kind == "track" else ""

    def version(self):
        """YADE's version from `yade --version` (run in a temporary directory; cached per command), or ''."""
        m = re.search(r"Yade version:\s*(\S+)", _probe(tuple(self.command()) + ("--version",)))
        return m.group(1) if m else ""

    # ---- protocol (granseg.engines.base) ----
    def precompute(self, run, job, progress=True):
        """The rod calibration (granseg.engines.yade_calibration), cached, before prepare; its result is copied
        into input/rod_calibration.json for prepare. Nothing for cylinder rods (one exact contact: the replica's
        settings hold as they are) or when the setting rod_calibration is false."""
        if not _rod_correction(job.knobs):
            return
        with open(run.log_path, "a") as log:
            res = yade_calibration.ensure(job.case, job.knobs, self.version(), run.input_dir / "rod_calibration",
                                          run_impacts, log=log, progress=progress)
        (run.input_dir / yade_calibration.RUN_FILE).write_text(res.to_json())

    def prepare_window(self, run, job):
        """Render input/window.py and write input/spheres.npy, ids.npy, species.npy and contacts.json. Paths inside
        the script are relative to the run directory (run it from there). The rod correction is read from the
        calibration step's result (`precompute`).

        job.state: the initial State (x, v, omega (N, 3); species, radius, id (N,)), in window coordinates."""
        case, scene, state, k = job.case, job.scene, job.state, job.knobs
        frac = k["panel_fraction"]
        cal = (yade_calibration.RodCalibration.load(run) if _rod_correction(k)
               else yade_calibration.RodCalibration())
        pairs, dt, notes = yade_contact_table(case, k, rod_offsets=cal.offsets)
        n_steps = max(1, int(round(job.duration_s / dt)))
        if k["output_interval"]:
            frame_every = max(1, int(round(float(k["output_interval"]) / dt)))
        else:
            n_frames = k["n_frames"]
            frame_every = max(1, n_steps // n_frames)
            n_steps = frame_every * max(1, int(round(n_steps / frame_every)))   # last step is a frame step
        x = np.asarray(state.x, float)
        if len(x) == 0:
            raise GransegError("the initial state holds no spheres; fix: check the case volume fractions")
        cols = np.column_stack([x, np.asarray(state.v, float), np.asarray(state.omega, float),
                                np.asarray(state.radius, float), np.asarray(state.species, float)])
        inp = run.input_dir
        np.save(inp / "spheres.npy", cols)
        np.save(inp / "ids.npy", np.asarray(state.id, np.int64))
        np.save(inp / "species.npy", np.asarray(state.species, np.int8))
        out = YadeInput(script="input/window.py", dt=dt, n_steps=n_steps, frame_every=frame_every,
                        threads=k["np"], vtk=bool(k["vtk"]), notes=notes)
        out_dir = run.path / out.out_dir
        out_dir.mkdir(exist_ok=True)
        for f in out_dir.glob("frame_*"):
            f.unlink()
        cell_factor = 3.0
        Ly = cell_factor * (scene.Y + 2.0 * scene.d)
        Lz = cell_factor * (scene.Z + 2.0 * scene.d)
        r_min = float(np.min(state.radius))
        ctx = _contact_context(case, pairs)
        script = render_template(
            "window.py.j2", case_name=case.name, yade_version=self.version() or "2023.02a",
            script_name="window.py", cell_factor=cell_factor, Lx=scene.Lx, Ly=Ly, Lz=Lz, Y=scene.Y, Z=scene.Z,
            d=scene.d, U=scene.U, y_off=0.5 * (Ly - scene.Y), z_off=0.5 * Lz, dt=dt, n_steps=n_steps,
            frame_every=frame_every, out_dir=out.out_dir, max_overlap=float(k["max_overlap_fraction"]) * r_min,
            stationary_x=[float(v) for v in scene.stationary_x], chain_x0=[float(v) for v in scene.chain_x0],
            n_panels=int(math.ceil(1.0 / frac)), spheres_file="input/spheres.npy", rod_strips=int(k["rod_strips"]),
            rod_shape=k["rod_shape"],
            verlet_fraction=float(k["verlet_fraction"]),
            **ctx)
        (inp / "window.py").write_text(script)
        (inp / "contacts.json").write_text(json.dumps(
            {"dt": dt, "notes": notes, "pairs": [asdict(p) for p in pairs],
             "psi_cal_fraction": PSI_CAL_FRACTION,
             "rod_offsets": {f"{a}-{b}": v for (a, b), v in cal.offsets.items()}, "rod_cache_hit": cal.cache_hit,
             "rod_calibration_history": cal.history}, indent=1))
        return out

    def execute(self, run, inp, progress=True):
        """Run the window script under YADE with a tqdm progress bar fed by the script's GRANSEG-PROGRESS lines.
        On a failure or an interrupt the frames YADE finished are converted into frames/ before it is raised."""
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=inp.n_steps, unit="step", desc=f"yade {run.path.name}", leave=True, dynamic_ncols=True)
        pat = re.compile(r"GRANSEG-PROGRESS iter (\d+) of (\d+)")

        def on_line(line):
            m = pat.search(line)
            if m and bar is not None:
                bar.n = int(m.group(1))
                bar.refresh()

        try:
            run_yade_script(run.path / inp.script, run.path, threads=inp.threads, log_path=run.log_path,
                            on_line=on_line)
        except KeyboardInterrupt:
            try:
                self._record_stats(run, self.collect(run, inp))
            except Exception:   # noqa: BLE001 -- the interrupt is the one to report
                pass
            raise
        except EngineError:
            try:
                self._record_stats(run, self.collect(run, inp))
            except GransegError:
                pass
            log = run.log_path.read_text() if run.log_path.exists() else ""
            m = re.search(r"GRANSEG-INSTABILITY (.*)", log)
            if m:
                raise InstabilityError(m.group(1).strip(), "steps_per_contact",
                                       "raise it (smaller dt) or lower overlap_fraction") from None
            raise
        finally:
            if bar is not None:
                bar.close()

    def collect(self, run, inp):
        """Convert YADE's frames (out_dir/frame_NNNNNN.npy + .json time) into frames/ (and vtk/, with the scene's
        boundaries at each frame time). Returns RunStats from YADE's stats.json (its figures also as yade_*)."""
        out_dir = run.path / inp.out_dir
        files = sorted(out_dir.glob("frame_*[0-9].npy"))
        if not files:
            raise EngineError(f"YADE wrote no frames into {out_dir}; see {run.log_path}")
        ids = np.load(run.input_dir / "ids.npy")
        species = np.load(run.input_dir / "species.npy")
        radius = np.load(run.input_dir / "spheres.npy")[:, 9]
        scene = run.scene if inp.vtk else None
        for i, f in enumerate(files):
            a = np.load(f)
            t = json.loads(f.with_suffix(".json").read_text())["t"]
            idx = run.write_frame(t, a[:, 0:3], a[:, 3:6], a[:, 6:9], species, radius, ids, index=i)
            if inp.vtk:
                run.write_vtk_particles(idx, run.frame(idx))
                write_vtk_boundaries(run.vtk_dir / f"boundaries_{idx:06d}.vtu", scene, t=t)
        stats_path = out_dir / "stats.json"
        st = json.loads(stats_path.read_text()) if stats_path.exists() else {}
        # the frames now live in frames/; the raw YADE output is a duplicate
        for f in out_dir.glob("frame_*"):
            f.unlink()
        if not any(out_dir.iterdir()):
            out_dir.rmdir()
        return RunStats(steps=st.get("steps"), engine_wall_s=st.get("wall_s"), n_frames=len(files),
                        n_spheres=st.get("n_spheres"), extra={f"yade_{k}": v for k, v in st.items()})

    # ---- single impacts (granseg.bench.calibrate) ----
    def impacts(self, case, specs, workdir, knobs=None):
        """Single impacts in YADE (one process per approach speed): spheres, rods as the window's rods (setting
        rod_shape: exact cylinders by default; faceted rods with the window's rod correction, from its cache) and
        flat walls as the window's thin Box panels. ImpactSpec.direction sets the incoming tangential velocity: "curvature" in the
        x-y plane (+x at a rod's crest, along n x z), "axis" along z; ImpactSpec.position_deg turns a rod's
        first-touch normal from the crest by that angle in the x-y plane, positive towards where g_t points (the
        convention of base.ImpactSpec; GransegError for other bodies). Returns
        one ImpactOutcome per ImpactSpec, with the measured psi1, beta and the most simultaneous contacts in
        `extra`."""
        k = self.resolve_knobs(knobs)
        rows = []
        for s in specs:
            if s.direction not in DIRECTIONS:
                raise GransegError(f"impact direction '{s.direction}' is unknown; fix: use one of {list(DIRECTIONS)}")
            if s.position_deg and s.b not in _contact.ROD_KEYS:
                raise GransegError(f"impact position_deg = {s.position_deg} on '{s.b}': positions are for rods only; "
                                   "fix: use position_deg 0 for spheres and flat walls")
            if not -90.0 < s.position_deg < 90.0:
                raise GransegError(f"impact position_deg = {s.position_deg} is off the rod's gap-facing half; fix: "
                                   "use an angle between -90 and 90 deg from the crest")
            rows.append(dict(sphere=s.a, target=s.b, psi1=s.psi1, box=True, direction=s.direction,
                             phi=math.radians(90.0 - s.position_deg)))   # + : towards +x, where g_t points (base.ImpactSpec)
        offsets = {}
        if _rod_correction(k) and any(s.b in _contact.ROD_KEYS for s in specs):
            offsets = yade_calibration.ensure(case, k, self.version(), Path(workdir) / "rod_calibration",
                                              run_impacts).offsets
        out = [None] * len(specs)
        speeds = sorted({s.speed for s in specs}, key=lambda v: -1.0 if v is None else v)
        for j, speed in enumerate(speeds):
            idx = [i for i, s in enumerate(specs) if s.speed == speed]
            wd = Path(workdir) if len(speeds) == 1 else Path(workdir) / f"speed{j}"
            res = run_impacts(case, [rows[i] for i in idx], wd, knobs=k, vn=speed, rod_offsets=offsets)
            for i, r in zip(idx, res):
                psi1 = r["psi1"]
                out[i] = ImpactOutcome(specs[i], e=r["e"], psi2=-r["beta"] * psi1 if psi1 > 0 else 0.0,
                                       extra={"psi1": psi1, "beta": r["beta"], "max_contacts": r["max_contacts"],
                                              "rod_shape": k["rod_shape"],
                                              **{q: r[q] for q in ("normal_turn_deg", "energy_vs_walton", "e_final",
                                                                   "psi2_final", "e_energy", "impulse_spin")
                                                 if q in r}})
        return out
