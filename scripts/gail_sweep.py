#!/usr/bin/env python3
"""Held-out-seed sweep of the `[gail]` defaults through the real binary in `--serial` mode
(deterministic), and a markdown table of the final evaluations. It is the sweep behind
docs/dail-gan.md, *The same-domain GAIL baseline*.

The variants change one of the three choices the `[gail]` defaults make beyond the machinery
(`DailGanConfig::gail`): the reward form, what a terminated episode earns afterwards, and D's
minibatch steps per update. `default` is the build's `[gail]` as it stands. The seeds default to
100-104, which no report uses (the report's are 0-4).

Selection rule, fixed before the runs: the variant with the highest mean normalised score,
(return - random) / (expert - random) per learner environment, averaged over the tasks; `random`
is the uniform-random policy on the same seeds (`dail train --algo random`), `expert` the mean
return of the learner-domain demonstrations (`demos/<env>.json`). The report's two CartPole rows
(`pendulum-cartpole`, `acrobot-cartpole`) train the same GAIL run (same learner domain, same
demonstrations, same seed: bit-identical policies), so one of them stands for both.

usage: scripts/gail_sweep.py [--dail target/release/dail] [--seeds 100 101 102 103 104]
                             [--tasks pendulum-acrobot pendulum-cartpole acrobot-pendulum]
                             [--variants default d2 ...] [--jobs 2] [--out runs/gail-sweep]
Run it from the repository root (the default demonstrations are read from demos/).
"""
import argparse
import concurrent.futures
import json
import os
import shutil
import subprocess
import sys

VARIANTS = {
    "default": {},
    "d2": {"d_steps": "2"},
    "d5": {"d_steps": "5"},
    "d20": {"d_steps": "20"},
    "no-absorbing": {"terminal_reward": '"none"'},
    "neg-log-d": {"reward": '"neg_log_d"'},
    "log-expert": {"reward": '"log_expert"'},
}
# Learner-domain demonstrations of each task (what GAIL imitates) and their short names.
LEARNER = {"pendulum-acrobot": "acrobot", "pendulum-cartpole": "cartpole",
           "acrobot-cartpole": "cartpole", "acrobot-pendulum": "pendulum"}


def run_one(dail, out, variant, task, seed):
    """Final evaluation mean of one run (trained unless its summary exists)."""
    algo = "random" if variant == "random" else "gail"
    run = os.path.join(out, variant, f"{task}-s{seed}")
    summary = os.path.join(run, "summary.json")
    if not os.path.exists(summary):
        # An unfinished run (no summary) starts over, as in `dail report`.
        shutil.rmtree(run, ignore_errors=True)
        os.makedirs(os.path.dirname(run), exist_ok=True)
        cfg = os.path.join(out, variant, f"{task}-s{seed}.toml")
        with open(cfg, "w") as f:
            # One learner thread each: the sweep runs `--jobs` trainings side by side.
            f.write("[run]\neval_every_steps = 0\nlearner_threads = 1\n[gail]\n")
            f.writelines(f"{k} = {v}\n" for k, v in VARIANTS.get(variant, {}).items())
        cmd = [dail, "train", "--task", task, "--algo", algo, "--serial", "--quiet",
               "--seed", str(seed), "--config", cfg, "--out", run]
        print("+", " ".join(cmd), file=sys.stderr, flush=True)
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    with open(summary) as f:
        return json.load(f)["eval_mean"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dail", default="target/release/dail")
    ap.add_argument("--seeds", type=int, nargs="+", default=[100, 101, 102, 103, 104])
    ap.add_argument("--tasks", nargs="+",
                    default=["pendulum-acrobot", "pendulum-cartpole", "acrobot-pendulum"])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default="runs/gail-sweep")
    a = ap.parse_args()
    grid = [(v, t, s) for v in ["random"] + a.variants for t in a.tasks for s in a.seeds]
    with concurrent.futures.ThreadPoolExecutor(a.jobs) as pool:
        means = list(pool.map(lambda g: run_one(a.dail, a.out, *g), grid))
    result = dict(zip(grid, means))
    expert = {}
    for t in a.tasks:
        with open(os.path.join("demos", f"{LEARNER[t]}.json")) as f:
            expert[t] = json.load(f)["expert_return_mean"]
    rand = {t: sum(result[("random", t, s)] for s in a.seeds) / len(a.seeds) for t in a.tasks}
    print(f"Final evaluation, 100 deterministic episodes per run, seeds "
          f"{' '.join(map(str, a.seeds))}, `--serial`, 200k env steps; mean over seeds (each "
          "seed's score). Score: (mean - random) / (expert - random), averaged over the tasks.\n")
    print("| variant (change to `[gail]`) | " + " | ".join(a.tasks) + " | score |")
    print("|---|" + "---|" * (len(a.tasks) + 1))
    scores = {}
    for v in a.variants:
        cells, norm = [], []
        for t in a.tasks:
            xs = [result[(v, t, s)] for s in a.seeds]
            m = sum(xs) / len(xs)
            norm.append((m - rand[t]) / (expert[t] - rand[t]))
            cells.append(f"{m:.1f} ({' '.join(f'{x:.0f}' for x in xs)})")
        scores[v] = sum(norm) / len(norm)
        keys = ", ".join(f"`{k} = {x}`" for k, x in VARIANTS[v].items()) or "none (the build's)"
        print(f"| {v}: {keys} | " + " | ".join(cells) + f" | {scores[v]:.3f} |")
    print("| *random* | " + " | ".join(f"{rand[t]:.1f}" for t in a.tasks) + " | 0 |")
    print("| *expert demonstrations* | " + " | ".join(f"{expert[t]:.1f}" for t in a.tasks)
          + " | 1 |")
    best = max(scores, key=scores.get)
    print(f"\nHighest score: {best} ({scores[best]:.3f}).")


if __name__ == "__main__":
    main()
