#!/usr/bin/env python3
"""Side-by-side benchmark of this project against the Python stack, from one invocation.

Runs inside the venv that `scripts/peer_bench.sh` builds (gymnasium, stable-baselines3,
sb3-contrib, imitation from PyPI) and measures, on the same machine and in one run:

* env steps/s per core: `dail bench --only env/` against a gymnasium `env.step` loop;
* TRPO to threshold on CartPole-v1 (475), Acrobot-v1 (-100), Pendulum-v1 (-200): `dail train`
  against sb3-contrib TRPO with the rl-baselines3-zoo hyper-parameters (hyperparams/trpo.yml);
* GAIL on CartPole-v1 (475) from the same 20 demonstrations (`demos/cartpole.npz`): `dail train
  --algo gail` against imitation's GAIL with its documented PPO learner. An imitation run must
  never stop on the true return, so `dail` refuses `run.target_return` for GAIL; this
  time-to-threshold row sets the benchmark-only `run.benchmark_target_return` instead, which
  `summary.json` records, and the tables mark the row (‡): it is a speed figure, not a result.

`--dmc` measures only the dm_control suite envs instead (`dail bench --only env/dm_control/`
against the same loop in dm_control 1.0.50, alternated `--dmc-reps` times), in the venv of
`scripts/dmc_reference.py` (.venv-dmc, which it creates when dm_control is missing); results go
to `--out` as `dmc.json` and `dmc.md`.

Both sides use one rule: every ~5,000 env steps, 20 deterministic episodes; the run stops the
first time their mean reaches the threshold (imitation's GAIL is evaluated after each of its
rounds instead, which are longer). Reported: env steps and wall seconds to the threshold, and
their ratios (theirs / ours). Results go to `--out` as `peer.json` and `peer.md`.

`--theirs-from PEER_JSON` reuses the Python side's figures stored in an earlier `peer.json`
instead of measuring them (for rerunning our side where the venv is not installed; the tables
say so); with `--no-trpo` only the GAIL row runs.
"""

import argparse
import contextlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
THRESHOLD = {"CartPole-v1": 475.0, "Acrobot-v1": -100.0, "Pendulum-v1": -200.0}
SHORT = {"CartPole-v1": "cartpole", "Acrobot-v1": "acrobot", "Pendulum-v1": "pendulum"}
# rl-baselines3-zoo hyperparams/trpo.yml ("Tuned" entries), n_timesteps raised to the budget.
ZOO = {
    "CartPole-v1": dict(n_envs=2, normalize=False, kwargs=dict(
        n_steps=512, batch_size=512, cg_damping=1e-3, gae_lambda=0.98, gamma=0.99,
        learning_rate=1e-3, n_critic_updates=20)),
    "Acrobot-v1": dict(n_envs=2, normalize=True, kwargs=dict(n_steps=1024)),
    "Pendulum-v1": dict(n_envs=2, normalize=False, kwargs=dict(
        n_steps=1024, gamma=0.9, n_critic_updates=15, use_sde=True, sde_sample_freq=4)),
}
# Our side runs each task's defaults; these envs also run once more with a setting of ours
# tuned for them (the zoo's entries are tuned too), reported as a separate row beside the same
# sb3-contrib runs. Pendulum's default batch of 2,048 steps per update mirrors the zoo's
# (2 envs × n_steps 1024); 1,024 needs about half the env steps.
OURS_TUNED = {"Pendulum-v1": "[trpo]\nbatch_steps = 1024\n"}
EVAL_EVERY = 5000
EVAL_EPISODES = 20


def log(msg):
    print(f"peer_bench: {msg}", file=sys.stderr, flush=True)


def load_avg():
    return os.getloadavg()[0]


# ----------------------------------------------------------------------------- ours


def dail_train(dail, out, name, toml):
    """Runs `dail train` on a config; returns its summary and the process wall time."""
    run = out / "ours" / name
    cfg = out / "ours" / f"{name}.toml"
    cfg.parent.mkdir(parents=True, exist_ok=True)
    cfg.write_text(toml)
    subprocess.run(["rm", "-rf", str(run)], check=True)
    t0 = time.perf_counter()
    subprocess.run([dail, "train", "--config", str(cfg), "--out", str(run), "--quiet"],
                   check=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    summary = json.loads((run / "summary.json").read_text())
    return summary, wall


def ours_to_threshold(dail, out, env_id, algo, seed, actors, budget, extra=""):
    # TRPO's stop rule is `target_return`; an imitation method refuses it and stops on the true
    # return only under the benchmark-only key.
    key = "target_return" if algo == "trpo" else "benchmark_target_return"
    toml = (f'task = "{SHORT[env_id]}"\nalgo = "{algo}"\nseed = {seed}\nactors = {actors}\n'
            f"[run]\ntotal_env_steps = {budget}\neval_every_steps = {EVAL_EVERY}\n"
            f"eval_episodes = {EVAL_EPISODES}\nfinal_eval_episodes = {EVAL_EPISODES}\n"
            f"{key} = {THRESHOLD[env_id]}\n{extra}")
    tag = "-tuned" if extra else ""
    s, process_wall = dail_train(dail, out, f"{algo}-{SHORT[env_id]}{tag}-s{seed}", toml)
    return dict(reached=s["reached_target"], env_steps=s["env_steps_to_target"],
                wall_s=s["wall_seconds_to_target"], process_wall_s=process_wall,
                final_eval=s["eval_mean"], budget=budget,
                benchmark_target_return=s.get("benchmark_target_return"))


def ours_env_steps_per_s(dail):
    lines = subprocess.run([dail, "bench", "--only", "env/", "--seconds", "2"], check=True,
                           cwd=ROOT, capture_output=True, text=True).stdout.splitlines()
    out = {}
    for line in lines:
        r = json.loads(line)
        env_id = r["bench"].split("/", 1)[1]
        if env_id in THRESHOLD:
            out[env_id] = r["steps_per_cpu_s"]
    return out


# ----------------------------------------------------------------------------- theirs


def theirs_env_steps_per_s(env_id, seconds=2.0):
    """`env.step` steps per CPU second of `gymnasium.make(env_id)` (its default wrappers)."""
    import gymnasium as gym

    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(4096)]
    steps, t0 = 0, time.process_time()
    while time.process_time() - t0 < seconds:
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        steps += len(actions)
    return steps / (time.process_time() - t0)


class Stopped(Exception):
    pass


def theirs_trpo(env_id, seed, budget):
    import torch
    from sb3_contrib import TRPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecNormalize, sync_envs_normalization

    torch.manual_seed(seed)
    z = ZOO[env_id]
    t0 = time.perf_counter()
    env = make_vec_env(env_id, n_envs=z["n_envs"], seed=seed)
    eval_env = make_vec_env(env_id, n_envs=1, seed=seed + 1000)
    if z["normalize"]:
        env = VecNormalize(env, gamma=z["kwargs"].get("gamma", 0.99))
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False)
    model = TRPO("MlpPolicy", env, seed=seed, verbose=0, **z["kwargs"])
    state = dict(next_eval=EVAL_EVERY, reached=None)

    class Eval(BaseCallback):
        def _on_step(self):
            if self.num_timesteps >= state["next_eval"]:
                while state["next_eval"] <= self.num_timesteps:
                    state["next_eval"] += EVAL_EVERY
                if z["normalize"]:
                    sync_envs_normalization(env, eval_env)
                mean, _ = evaluate_policy(model, eval_env, n_eval_episodes=EVAL_EPISODES,
                                          deterministic=True)
                if mean >= THRESHOLD[env_id]:
                    state["reached"] = (self.num_timesteps, time.perf_counter() - t0, mean)
                    return False
            return True

    model.learn(total_timesteps=budget, callback=Eval())
    r = state["reached"]
    return dict(reached=r is not None, env_steps=r and r[0], wall_s=r and r[1],
                process_wall_s=time.perf_counter() - t0, budget=budget)


def demo_transitions(path):
    import numpy as np
    from imitation.data.types import Transitions

    d = np.load(path)
    obs, acts = d["observations"], d["actions"].reshape(-1).astype(np.int64)
    starts, lengths = d["episode_starts"], d["episode_lengths"]
    next_obs = np.empty_like(obs)
    dones = np.zeros(len(obs), dtype=bool)
    for s, n in zip(starts, lengths):
        next_obs[s:s + n - 1] = obs[s + 1:s + n]
        next_obs[s + n - 1] = obs[s + n - 1]  # the set stores no final observation
        dones[s + n - 1] = True
    return Transitions(obs=obs, acts=acts, infos=np.array([{}] * len(obs)), next_obs=next_obs,
                       dones=dones)


def theirs_gail(seed, budget):
    """imitation's documented GAIL-on-CartPole setup (PPO learner, BasicRewardNet)."""
    import numpy as np
    import torch
    from imitation.algorithms.adversarial.gail import GAIL
    from imitation.data.wrappers import RolloutInfoWrapper
    from imitation.rewards.reward_nets import BasicRewardNet
    from imitation.util.networks import RunningNorm
    from imitation.util.util import make_vec_env
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.ppo import MlpPolicy

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    env = make_vec_env("CartPole-v1", rng=rng, n_envs=8,
                       post_wrappers=[lambda e, _: RolloutInfoWrapper(e)])
    eval_env = make_vec_env("CartPole-v1", rng=rng, n_envs=1)
    learner = PPO(env=env, policy=MlpPolicy, batch_size=64, ent_coef=0.0, learning_rate=4e-4,
                  gamma=0.95, n_epochs=5, seed=seed)
    reward_net = BasicRewardNet(observation_space=env.observation_space,
                                action_space=env.action_space,
                                normalize_input_layer=RunningNorm)
    trainer = GAIL(demonstrations=demo_transitions(ROOT / "demos" / "cartpole.npz"),
                   demo_batch_size=1024, gen_replay_buffer_capacity=512,
                   n_disc_updates_per_round=8, venv=env, gen_algo=learner,
                   reward_net=reward_net, allow_variable_horizon=True)
    round_steps = trainer.gen_train_timesteps
    steps, reached = 0, None
    while steps < budget:
        trainer.train(round_steps)
        steps += round_steps
        mean, _ = evaluate_policy(learner, eval_env, n_eval_episodes=EVAL_EPISODES,
                                  deterministic=True)
        if mean >= THRESHOLD["CartPole-v1"]:
            reached = (steps, time.perf_counter() - t0, mean)
            break
    return dict(reached=reached is not None, env_steps=reached and reached[0],
                wall_s=reached and reached[1], process_wall_s=time.perf_counter() - t0,
                budget=budget, round_steps=round_steps)


# ----------------------------------------------------------------------------- report


def mean(xs):
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else None


def fmt(x, digits=1):
    return "—" if x is None else f"{x:,.{digits}f}"


def ratio(theirs, ours):
    return "—" if theirs is None or not ours else f"{theirs / ours:.1f}×"


BENCHMARK_NOTE = ("‡ dail's runs of this row stop on the learner domain's true return under the "
                  "benchmark-only `run.benchmark_target_return` (recorded in their `summary.json`): "
                  "a time-to-threshold figure, not an imitation result.")


def markdown(res):
    md = [f"Load (1-min average) before: {res['load_before']:.2f}, after: "
          f"{res['load_after']:.2f}. TRPO seeds {res['seeds']}, GAIL seeds {res['gail_seeds']}. "
          f"torch threads: {res.get('torch_threads', 1)}. "
          "Means over the seeds that reached the "
          "threshold (reached/total in brackets).\n"]
    if res.get("theirs_from"):
        md.append(f"The Python side's figures (theirs) are not measured here: they are copied "
                  f"from `{res['theirs_from']}`.\n")
    if res["env_steps_per_s"]:
        md += ["| env | dail steps/s per core | gymnasium steps/s per core | ratio |",
               "|---|---|---|---|"]
        for env_id, (o, t) in res["env_steps_per_s"].items():
            md.append(f"| {env_id} | {fmt(o, 0)} | {fmt(t, 0)} | {ratio(o, t)} |")
        md.append("")
    md += ["| run | threshold | dail env steps | dail wall s | theirs env steps | theirs wall s "
           "| wall ratio (theirs / dail) | steps ratio (theirs / dail) |",
           "|---|---|---|---|---|---|---|---|"]
    benchmark = False
    for name, rows in res["runs"].items():
        o, t = rows["ours"], rows["theirs"]
        n_o = sum(r["reached"] for r in o)
        n_t = sum(r["reached"] for r in t)
        os_, ow = mean([r["env_steps"] for r in o]), mean([r["wall_s"] for r in o])
        ts, tw = mean([r["env_steps"] for r in t]), mean([r["wall_s"] for r in t])
        mark = " ‡" if any(r.get("benchmark_target_return") is not None for r in o) else ""
        benchmark |= bool(mark)
        md.append(f"| {name}{mark} | {rows['threshold']} | {fmt(os_, 0)} ({n_o}/{len(o)}) "
                  f"| {fmt(ow, 2)} | {fmt(ts, 0)} ({n_t}/{len(t)}) | {fmt(tw, 2)} "
                  f"| {ratio(tw, ow)} | {ratio(ts, os_)} |")
    if benchmark:
        md += ["", BENCHMARK_NOTE]
    return "\n".join(md) + "\n"


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--dail", default=str(ROOT / "target" / "release" / "dail"))
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--envs", nargs="+", default=list(THRESHOLD))
    p.add_argument("--actors", type=int, default=2, help="dail actor processes")
    p.add_argument("--budget", type=int, default=200_000, help="env steps per TRPO run at most")
    p.add_argument("--gail-budget", type=int, default=500_000)
    p.add_argument("--gail-seeds", type=int, nargs="+", help="GAIL's seeds (default: --seeds)")
    p.add_argument("--no-gail", action="store_true")
    p.add_argument("--no-trpo", action="store_true",
                   help="skip the env step rates and the TRPO rows")
    p.add_argument("--theirs-from", type=Path,
                   help="an earlier peer.json: copy the Python side's figures from it")
    p.add_argument("--out", type=Path, default=ROOT / "runs" / "peer")
    p.add_argument("--torch-threads", type=int, default=os.cpu_count() or 1,
                   help="torch's intra-op threads (dail's learner uses one per core)")
    p.add_argument("--dmc", action="store_true",
                   help="only the dm_control env step rates (see the docstring)")
    p.add_argument("--dmc-reps", type=int, default=3)
    a = p.parse_args()
    if a.dmc:
        return dmc_env_steps(a)
    a.out.mkdir(parents=True, exist_ok=True)
    stored = json.loads(a.theirs_from.read_text()) if a.theirs_from else None
    if stored is None:
        import torch

        torch.set_num_threads(a.torch_threads)
    gail_seeds = a.gail_seeds or a.seeds
    res = dict(load_before=load_avg(), seeds=[] if a.no_trpo else a.seeds,
               torch_threads=stored["torch_threads"] if stored else a.torch_threads,
               gail_seeds=[] if a.no_gail else gail_seeds, runs={}, env_steps_per_s={})
    if stored:
        res["theirs_from"] = str(a.theirs_from)

    def theirs(run, seed, measure):
        """Their run of `run` for `seed`: measured, or copied from `stored`."""
        if stored is None:
            return measure(seed)
        seeds = stored["gail_seeds"] if run.startswith("GAIL") else stored["seeds"]
        if seed not in seeds:
            sys.exit(f"peer_bench: {a.theirs_from} has no '{run}' run of seed {seed}")
        return stored["runs"][run]["theirs"][seeds.index(seed)]

    if not a.no_trpo:
        log("env step rates")
        ours_sps = ours_env_steps_per_s(a.dail)
        for env_id in a.envs:
            t = (stored["env_steps_per_s"][env_id][1] if stored
                 else theirs_env_steps_per_s(env_id))
            res["env_steps_per_s"][env_id] = (ours_sps.get(env_id), t)
        for env_id in a.envs:
            rows = dict(threshold=THRESHOLD[env_id], ours=[], theirs=[])
            for seed in a.seeds:
                log(f"TRPO {env_id} seed {seed}: dail")
                rows["ours"].append(ours_to_threshold(a.dail, a.out, env_id, "trpo", seed,
                                                      a.actors, a.budget))
                log(f"TRPO {env_id} seed {seed}: sb3-contrib")
                rows["theirs"].append(theirs(f"TRPO {env_id}", seed,
                                             lambda s: theirs_trpo(env_id, s, a.budget)))
            res["runs"][f"TRPO {env_id}"] = rows
            if env_id in OURS_TUNED:
                extra = OURS_TUNED[env_id]
                tuned = dict(threshold=THRESHOLD[env_id], theirs=rows["theirs"], ours=[])
                for seed in a.seeds:
                    log(f"TRPO {env_id} seed {seed}: dail with {extra!r}")
                    tuned["ours"].append(ours_to_threshold(a.dail, a.out, env_id, "trpo", seed,
                                                           a.actors, a.budget, extra))
                setting = extra.strip().replace("\n", " ")
                res["runs"][f"TRPO {env_id}, dail `{setting}`"] = tuned
    if not a.no_gail:
        run = "GAIL CartPole-v1 (20 demos)"
        rows = dict(threshold=THRESHOLD["CartPole-v1"], ours=[], theirs=[])

        def measure(seed):
            log(f"GAIL CartPole-v1 seed {seed}: imitation")
            with contextlib.redirect_stdout(sys.stderr):  # imitation's log tables
                return theirs_gail(seed, a.gail_budget)

        for seed in gail_seeds:
            log(f"GAIL CartPole-v1 seed {seed}: dail")
            rows["ours"].append(ours_to_threshold(a.dail, a.out, "CartPole-v1", "gail", seed,
                                                  a.actors, a.gail_budget))
            rows["theirs"].append(theirs(run, seed, measure))
        res["runs"][run] = rows
    res["load_after"] = load_avg()
    if stored:
        res["versions"] = stored["versions"]
    else:
        import gymnasium
        import imitation
        import sb3_contrib
        import stable_baselines3
        import torch

        res["versions"] = dict(gymnasium=gymnasium.__version__, torch=torch.__version__,
                               stable_baselines3=stable_baselines3.__version__,
                               sb3_contrib=sb3_contrib.__version__,
                               imitation=imitation.__version__)
    (a.out / "peer.json").write_text(json.dumps(res, indent=2) + "\n")
    md = markdown(res)
    (a.out / "peer.md").write_text(md)
    print(md)


# ----------------------------------------------------------------------------- dm_control (--dmc)

DMC_ENVS = ["dm_control/pendulum-swingup-v0", "dm_control/cartpole-swingup-v0",
            "dm_control/acrobot-swingup-v0"]


def theirs_dmc_steps_per_s(env_id, seconds):
    """The loop of `dail bench`'s env lines in dm_control: `suite.load(domain, "swingup")`,
    uniform random float32 actions in [-1, 1], a reset when an episode ends. Returns steps per
    CPU second and per wall second."""
    import numpy as np
    from dm_control import suite

    domain = env_id.split("/")[1].split("-")[0]
    env = suite.load(domain, "swingup", task_kwargs={"random": 0})
    env.reset()
    actions = list(np.random.default_rng(0).uniform(-1.0, 1.0, size=(4096, 1)).astype(np.float32))
    steps, t0, w0 = 0, time.process_time(), time.perf_counter()
    while time.process_time() - t0 < seconds:
        for a in actions:
            if env.step(a).last():
                env.reset()
        steps += len(actions)
    return steps / (time.process_time() - t0), steps / (time.perf_counter() - w0)


def dmc_env_steps(a):
    """`--dmc`: env steps/s per core of the dm_control envs, ours and dm_control's, alternated
    `--dmc-reps` times in one run."""
    try:
        import dm_control  # noqa: F401
    except ImportError:
        py = ROOT / ".venv-dmc" / "bin" / "python"
        subprocess.run([sys.executable, str(ROOT / "scripts" / "dmc_reference.py"), "--setup-only"],
                       check=True)
        os.execv(str(py), [str(py), str(Path(__file__).resolve()), *sys.argv[1:]])
    from importlib.metadata import version

    os.environ.setdefault("MUJOCO_GL", "disable")
    a.out.mkdir(parents=True, exist_ok=True)
    res = dict(load_before=load_avg(), reps=a.dmc_reps, rows={e: dict(ours=[], theirs=[])
                                                              for e in DMC_ENVS})
    for rep in range(a.dmc_reps):
        log(f"dm_control env step rates, repetition {rep + 1} of {a.dmc_reps}")
        lines = subprocess.run([a.dail, "bench", "--only", "env/dm_control/", "--seconds", "2"],
                               check=True, cwd=ROOT, capture_output=True, text=True).stdout
        for line in lines.splitlines():
            r = json.loads(line)
            env_id = r["bench"].split("/", 1)[1]
            res["rows"][env_id]["ours"].append((r["steps_per_cpu_s"], r["steps_per_s"]))
        for env_id in DMC_ENVS:
            res["rows"][env_id]["theirs"].append(theirs_dmc_steps_per_s(env_id, 2.0))
    res["load_after"] = load_avg()
    res["versions"] = {k: version(k) for k in ("dm-control", "mujoco", "numpy")}
    res["commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                                   capture_output=True, text=True).stdout.strip()
    md = [f"Commit {res['commit']}; dm-control {res['versions']['dm-control']}, mujoco "
          f"{res['versions']['mujoco']}, numpy {res['versions']['numpy']}. Load (1-min average) "
          f"before: {res['load_before']:.2f}, after: {res['load_after']:.2f}. Median (min–max) of "
          f"{a.dmc_reps} alternated repetitions of 2 s each; per core = per second of the "
          "measuring thread's (dail) or process' (Python) CPU time.\n",
          "| env | dail steps/s per core | dm_control steps/s per core | ratio | dail steps/s "
          "(wall) | dm_control steps/s (wall) |", "|---|---|---|---|---|---|"]

    def med(xs):
        return sorted(xs)[len(xs) // 2]

    def cell(xs):
        return f"{med(xs):,.0f} ({min(xs):,.0f}–{max(xs):,.0f})"

    for env_id, r in res["rows"].items():
        o_cpu, o_wall = [x[0] for x in r["ours"]], [x[1] for x in r["ours"]]
        t_cpu, t_wall = [x[0] for x in r["theirs"]], [x[1] for x in r["theirs"]]
        md.append(f"| {env_id} | {cell(o_cpu)} | {cell(t_cpu)} | {med(o_cpu) / med(t_cpu):.1f}× "
                  f"| {cell(o_wall)} | {cell(t_wall)} |")
    (a.out / "dmc.json").write_text(json.dumps(res, indent=2) + "\n")
    (a.out / "dmc.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
