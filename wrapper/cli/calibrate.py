"""`granseg calibrate [--engine liggghts,yade,reference] [--case test-I|test-II|both] --out DIR`: single impacts of
every material pair against Walton's model (granseg.bench.calibrate)."""
from __future__ import annotations

from ..errors import GransegError


def register(sub):
    p = sub.add_parser("calibrate", help="impact-level calibration chart: every pair, every engine, head-on to "
                                         "grazing, against Walton's model (CSV, PNG, pass/fail table)")
    p.add_argument("--engine", default="liggghts,yade,reference",
                   help="comma-separated engines (default: liggghts,yade,reference)")
    p.add_argument("--case", default="both", help="test-I, test-II, both, or a case TOML path (default both)")
    p.add_argument("--out", default="calibration", help="output folder (CSV, PNG, engine work folders)")
    p.add_argument("--fractions", default=None,
                   help="comma-separated incidences psi_1 / psi_c (psi_c: Walton's sticking/sliding crossover); "
                        "default head-on to grazing, 15 values")
    p.add_argument("--pair", action="append", metavar="A-B",
                   help="restrict to a pair, e.g. A-B or A-bumps (repeatable; default every pair of the case)")
    p.add_argument("--set", action="append", metavar="ENGINE:KEY=VALUE",
                   help="contact knob of one engine, e.g. liggghts:overlap_fraction=0.002 (repeatable)")
    p.set_defaults(func=_run)


def _knobs(items, engines):
    """{engine: {setting: value}} from ENGINE:KEY=VALUE items, each checked against that engine's declared settings
    (granseg.engines.settings) before anything is written."""
    from ..engines import get_engine
    raw = {}
    for item in items or []:
        if ":" not in item or "=" not in item:
            raise GransegError(f"--set expects ENGINE:KEY=VALUE (e.g. yade:steps_per_contact=80), got {item!r}")
        eng, kv = item.split(":", 1)
        k, v = kv.split("=", 1)
        eng = eng.strip()
        if eng not in engines:
            raise GransegError(f"--set {item}: engine '{eng}' is not calibrated here; fix: use one of "
                               f"{', '.join(engines)} or add it to --engine")
        raw.setdefault(eng, {})[k.strip()] = v.strip()
    return {eng: get_engine(eng).knobs_given(kv) for eng, kv in raw.items()}


def _run(args):
    from ..bench.calibrate import DEFAULT_FRACTIONS, ENGINES, calibrate, format_table
    from ..cases import load_case
    engines = [e.strip() for e in args.engine.split(",") if e.strip()]
    bad = [e for e in engines if e not in ENGINES]
    if bad or not engines:
        raise GransegError(f"--engine: unknown engine(s) {bad or engines}; choose from {', '.join(ENGINES)}")
    names = ["test-I", "test-II"] if args.case == "both" else [args.case]
    cases = [load_case(n) for n in names]
    if args.fractions:
        try:
            fractions = [float(f) for f in args.fractions.split(",")]
        except ValueError:
            raise GransegError(f"--fractions must be comma-separated numbers, got {args.fractions!r}") from None
    else:
        fractions = DEFAULT_FRACTIONS
    pairs = None
    if args.pair:
        pairs = []
        for item in args.pair:
            if "-" not in item:
                raise GransegError(f"--pair expects A-B (e.g. A-bumps), got {item!r}")
            pairs.append(tuple(item.split("-", 1)))
    knobs = _knobs(args.set, engines)
    from ..outdir import claim
    claim(args.out, "calibration")
    rows, verdicts = calibrate(cases, engines, args.out, fractions, knobs=knobs, pairs=pairs,
                               progress=lambda m: print(m, flush=True))
    print(format_table(verdicts))
    n_fail = sum(not v.passed for v in verdicts)
    print(f"{len(rows)} impacts, {len(verdicts)} pair/engine checks, {n_fail} failing; "
          f"CSV and PNG in {args.out}")
    return 0
