#!/usr/bin/env python3
"""Record the gymnasium-robotics Adroit trajectories that the Rust Door / Hammer tests replay.

Run from anywhere (any python3 >= 3.10 with venv and pip):

    python3 scripts/adroit_reference.py            # writes actor/tests/data/adroit/{door,hammer}.npz
    python3 scripts/adroit_reference.py --out DIR  # write elsewhere
    python3 scripts/adroit_reference.py --bench 5  # only time the Python envs (steps/s)

Unless it already runs inside it, the script creates the virtual environment
third_party/adroit-venv (git-ignored) with the pinned packages below from PyPI and re-runs itself
there. The expert trajectories need the DAPG policies of shared/data/adroit/
(`--shared DIR`; default $DAIL_SHARED_DIR/data/adroit, DAIL_SHARED_DIR defaulting to the folder
shared/ beside the repository).

Every trajectory is produced with ``gymnasium.make("AdroitHand{Door,Hammer}-v1")`` (so the
200-step TimeLimit is active), ``reset(seed=...)`` (optionally with ``initial_state_dict``), then
a fixed sequence of float32 actions. What is recorded per environment, in one plain ``np.savez``
archive (little endian, C order; trajectories concatenated, trajectory ``i`` is rows
``starts[i] .. starts[i] + lengths[i]``):

* ``starts``, ``lengths`` (i8 [T]); ``domain`` (i8 [T]): 0 nominal, 1 the learner domain (Door:
  ``geom_friction`` of the door panel [4, 4, 4]; Hammer: ``body_mass`` of ``Object`` 1.0, then
  ``mj_setConst``);
* ``init_state`` (f8 [T, S]): after reset, qpos ++ qvel ++ body_pos of the body that reset moves
  (Door: ``frame``; Hammer: ``nail_board``), exactly;
* ``init_obs`` (f4 [T, O]): the reset observation (Gymnasium's float64 observation rounded to f4);
* ``actions`` (f4 [N, A]): the action passed to ``step`` (not clipped: the env clips);
* ``obs`` (f4 [N, O]): the observation after each step, rounded to f4;
* ``reward_v1`` (f8 [N]): gymnasium-robotics' dense reward (with its flipped distance sign);
* ``reward_v0`` (f8 [N]): the original D4RL / mj_envs ``*-v0`` dense reward, recomputed from
  the same simulation state right after the step;
* ``success`` (u1 [N]): ``info["success"]``; ``truncated`` (u1 [N]); no step terminates;
* ``state_rows`` (i8 [M]), ``states`` (f8 [M, S]): the full state after every 10th step of each
  trajectory and after its last step.

Names and descriptions of the trajectories and the package versions go to ``<env>.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

PINNED = {
    "gymnasium": "1.4.0",
    "gymnasium-robotics": "1.4.2",
    "mujoco": "3.17.0",
    "numpy": "2.4.6",
}
REPO = Path(__file__).resolve().parent.parent
VENV = REPO / "third_party" / "adroit-venv"
DEFAULT_OUT = REPO / "actor" / "tests" / "data" / "adroit"


def _versions_ok() -> bool:
    try:
        from importlib.metadata import version

        return all(version(name) == v for name, v in PINNED.items())
    except Exception:  # noqa: BLE001 - any missing package means "not ready"
        return False


def _bootstrap() -> None:
    """Re-run inside third_party/adroit-venv, creating it first if needed."""
    if _versions_ok():
        return
    py = VENV / "bin" / "python"
    if Path(sys.prefix).resolve() == VENV.resolve():
        sys.exit("adroit_reference.py: the venv does not have the pinned versions; delete "
                 f"{VENV.relative_to(REPO)} and run again")
    if not py.exists():
        print(f"adroit_reference.py: creating {VENV.relative_to(REPO)}", file=sys.stderr)
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
    subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                    *[f"{k}=={v}" for k, v in PINNED.items()]], check=True)
    os.execv(str(py), [str(py), str(Path(__file__).resolve()), *sys.argv[1:]])


_bootstrap()

import gymnasium as gym  # noqa: E402
import gymnasium_robotics  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

gym.register_envs(gymnasium_robotics)

STATE_EVERY = 10


# ------------------------------------------------------------------------- DAPG expert policy


class Expert:
    """The DAPG expert's mean action (mjrl FCNetwork.forward in float32), see shared/data/adroit/README.md."""

    def __init__(self, path: Path):
        z = np.load(path)
        self.p = {k: z[k] for k in z.files}

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        p = self.p
        h = (obs.astype(np.float32) - p["in_shift"]) / (p["in_scale"] + np.float32(1e-8))
        h = np.tanh(p["w0"] @ h + p["b0"])
        h = np.tanh(p["w1"] @ h + p["b1"])
        return ((p["w2"] @ h + p["b2"]) * p["out_scale"] + p["out_shift"]).astype(np.float32)


# ------------------------------------------------------------------------- environments


class Door:
    env_id = "AdroitHandDoor-v1"
    moved_body = "frame"

    @staticmethod
    def shift(u) -> None:
        """Learner domain: friction of the door panel geom (the only one with [1, 1, 1])."""
        fr = u.model.geom_friction
        panel = [i for i in range(u.model.ngeom) if (fr[i] == 1.0).all()]
        assert panel == [54], panel
        fr[54] = [4.0, 4.0, 4.0]

    @staticmethod
    def reward_v0(u) -> float:
        """mj_envs door-v0 dense reward, in its own order of operations."""
        handle_pos = u.data.site_xpos[u.handle_site_id].ravel()
        palm_pos = u.data.site_xpos[u.grasp_site_id].ravel()
        door_pos = u.data.qpos[u.door_hinge_addrs]
        reward = -0.1 * np.linalg.norm(palm_pos - handle_pos)
        reward += -0.1 * (door_pos - 1.57) * (door_pos - 1.57)
        reward += -1e-5 * np.sum(u.data.qvel**2)
        if door_pos > 0.2:
            reward += 2
        if door_pos > 1.0:
            reward += 8
        if door_pos > 1.35:
            reward += 10
        return float(reward)


class Hammer:
    env_id = "AdroitHandHammer-v1"
    moved_body = "nail_board"

    @staticmethod
    def shift(u) -> None:
        """Learner domain: mass of the hammer body `Object` 1.0, then mj_setConst."""
        oid = u._model_names.body_name2id["Object"]
        u.model.body_mass[oid] = 1.0
        mujoco.mj_setConst(u.model, u.data)

    @staticmethod
    def reward_v0(u) -> float:
        """mj_envs hammer-v0 dense reward, in its own order of operations."""
        obj_pos = u.data.xpos[u.obj_body_id].ravel()
        palm_pos = u.data.site_xpos[u.S_grasp_site_id].ravel()
        tool_pos = u.data.site_xpos[u.tool_site_id].ravel()
        target_pos = u.data.site_xpos[u.target_obj_site_id].ravel()
        goal_pos = u.data.site_xpos[u.goal_site_id].ravel()
        reward = -0.1 * np.linalg.norm(palm_pos - obj_pos)
        reward -= np.linalg.norm(tool_pos - target_pos)
        reward -= 10 * np.linalg.norm(target_pos - goal_pos)
        reward -= 1e-2 * np.linalg.norm(u.data.qvel.ravel())
        if obj_pos[2] > 0.04 and tool_pos[2] > 0.04:
            reward += 2
        if np.linalg.norm(target_pos - goal_pos) < 0.020:
            reward += 25
        if np.linalg.norm(target_pos - goal_pos) < 0.010:
            reward += 75
        return float(reward)


def full_state(u, body_id: int) -> np.ndarray:
    return np.concatenate([u.data.qpos, u.data.qvel, u.model.body_pos[body_id]]).astype(np.float64)


def rollout(kind, name: str, description: str, seed: int, actions, domain: int = 0,
            initial_state_dict: dict | None = None) -> dict:
    """One trajectory. `actions(obs, k)` returns the float32 action of step k (or None to stop)."""
    env = gym.make(kind.env_id)
    u = env.unwrapped
    if domain:
        kind.shift(u)
    body_id = u._model_names.body_name2id[kind.moved_body]
    options = None if initial_state_dict is None else {"initial_state_dict": initial_state_dict}
    obs, _ = env.reset(seed=seed, options=options)
    t = {"name": name, "description": description, "seed": seed, "domain": domain,
         "init_state": full_state(u, body_id), "init_obs": obs.astype(np.float32),
         "actions": [], "obs": [], "reward_v1": [], "reward_v0": [], "success": [], "truncated": [],
         "states": {}}
    k = 0
    while True:
        a = actions(obs, k)
        if a is None:
            break
        a = np.asarray(a, dtype=np.float32)
        obs, r, terminated, truncated, info = env.step(a)
        assert not terminated
        t["actions"].append(a)
        t["obs"].append(obs.astype(np.float32))
        t["reward_v1"].append(float(r))
        t["reward_v0"].append(kind.reward_v0(u))
        t["success"].append(bool(info["success"]))
        t["truncated"].append(bool(truncated))
        k += 1
        if k % STATE_EVERY == 0 or truncated:
            t["states"][k - 1] = full_state(u, body_id)
        if truncated:
            break
    if (k - 1) not in t["states"]:
        t["states"][k - 1] = full_state(u, body_id)
    env.close()
    n = len(t["actions"])
    print(f"  {name}: {n} steps, return v1 {sum(t['reward_v1']):.3f} v0 {sum(t['reward_v0']):.3f}, "
          f"success on {sum(t['success'])} steps", file=sys.stderr)
    return t


def uniform_actions(seed: int, dim: int):
    rng = np.random.default_rng(seed)
    acts = rng.uniform(-1.0, 1.0, size=(200, dim)).astype(np.float32)
    return lambda obs, k: acts[k]


def sine_actions(dim: int):
    """Smooth actions of amplitude 1.5: beyond [-1, 1] (clipped by the env) a third of the time."""
    def f(obs, k):
        j = np.arange(dim)
        return (1.5 * np.sin(0.07 * k + 0.5 * j)).astype(np.float32)
    return f


def expert_actions(expert: Expert):
    return lambda obs, k: expert(obs)


def door(shared: Path) -> list[dict]:
    expert = Expert(shared / "door_expert_policy.npz")
    demos = np.load(shared / "door_human_demos.npz")
    rng = np.random.default_rng(7)
    start = int(demos["episode_starts"][0])
    demo_actions = demos["actions"][start:start + 60]
    init = {"qpos": demos["init_qpos_reconstructed"][0].astype(np.float64),
            "qvel": rng.normal(0.0, 0.05, size=30),
            "door_body_pos": demos["init_door_body_pos"][0].astype(np.float64)}
    return [
        rollout(Door, "random_seed0", "reset(seed=0), uniform random actions, 200 steps (truncated)",
                0, uniform_actions(100, 28)),
        rollout(Door, "expert_seed1", "reset(seed=1), DAPG expert mean actions: opens the door (success)",
                1, expert_actions(expert)),
        rollout(Door, "sine_clipped_seed2", "reset(seed=2), sinusoidal actions of amplitude 1.5 (clipped)",
                2, sine_actions(28)),
        rollout(Door, "demo0_initial_state", "reset(seed=3, initial_state_dict = human demo 0's reconstructed "
                "start, random qvel), the demo's first 60 actions (some outside [-1, 1])",
                3, lambda obs, k: demo_actions[k] if k < len(demo_actions) else None,
                initial_state_dict=init),
        rollout(Door, "learner_domain_expert_seed4", "door panel friction [4, 4, 4], reset(seed=4), "
                "DAPG expert mean actions", 4, expert_actions(expert), domain=1),
    ]


def hammer(shared: Path) -> list[dict]:
    expert = Expert(shared / "hammer_expert_policy.npz")
    rng = np.random.default_rng(8)
    init = {"qpos": np.concatenate([rng.uniform(-0.2, 0.2, size=26), [0.0], rng.uniform(-0.01, 0.01, size=6)]),
            "qvel": rng.normal(0.0, 0.05, size=33),
            "board_pos": np.array([0.05, 0.0, 0.18])}
    return [
        rollout(Hammer, "random_seed0", "reset(seed=0), uniform random actions, 200 steps (truncated)",
                0, uniform_actions(200, 26)),
        rollout(Hammer, "expert_seed1", "reset(seed=1), DAPG expert mean actions: drives the nail in (success)",
                1, expert_actions(expert)),
        rollout(Hammer, "sine_clipped_seed2", "reset(seed=2), sinusoidal actions of amplitude 1.5 (clipped)",
                2, sine_actions(26)),
        rollout(Hammer, "perturbed_initial_state", "reset(seed=3, initial_state_dict = random qpos/qvel, "
                "board at z 0.18), 60 uniform random actions",
                3, lambda obs, k, a=uniform_actions(201, 26): a(obs, k) if k < 60 else None,
                initial_state_dict=init),
        rollout(Hammer, "learner_domain_expert_seed4", "hammer mass 1.0 (+ mj_setConst), reset(seed=4), "
                "DAPG expert mean actions", 4, expert_actions(expert), domain=1),
    ]


def write(out: Path, stem: str, env_id: str, trajs: list[dict]) -> None:
    lengths = np.array([len(t["actions"]) for t in trajs], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    state_rows, states = [], []
    for s0, t in zip(starts, trajs):
        for k, st in sorted(t["states"].items()):
            state_rows.append(s0 + k)
            states.append(st)
    arrays = {
        "starts": starts,
        "lengths": lengths,
        "domain": np.array([t["domain"] for t in trajs], dtype=np.int64),
        "init_state": np.stack([t["init_state"] for t in trajs]),
        "init_obs": np.stack([t["init_obs"] for t in trajs]),
        "actions": np.concatenate([np.stack(t["actions"]) for t in trajs]).astype(np.float32),
        "obs": np.concatenate([np.stack(t["obs"]) for t in trajs]).astype(np.float32),
        "reward_v1": np.concatenate([t["reward_v1"] for t in trajs]).astype(np.float64),
        "reward_v0": np.concatenate([t["reward_v0"] for t in trajs]).astype(np.float64),
        "success": np.concatenate([t["success"] for t in trajs]).astype(np.uint8),
        "truncated": np.concatenate([t["truncated"] for t in trajs]).astype(np.uint8),
        "state_rows": np.array(state_rows, dtype=np.int64),
        "states": np.stack(states).astype(np.float64),
    }
    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / f"{stem}.npz", **arrays)
    meta = {
        "env_id": env_id,
        "versions": {**PINNED, "python": platform.python_version()},
        "state_every": STATE_EVERY,
        "trajectories": [{"name": t["name"], "description": t["description"], "seed": t["seed"],
                          "domain": t["domain"], "steps": int(n)} for t, n in zip(trajs, lengths)],
    }
    (out / f"{stem}.json").write_text(json.dumps(meta, indent=1) + "\n")
    print(f"wrote {out / stem}.npz ({(out / f'{stem}.npz').stat().st_size / 1e3:.0f} kB)", file=sys.stderr)


def bench(seconds: float) -> None:
    """Steps per second of gymnasium.make(ID) with uniform random float32 actions (reset on
    truncation), per second of wall time and of this process' CPU time: the Python side of
    `dail bench --only env/Adroit`."""
    import time

    for kind in (Door, Hammer):
        env = gym.make(kind.env_id)
        rng = np.random.default_rng(0)
        env.reset(seed=0)
        steps, t0, c0 = 0, time.perf_counter(), time.process_time()
        while time.perf_counter() - t0 < seconds:
            for _ in range(100):
                a = rng.uniform(-1.0, 1.0, size=env.action_space.shape).astype(np.float32)
                _, _, _, truncated, _ = env.step(a)
                if truncated:
                    env.reset()
            steps += 100
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        print(json.dumps({"bench": f"python/{kind.env_id}", "steps_per_s": steps / wall,
                          "steps_per_cpu_s": steps / cpu}))
        env.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--bench", type=float, metavar="SECONDS",
                    help="only time the Python environments (steps/s), SECONDS per env")
    shared = Path(os.environ.get("DAIL_SHARED_DIR", REPO.parent / "shared")) / "data" / "adroit"
    ap.add_argument("--shared", type=Path, default=shared,
                    help="folder of the DAPG files (default: $DAIL_SHARED_DIR/data/adroit, "
                         "DAIL_SHARED_DIR defaulting to ../shared beside the repository)")
    args = ap.parse_args()
    if args.bench:
        bench(args.bench)
        return
    for stem, kind, make in [("door", Door, door), ("hammer", Hammer, hammer)]:
        print(f"{kind.env_id}:", file=sys.stderr)
        write(args.out, stem, kind.env_id, make(args.shared))


if __name__ == "__main__":
    main()
