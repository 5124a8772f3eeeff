#!/usr/bin/env python3
"""Execution-time ablations of one exported policy on validation scenes (issue 32; not part of
the test suite). Runs `volt deploy --robot sim` once per variant on the same seeded scenes,
keeps each variant's rollouts as `<out>/<variant>.json`, and writes `<out>/summary.json`: per
variant the successes, the failures by cause, the completion time and the largest tracking
error. Every variant starts from the bench's rollout settings (`volt bench policies`: 900
periods, smoothing width 2, 3 blend steps, a fixed inference delay of 2 periods) and changes one
thing. Only validation scenes (seeds from 20000 to 29999) are accepted: the evaluation scenes
(30000 on) are never used to choose anything.

    python3 scripts/ablate_rollouts.py --volt target/release/volt --policy RUN/policy.onnx \
        --task push-cup --out DIR [--seeds 20000..20020] [--variants base,delay1,...] \
        [--onnxruntime .tools/onnxruntime/libonnxruntime.so.1.32.0] [--label TEXT]
    python3 scripts/ablate_rollouts.py --table DIR|SUMMARY.json...

`--table` prints one markdown row per policy and variant of the summaries (DIR/summary.json or
a copy of one, as docs/results/ablations/ keeps them): the
successes, McNemar's exact p against the policy's base variant (the same scenes, paired by
seed), the completion time of the successes (mean ± SD), the failures by cause and the median
over rollouts of the largest tracking error.

Variants (name: what changes from the bench's settings):
"""
import argparse
import collections
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

# The bench's rollout settings (native_runner/bench/src/rollouts.rs and `volt bench policies`'
# defaults); each variant overrides some of them.
BENCH_SETTINGS = {
    "--max-steps": "900",
    "--smooth-sigma": "2",
    "--blend-steps": "3",
    "--inference-delay-steps": "2",
}

VARIANTS = {
    "base": ({}, "the bench's settings"),
    "delay1": ({"--inference-delay-steps": "1"}, "a chunk arrives 1 period after its observation"),
    "delay4": ({"--inference-delay-steps": "4"}, "a chunk arrives 4 periods after its observation"),
    "exec4": ({"--executed-steps": "4"}, "4 actions executed per chunk (a new chunk every 4)"),
    "exec12": ({"--executed-steps": "12"}, "12 actions executed per chunk"),
    "no-eag": ({"--no-eag": None}, "no conditioning on the previous chunk"),
    "guidance0": ({"--guidance": "0"}, "EAG weight 0: the conditional prediction alone"),
    "guidance1": ({"--guidance": "1.0"}, "EAG weight 1.0"),
    "guidance2": ({"--guidance": "2.0"}, "EAG weight 2.0"),
    "no-smoothing": ({"--smooth-sigma": "0", "--blend-steps": "0"}, "chunks as sampled"),
    "tracking1": ({"--tracking-stop-rad": "1.0"}, "tracking stop at 1.0 rad"),
    "tracking-off": ({"--tracking-stop-rad": "100"}, "no tracking stop"),
    "max1800": ({"--max-steps": "1800"}, "1800 periods before a rollout is stopped"),
}
# The bench's per-task rollout limit where it differs from 900 (native_runner/bench/src/rows.rs,
# `default_max_steps`): about twice the task's demos.
TASK_MAX_STEPS = {"table-sorting": "3600"}
__doc__ += "\n".join(f"    {name}: {text}" for name, (_, text) in VARIANTS.items()) + "\n"

VALIDATION_SEEDS = range(20000, 30000)


def parse_seeds(text):
    start, _, end = text.partition("..")
    seeds = range(int(start), int(end))
    if not seeds or seeds.start not in VALIDATION_SEEDS or seeds[-1] not in VALIDATION_SEEDS:
        sys.exit(f"--seeds {text}: ablations run on validation scenes only (20000..30000)")
    return seeds


def summarize(rollouts):
    times = [r["completion_time_s"] for r in rollouts if r["success"]]
    return {
        "rollouts": len(rollouts),
        "successes": sum(r["success"] for r in rollouts),
        "succeeded_seeds": [r["seed"] for r in rollouts if r["success"]],
        "failures": dict(collections.Counter(r["failure"] for r in rollouts if not r["success"])),
        "mean_time_s": statistics.fmean(times) if times else None,
        "time_sd_s": statistics.stdev(times) if len(times) > 1 else None,
        "max_tracking_error_rad": max(r["report"]["max_tracking_error_rad"] for r in rollouts),
        "median_max_tracking_error_rad": statistics.median(
            r["report"]["max_tracking_error_rad"] for r in rollouts
        ),
    }


def mcnemar_p(seeds, a, b):
    """McNemar's exact two-sided p of two variants' outcomes on the same seeds."""
    only_a = len([s for s in seeds if s in a and s not in b])
    only_b = len([s for s in seeds if s in b and s not in a])
    n = only_a + only_b
    if n == 0:
        return 1.0
    return min(1.0, 2 * sum(math.comb(n, i) for i in range(min(only_a, only_b) + 1)) / 2**n)


def print_table(dirs):
    for path in dirs:
        summary = json.load(open(path if path.endswith(".json") else os.path.join(path, "summary.json")))
        start, _, end = summary["seeds"].partition("..")
        seeds = range(int(start), int(end))
        base = summary["variants"].get("base")
        for name, v in summary["variants"].items():
            won = set(v["succeeded_seeds"])
            p = "–" if name == "base" or base is None else f"{mcnemar_p(seeds, set(base['succeeded_seeds']), won):.2g}"
            time_s = "–"
            if v["mean_time_s"] is not None:
                time_s = f"{v['mean_time_s']:.1f}" + (f" ± {v['time_sd_s']:.1f}" if v["time_sd_s"] else "")
            causes = sorted(v["failures"].items(), key=lambda kv: -kv[1])
            failures = ", ".join(f"{n} {cause}" for cause, n in causes) or "–"
            print(f"| {summary['label']} | {name} | {v['successes']}/{v['rollouts']} | {p} | {time_s} | {failures} "
                  f"| {v['median_max_tracking_error_rad']:.3f} |")


def write_json(path, value):
    """Whole or absent: written beside, then renamed."""
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path) or ".", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(value, f, indent=1)
        f.write("\n")
    os.replace(tmp, path)


def main():
    if sys.argv[1:2] == ["--table"]:
        return print_table(sys.argv[2:])
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--volt", required=True)
    parser.add_argument("--policy", required=True)
    parser.add_argument("--task", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--seeds", default="20000..20020")
    parser.add_argument("--variants", default="base")
    parser.add_argument("--onnxruntime", default=".tools/onnxruntime/libonnxruntime.so.1.32.0")
    parser.add_argument("--label", default="", help="what the policy is, kept in summary.json")
    args = parser.parse_args()
    seeds = parse_seeds(args.seeds)
    names = args.variants.split(",")
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        sys.exit(f"--variants: unknown {unknown}; known: {', '.join(VARIANTS)}")
    os.makedirs(args.out, exist_ok=True)
    summary_path = os.path.join(args.out, "summary.json")
    summary = json.load(open(summary_path)) if os.path.exists(summary_path) else {"variants": {}}
    summary.update({"policy": args.policy, "task": args.task, "label": args.label,
                    "seeds": f"{seeds.start}..{seeds.stop}",
                    "bench_settings": {**BENCH_SETTINGS, "--max-steps": TASK_MAX_STEPS.get(args.task, "900")}})
    for name in names:
        overrides, text = VARIANTS[name]
        task_settings = {"--max-steps": TASK_MAX_STEPS[args.task]} if args.task in TASK_MAX_STEPS else {}
        settings = {**BENCH_SETTINGS, **task_settings, **overrides}
        call = [args.volt, "deploy", "--policy", args.policy, "--robot", "sim", "--task", args.task,
                "--seeds", f"{seeds.start}..{seeds.stop}", "--onnxruntime", args.onnxruntime,
                "--inference-threads", "1", "--json"]
        for flag, value in settings.items():
            call += [flag] if value is None else [flag, value]
        started = time.monotonic()
        done = subprocess.run(call, capture_output=True, text=True)
        if done.returncode != 0:
            sys.exit(f"variant {name}: volt deploy failed ({done.returncode}):\n{done.stderr}")
        rollouts = json.loads(done.stdout)
        write_json(os.path.join(args.out, f"{name}.json"), rollouts)
        entry = {"changes": text, "deploy_flags": {k: v for k, v in overrides.items()},
                 "wall_s": round(time.monotonic() - started, 1), **summarize(rollouts)}
        summary["variants"][name] = entry
        write_json(summary_path, summary)
        print(f"{args.label or args.policy} {name}: {entry['successes']}/{entry['rollouts']} "
              f"failures {entry['failures']} time {entry['mean_time_s']} ({entry['wall_s']} s)", flush=True)


if __name__ == "__main__":
    main()
