"""Stability map: run every probe of granseg.bench.stability.DEFAULT_PROBES and record, per probe, whether
the run finished, which detection fired (error class and knob), and the frames' energy growth, overlaps and
multi-contacts; completed runs crossing the limits are flagged as missed detections.

    .venv/bin/python benchmarks/bench_stability.py [--probe NAME ...]

Writes benchmarks/results/stability.csv and stability.json; with --probe, only the named probes are rerun and
their rows replace the old ones (the others stay, each with its own "date").
"""
import argparse
import json
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--probe", action="append")
    ap.add_argument("--work", default="/tmp/granseg_bench_stability")
    args = ap.parse_args()
    from granseg.bench.calibrate import write_csv
    from granseg.bench.stability import (DEFAULT_PROBES, ENERGY_GROWTH_LIMIT, OVERLAP_LIMIT, merge_rows,
                                         stability_map)
    t0 = time.time()
    rows = stability_map(DEFAULT_PROBES, args.work, names=set(args.probe) if args.probe else None,
                         progress=lambda m: print(m, flush=True))
    date = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    for r in rows:
        r["date"] = date
    old_json = RESULTS / "stability.json"
    if args.probe and old_json.exists():
        rows = merge_rows(json.loads(old_json.read_text()), rows)
    RESULTS.mkdir(exist_ok=True)
    write_csv(RESULTS / "stability.csv", [{k: (json.dumps(v) if isinstance(v, dict) else v) for k, v in r.items()}
                                          for r in rows])
    (RESULTS / "stability.json").write_text(json.dumps(
        dict(benchmark="stability map", energy_growth_limit=ENERGY_GROWTH_LIMIT, overlap_limit=OVERLAP_LIMIT,
             total_wall_s=time.time() - t0, date=date, rows=rows),
        indent=1, default=str))
    for r in rows:
        print(f"{r['name']:28s} {r['status']:11s} {r['detected_by'] or '-':36s} t+={r['t_dagger_reached']:.3g} "
              f"maxovl={100 * r['max_overlap']:.3g}% multi={r['multi_contact_fraction']:.3g} "
              f"{'MISSED: ' + r['undetected'] if r['undetected'] else ''}")


if __name__ == "__main__":
    main()
