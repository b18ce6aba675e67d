#!/usr/bin/env python3
"""Trains TRPO on every task for several seeds through the real binaries and prints a markdown
table of the summaries (the figures in BENCHMARKS.md come from this script).

usage: scripts/trpo_table.py [--dail target/release/dail] [--seeds 0 1 2] [--out runs/trpo-table]
                             [--tasks cartpole acrobot pendulum] [--actors 2]
"""
import argparse
import json
import os
import subprocess
import sys

THRESHOLD = {"cartpole": 475.0, "acrobot": -100.0, "pendulum": -200.0}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dail", default="target/release/dail")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--tasks", nargs="+", default=["cartpole", "acrobot", "pendulum"])
    ap.add_argument("--actors", type=int, nargs="+", default=[2])
    ap.add_argument("--out", default="runs/trpo-table")
    a = ap.parse_args()
    rows = []
    for task in a.tasks:
        for actors in a.actors:
            for seed in a.seeds:
                run = os.path.join(a.out, f"{task}-a{actors}-s{seed}")
                if not os.path.exists(os.path.join(run, "summary.json")):
                    cmd = [a.dail, "train", "--task", task, "--algo", "trpo", "--actors", str(actors),
                           "--seed", str(seed), "--out", run]
                    print("+", " ".join(cmd), file=sys.stderr, flush=True)
                    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                with open(os.path.join(run, "summary.json")) as f:
                    s = json.load(f)
                rows.append((task, actors, seed, s))
    print("| task | actors | seed | eval mean ± std (100 det. episodes) | ≥ threshold | env steps to target | wall s to target | updates |")
    print("|---|---|---|---|---|---|---|---|")
    for task, actors, seed, s in rows:
        ok = "yes" if s["eval_mean"] >= THRESHOLD[task] else "**no**"
        steps = s.get("env_steps_to_target")
        wall = s.get("wall_seconds_to_target")
        print(f"| {task} | {actors} | {seed} | {s['eval_mean']:.2f} ± {s['eval_std']:.2f} | {ok} | "
              f"{steps if steps is not None else '—'} | {f'{wall:.2f}' if wall is not None else '—'} | {s['updates']} |")


if __name__ == "__main__":
    main()
