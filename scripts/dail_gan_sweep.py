#!/usr/bin/env python3
"""Held-out-seed sweep of DAIL-GAN settings whose policy objective does not depend on a constant
reward offset (sign-neutral reward, absorbing terminations), through the real binary in
`--serial` mode (deterministic), and a markdown table of the final evaluations. It is the sweep
behind docs/dail-gan.md, *Offset-invariant settings on held-out seeds*.

Every variant starts from the report's `dail-gan-coop-abs` column (cooperative F, reward
`sign_neutral`, `d_steps = 10`, `terminal_reward = "absorbing"`) and changes one thing. The
seeds default to 100-104, which no report uses, so a setting picked here can be checked on the
report's seeds 0-4 afterwards without having been chosen on them.

usage: scripts/dail_gan_sweep.py [--dail target/release/dail] [--seeds 100 101 102 103 104]
                                 [--tasks pendulum-acrobot pendulum-cartpole acrobot-cartpole]
                                 [--variants coop-abs lambda0 ... paper paper-log-expert] [--jobs 2]
                                 [--out runs/dail-gan-sweep]
Run it from the repository root (the default demonstrations are read from demos/).
"""
import argparse
import concurrent.futures
import json
import os
import shutil
import subprocess
import sys

# The report's dail-gan-coop-abs settings; each variant below adds or overrides keys of [dail_gan].
BASE = {
    "reward": '"sign_neutral"',
    "feature_objective": '"cooperative"',
    "d_steps": "10",
    "terminal_reward": '"absorbing"',
}
VARIANTS = {
    "coop-abs": {},
    "progress": {"pairing": '"progress"'},
    "lambda0": {"lambda": "0.0"},
    "lambda10": {"lambda": "10.0"},
    "rollout": {"gan_learner": '"rollout"'},
    "smooth0.1": {"label_smoothing": "0.1"},
    "entropy1e-3": {"d_entropy_coef": "0.001"},
    "d2": {"d_steps": "2"},
    "adversarial": {"feature_objective": '"adversarial"'},
    "shared-noflag": {"input_mode": '"shared"', "domain_flag": "false"},
    "norm-reward": {"normalize_reward": "true"},
}
# Not offset-invariant, so not in the default list: the paper's objective (`dail-gan`'s defaults)
# with its own reward and with the strictly negative one, to show what each sign alone scores.
PAPER_OBJECTIVE = {"feature_objective": '"adversarial"', "d_steps": "2", "terminal_reward": '"none"'}
CONTROLS = {
    "paper": dict(PAPER_OBJECTIVE, reward='"neg_log_d"'),
    "paper-log-expert": dict(PAPER_OBJECTIVE, reward='"log_expert"'),
}
ALL = dict(VARIANTS, **CONTROLS)
# The paper's DAIL-GAN means (Table 3), the bar.
PAPER = {"pendulum-acrobot": -83.31, "pendulum-cartpole": 289.74, "acrobot-cartpole": 153.86}


def run_one(dail, out, variant, task, seed):
    run = os.path.join(out, variant, f"{task}-s{seed}")
    summary = os.path.join(run, "summary.json")
    if not os.path.exists(summary):
        # An unfinished run (no summary) starts over, as in `dail report`.
        shutil.rmtree(run, ignore_errors=True)
        os.makedirs(os.path.dirname(run), exist_ok=True)
        keys = dict(BASE, **ALL[variant])
        cfg = os.path.join(out, variant, f"{task}-s{seed}.toml")
        with open(cfg, "w") as f:
            # One learner thread each: the sweep runs `--jobs` trainings side by side.
            f.write("[run]\neval_every_steps = 0\nlearner_threads = 1\n[dail_gan]\n")
            f.writelines(f"{k} = {v}\n" for k, v in keys.items())
        cmd = [dail, "train", "--task", task, "--algo", "dail-gan", "--serial", "--quiet",
               "--seed", str(seed), "--config", cfg, "--out", run]
        print("+", " ".join(cmd), file=sys.stderr, flush=True)
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    with open(summary) as f:
        return json.load(f)["eval_mean"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dail", default="target/release/dail")
    ap.add_argument("--seeds", type=int, nargs="+", default=[100, 101, 102, 103, 104])
    ap.add_argument("--tasks", nargs="+", default=list(PAPER))
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(ALL))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default="runs/dail-gan-sweep")
    a = ap.parse_args()
    grid = [(v, t, s) for v in a.variants for t in a.tasks for s in a.seeds]
    with concurrent.futures.ThreadPoolExecutor(a.jobs) as pool:
        means = list(pool.map(lambda g: run_one(a.dail, a.out, *g), grid))
    result = dict(zip(grid, means))
    print(f"Final evaluation, 100 deterministic episodes per run, seeds {' '.join(map(str, a.seeds))}, "
          "`--serial`; mean over seeds (each seed's score).\n")
    print("| variant | " + " | ".join(a.tasks) + " |")
    print("|---|" + "---|" * len(a.tasks))
    for v in a.variants:
        cells = []
        for t in a.tasks:
            xs = [result[(v, t, s)] for s in a.seeds]
            cells.append(f"{sum(xs) / len(xs):.1f} ({' '.join(f'{x:.0f}' for x in xs)})")
        print(f"| {v} | " + " | ".join(cells) + " |")
    print("| *paper DAIL-GAN* | " + " | ".join(str(PAPER.get(t, "—")) for t in a.tasks) + " |")


if __name__ == "__main__":
    main()
