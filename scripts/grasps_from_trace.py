#!/usr/bin/env python3
"""The first grasp of each rollout, from `volt deploy --trace` (standard library only).

For every rollout in a trace: the period at which the gripper's target first closes and stays
closed for a while (0.75 s), the finger gap then, the joint-space speed of the arm over the
0.2 s before the close, and the outcome from `volt deploy --json`'s report of the same run. The gap tells the grasp:
about the object's width (pick-and-place's cup is a cylinder 60 mm across) when the fingers
close across its centre, less when they close on a chord off its centre (or on its rim), more
when the object is held tilted, and almost nothing when they close on air.

    volt deploy --policy P --robot sim --task pick-and-place --seeds 20000..20020 … \
        --json --trace TRACE.csv > REPORT.json
    python3 scripts/grasps_from_trace.py TRACE.csv REPORT.json [--label TEXT] [--object-width-m 0.06]

Prints one line per rollout, then a JSON summary (counts of each kind of first grasp by
outcome, the median speeds) for docs/results/ablations/<task>/.
"""

import argparse
import collections
import csv
import json
import statistics
import sys

PERIOD_S = 0.05  # the trace's 20 Hz control period


def first_grasps(trace_path, closed_below_m, settle_s):
    """(seed, period index of the first close or None, gap after settle_s, speed before) per rollout."""
    by_seed = collections.defaultdict(list)
    with open(trace_path, newline="") as f:
        for row in csv.DictReader(f):
            by_seed[row["seed"]].append(row)
    settle = round(settle_s / PERIOD_S)
    lookback = round(0.2 / PERIOD_S)
    for seed, rows in sorted(by_seed.items()):
        closed = [bool(r["target_gripper_m"]) and float(r["target_gripper_m"]) < closed_below_m for r in rows]
        # The first close that lasts settle_s (a target that closes for a period or two and
        # opens again grasps nothing).
        i = next((i for i in range(len(rows) - settle) if all(closed[i : i + settle + 1])), None)
        if i is None:
            yield seed, None, None, None
            continue
        gap = float(rows[i + settle]["gripper_m"])
        joints = lambda j: [float(rows[j][f"q{k}_rad"]) for k in range(1, 8)]
        before = max(i - lookback, 0)
        speed = sum((a - b) ** 2 for a, b in zip(joints(i), joints(before))) ** 0.5 / max((i - before) * PERIOD_S, PERIOD_S)
        yield seed, i, gap, speed


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trace")
    parser.add_argument("report")
    parser.add_argument("--label", default="")
    parser.add_argument("--closed-below-m", type=float, default=0.02, help="a gripper target below this closes")
    parser.add_argument("--object-width-m", type=float, default=0.06, help="the grasped object's width across the fingers")
    parser.add_argument("--centred-within-m", type=float, default=0.003, help="a gap this close to the width is a centred grasp")
    parser.add_argument("--missed-below-m", type=float, default=0.005, help="a gap below this closed on air")
    parser.add_argument("--settle-s", type=float, default=0.75, help="how long the target stays closed, and when the gap is read")
    args = parser.parse_args()
    try:
        with open(args.report) as f:
            outcome = {str(r["seed"]): r for r in json.load(f)}
    except (ValueError, OSError, KeyError, TypeError) as e:
        sys.exit(f"{args.report}: not a `volt deploy --json` report ({e})")

    def kind(gap):
        if gap is None:
            return "never closes"
        if gap < args.missed_below_m:
            return "missed"
        return "centred" if abs(gap - args.object_width_m) <= args.centred_within_m else "off-centre"

    try:
        grasps = list(first_grasps(args.trace, args.closed_below_m, args.settle_s))
    except (OSError, KeyError, ValueError) as e:
        sys.exit(f"{args.trace}: not a `volt deploy --trace` CSV ({type(e).__name__}: {e}; it needs the columns seed, q1_rad…q7_rad, gripper_m, target_gripper_m)")
    counts = collections.Counter()
    speeds = collections.defaultdict(list)
    for seed, period, gap, speed in grasps:
        if seed not in outcome:
            sys.exit(f"{args.report}: no rollout of seed {seed} (the trace and the report must be of the same run)")
        success = bool(outcome[seed]["success"])
        grasp = kind(gap)
        counts[f"{grasp}, {'success' if success else 'failure'}"] += 1
        if speed is not None:
            speeds[grasp].append(speed)
        shown = "-" if gap is None else f"period {period}, gap {gap * 1000:.1f} mm, {speed:.2f} rad/s before"
        print(f"{seed} {grasp:12} {shown} -> {'success' if success else outcome[seed]['failure']}")
    summary = {
        "label": args.label,
        "object_width_m": args.object_width_m,
        "centred_within_m": args.centred_within_m,
        "missed_below_m": args.missed_below_m,
        "first_grasps": dict(sorted(counts.items())),
        "median_joint_speed_before_close_rad_s": {k: round(statistics.median(v), 3) for k, v in sorted(speeds.items())},
    }
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
