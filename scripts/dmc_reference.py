#!/usr/bin/env python3
"""Record the dm_control suite trajectories that the Rust dm_control envs' parity tests replay.

Run from anywhere (any python3 >= 3.10 with venv and pip):

    python3 scripts/dmc_reference.py              # writes actor/tests/data/dmc/*.{npz,json}
    python3 scripts/dmc_reference.py --out DIR    # write elsewhere
    python3 scripts/dmc_reference.py --setup-only # only create the venv (scripts/peer_bench.py --dmc uses it)

Unless it already runs inside it, the script creates the virtual environment .venv-dmc
(git-ignored) with the pinned packages below from PyPI and re-runs itself there.

Every trajectory is produced with ``gymnasium.make("dm_control/<domain>-swingup-v0")`` (Shimmy's
wrapper around ``dm_control.suite.load(domain, "swingup")``), ``reset(seed=...)``, optionally a
set initial state, then a fixed sequence of float32 actions. A set initial state is written the
way a suite task's ``initialize_episode`` writes its draw: inside ``physics.reset_context()``
(``mj_resetData``, then qpos and qvel, then ``mj_forward`` with actuation disabled); the
observation is then the task's ``get_observation``. Observations are Gymnasium's flattening
of the observation dict (``gymnasium.spaces.flatten`` on the env's ``Dict`` space: the values
concatenated in the space's key order), rounded to float32.

What is recorded per environment, in one plain ``np.savez`` archive ``<domain>.npz`` (little
endian, C order; trajectories concatenated, trajectory ``i`` is rows
``starts[i] .. starts[i] + lengths[i]``):

* ``starts``, ``lengths`` (i8 [T]);
* ``init_state`` (f8 [T, S]): after reset, qpos ++ qvel, exactly;
* ``init_obs`` (f4 [T, O]): the observation of that state;
* ``actions`` (f4 [N, A]): the action passed to ``step`` (dm_control writes it into ``ctrl``
  unchanged; MuJoCo clamps it to ``ctrlrange`` where it computes the force);
* ``obs`` (f4 [N, O]): the observation after each step, rounded to f4;
* ``reward`` (f8 [N]); ``terminated``, ``truncated`` (u1 [N]);
* ``state_rows`` (i8 [M]), ``states`` (f8 [M, S]): the state after every 10th step of each
  trajectory and after its last step;
* pendulum only: ``cosine_bound`` (f8 [1]), the task's ``_COSINE_BOUND`` (cos 8°).

``<domain>.json`` holds the trajectories' names and descriptions, the observation dict's key
order (dm_control's and the Gymnasium ``Dict`` space's, which the flattening follows), the
timestep, substeps and step limit, and the package versions.

``tolerance.npz`` holds ``dm_control.utils.rewards.tolerance`` on a grid of inputs for every
sigmoid, through its scalar path (``x`` a Python float) and its array path (``x`` an array):
arrays ``x`` (f8 [K]) and ``scalar_<sigmoid>_<case>``, ``array_<sigmoid>_<case>`` (f8 [K]),
with the cases' bounds, margin and value_at_margin in ``tolerance.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

# The whole environment, so that a later run resolves to the same packages.
PINNED = {
    "dm-control": "1.0.50",
    "mujoco": "3.17.0",
    "numpy": "2.4.6",
    "gymnasium": "1.4.0",
    "shimmy": "2.0.1",
    # Shimmy's dm_control wrapper imports gymnasium's MuJoCo renderer, which needs these two.
    "imageio": "2.38.2",
    "packaging": "26.4",
    # The rest of what the packages above require.
    "absl-py": "2.5.1",
    "attrs": "26.1.0",
    "certifi": "2026.10.19.post1",
    "charset-normalizer": "3.5.3",
    "cloudpickle": "3.1.3",
    "dm-env": "2.0",
    "dm-tree": "0.1.10",
    "etils": "1.15.0",
    "farama-notifications": "0.0.6",
    "fsspec": "2026.9.0",
    "glfw": "2.11.1",
    "idna": "3.22",
    "labmaze": "1.0.6",
    "lxml": "6.2.1",
    "pillow": "13.0.0",
    "protobuf": "7.37.0",
    "pyopengl": "4.0.0",
    "pyparsing": "3.3.4",
    "requests": "2.34.2",
    "scipy": "1.17.1",
    "tqdm": "4.70.2",
    "typing-extensions": "4.16.0",
    "urllib3": "2.8.1",
    "websockets": "17.4",
    "wrapt": "2.5.2",
    "zipp": "4.1.2",
}
REPO = Path(__file__).resolve().parent.parent
VENV = REPO / ".venv-dmc"
DEFAULT_OUT = REPO / "actor" / "tests" / "data" / "dmc"


def _versions_ok() -> bool:
    try:
        from importlib.metadata import version

        return all(version(name) == v for name, v in PINNED.items())
    except Exception:  # noqa: BLE001 - any missing package means "not ready"
        return False


def _bootstrap() -> None:
    """Re-run inside .venv-dmc, creating it first if needed."""
    if _versions_ok():
        return
    py = VENV / "bin" / "python"
    if Path(sys.prefix).resolve() == VENV.resolve():
        sys.exit("dmc_reference.py: the venv does not have the pinned versions; delete "
                 f"{VENV.relative_to(REPO)} and run again")
    if not py.exists():
        print(f"dmc_reference.py: creating {VENV.relative_to(REPO)}", file=sys.stderr)
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
    subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                    *[f"{k}=={v}" for k, v in PINNED.items()]], check=True)
    os.execv(str(py), [str(py), str(Path(__file__).resolve()), *sys.argv[1:]])


_bootstrap()
if "--setup-only" in sys.argv[1:]:
    sys.exit(0)

os.environ.setdefault("MUJOCO_GL", "disable")  # nothing is rendered

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import shimmy  # noqa: E402
from dm_control.suite import pendulum as dmc_pendulum  # noqa: E402
from dm_control.utils import rewards  # noqa: E402

gym.register_envs(shimmy)

STATE_EVERY = 10


# ------------------------------------------------------------------------- action sequences


def uniform_actions(seed: int, n: int = 1000):
    acts = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(n, 1)).astype(np.float32)
    return lambda obs, ph, k: acts[k] if k < n else None


def sine_actions(n: int, amplitude: float = 1.5, freq: float = 0.05):
    """Smooth actions, beyond [-1, 1] a third of the time at amplitude 1.5 (MuJoCo clamps)."""
    return lambda obs, ph, k: (np.array([amplitude * np.sin(freq * k)], dtype=np.float32)
                               if k < n else None)


def constant_actions(n: int, value: float):
    return lambda obs, ph, k: np.array([value], dtype=np.float32) if k < n else None


def wrap(angle: float) -> float:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def pendulum_swingup(obs, ph, k):
    """Energy pumping (torque along the velocity while below the upright energy), then PD near
    the top: swings up and balances."""
    zz, _, w = obs
    energy = 0.5 * 0.25 * w * w + 9.81 * 0.5 * zz
    if zz > 0.93:
        u = -(8 * np.sin(ph.data.qpos[0]) + 1.5 * w)
    else:
        u = np.sign(w) if energy < 9.81 * 0.5 else -0.2 * np.sign(w)
    return np.array([np.clip(u, -1, 1)], dtype=np.float32)


def cartpole_swingup(obs, ph, k):
    """Pole energy pumping through the cart, then PD on pole angle and cart near the top."""
    x, zz, _, xd, w = obs
    energy = 0.5 * w * w * (0.1 / 3) + 0.1 * 9.81 * 0.5 * zz
    if zz > 0.9:
        u = 20 * wrap(ph.data.qpos[1]) + 4 * w + 1.0 * x + 1.5 * xd
    else:
        u = -(0.1 * 9.81 * 0.5 - energy) * w * zz * 40 - 0.5 * x - 0.5 * xd
    return np.array([np.clip(u, -1, 1)], dtype=np.float32)


def acrobot_swingup(obs, ph, k):
    """Bang-bang on the elbow velocity: pumps energy, the tip reaches the target now and then."""
    w2 = obs[5]
    return np.array([np.sign(w2) if abs(w2) > 0.01 else 1.0], dtype=np.float32)


# ------------------------------------------------------------------------- recording


def state_of(ph) -> np.ndarray:
    return np.concatenate([ph.data.qpos, ph.data.qvel]).astype(np.float64)


def rollout(env_id: str, name: str, description: str, seed: int, actions,
            init: tuple[list[float], list[float]] | None = None) -> dict:
    """One trajectory. `actions(obs, physics, k)` returns the float32 action of step k (or None
    to stop); a truncating step ends the trajectory."""
    env = gym.make(env_id)
    u = env.unwrapped
    ph, task = u._env.physics, u._env.task
    obs, _ = env.reset(seed=seed)
    if init is not None:
        qpos, qvel = init
        with ph.reset_context():
            ph.data.qpos[:] = qpos
            ph.data.qvel[:] = qvel
        obs = shimmy.utils.dm_env.dm_obs2gym_obs(task.get_observation(ph))
    flat = gym.spaces.flatten(u.observation_space, obs)
    t = {"name": name, "description": description, "seed": seed, "init_state": state_of(ph),
         "init_obs": flat.astype(np.float32), "actions": [], "obs": [], "reward": [],
         "terminated": [], "truncated": [], "states": {}}
    k = 0
    while True:
        a = actions(flat, ph, k)
        if a is None:
            break
        a = np.asarray(a, dtype=np.float32)
        obs, r, terminated, truncated, _ = env.step(a)
        flat = gym.spaces.flatten(u.observation_space, obs)
        assert flat.dtype == np.float64
        t["actions"].append(a)
        t["obs"].append(flat.astype(np.float32))
        t["reward"].append(float(r))
        t["terminated"].append(bool(terminated))
        t["truncated"].append(bool(truncated))
        k += 1
        if k % STATE_EVERY == 0 or truncated or terminated:
            t["states"][k - 1] = state_of(ph)
        if truncated or terminated:
            break
    if (k - 1) not in t["states"]:
        t["states"][k - 1] = state_of(ph)
    env.close()
    print(f"  {name}: {k} steps, return {sum(t['reward']):.3f}, "
          f"truncated {any(t['truncated'])}", file=sys.stderr)
    return t


def pendulum() -> list[dict]:
    e = "dm_control/pendulum-swingup-v0"
    return [
        rollout(e, "random_seed0", "reset(seed=0), uniform random actions, 1000 steps (truncated)",
                0, uniform_actions(100)),
        rollout(e, "swingup_seed1", "reset(seed=1), energy pumping then PD: swings up and "
                "balances (reward 1 on most steps), 1000 steps (truncated)", 1, pendulum_swingup),
        rollout(e, "sine_clipped_set_state", "set state (2.5, -3.0), actions 1.5 sin(0.05 k) "
                "(clamped by MuJoCo a third of the time), 400 steps", 2, sine_actions(400),
                init=([2.5], [-3.0])),
        rollout(e, "near_upright_set_state", "set state (0.05, 0.3), uniform random actions: "
                "crosses the 8 degree bound of the reward, 300 steps", 3, uniform_actions(101, 300),
                init=([0.05], [0.3])),
        rollout(e, "fast_spin_set_state", "set state (-1.0, 25.0), zero torque, 300 steps",
                4, constant_actions(300, 0.0), init=([-1.0], [25.0])),
    ]


def cartpole() -> list[dict]:
    e = "dm_control/cartpole-swingup-v0"
    return [
        rollout(e, "random_seed0", "reset(seed=0), uniform random actions, 1000 steps (truncated)",
                0, uniform_actions(200)),
        rollout(e, "swingup_seed1", "reset(seed=1), energy pumping then PD: swings up and "
                "balances, 1000 steps (truncated)", 1, cartpole_swingup),
        rollout(e, "sine_clipped_set_state", "set state (0.3, 2.0, 0.5, -1.0), actions "
                "1.5 sin(0.05 k) (clamped a third of the time), 400 steps", 2, sine_actions(400),
                init=([0.3, 2.0], [0.5, -1.0])),
        rollout(e, "into_the_slider_limit", "set state (1.5, 0.1, 0.0, 0.0), full force to the "
                "right: the cart runs into the slider's range limit, 300 steps", 3,
                constant_actions(300, 1.0), init=([1.5, 0.1], [0.0, 0.0])),
        rollout(e, "near_upright_set_state", "set state (0.0, 0.02, 0.1, 0.2), uniform random "
                "actions, 300 steps", 4, uniform_actions(201, 300),
                init=([0.0, 0.02], [0.1, 0.2])),
    ]


def acrobot() -> list[dict]:
    e = "dm_control/acrobot-swingup-v0"
    return [
        rollout(e, "random_seed0", "reset(seed=0), uniform random actions, 1000 steps (truncated)",
                0, uniform_actions(300)),
        rollout(e, "swingup_seed1", "reset(seed=1), bang-bang on the elbow velocity: the tip "
                "reaches the target on some steps, 1000 steps (truncated)", 1, acrobot_swingup),
        rollout(e, "sine_clipped_set_state", "set state (3.0, -0.5, 1.0, 2.0), actions "
                "1.5 sin(0.05 k) (clamped a third of the time), 400 steps", 2, sine_actions(400),
                init=([3.0, -0.5], [1.0, 2.0])),
        rollout(e, "near_upright_set_state", "set state (0.05, -0.1, 0.0, 0.3), uniform random "
                "actions, 300 steps", 3, uniform_actions(301, 300),
                init=([0.05, -0.1], [0.0, 0.3])),
    ]


def versions() -> dict:
    from importlib.metadata import version

    return {**{k: version(k) for k in ("dm-control", "mujoco", "numpy", "gymnasium", "shimmy")},
            "python": platform.python_version()}


def write(out: Path, stem: str, env_id: str, trajs: list[dict], extra: dict) -> None:
    lengths = np.array([len(t["actions"]) for t in trajs], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    state_rows, states = [], []
    for s0, t in zip(starts, trajs):
        for k, st in sorted(t["states"].items()):
            state_rows.append(s0 + k)
            states.append(st)
    cat = lambda key, dtype: np.concatenate([np.asarray(t[key]) for t in trajs]).astype(dtype)  # noqa: E731
    arrays = {
        "starts": starts,
        "lengths": lengths,
        "init_state": np.stack([t["init_state"] for t in trajs]),
        "init_obs": np.stack([t["init_obs"] for t in trajs]),
        "actions": np.concatenate([np.stack(t["actions"]) for t in trajs]).astype(np.float32),
        "obs": np.concatenate([np.stack(t["obs"]) for t in trajs]).astype(np.float32),
        "reward": cat("reward", np.float64),
        "terminated": cat("terminated", np.uint8),
        "truncated": cat("truncated", np.uint8),
        "state_rows": np.array(state_rows, dtype=np.int64),
        "states": np.stack(states).astype(np.float64),
        **extra,
    }
    env = gym.make(env_id)
    u = env.unwrapped
    dm_env = u._env
    meta = {
        "env_id": env_id,
        "versions": versions(),
        "obs_keys_dm_control": list(dm_env.observation_spec().keys()),
        "obs_keys_gymnasium": list(u.observation_space.spaces.keys()),
        "obs_shapes": {k: list(s.shape) for k, s in u.observation_space.spaces.items()},
        "action_space": {"low": u.action_space.low.tolist(), "high": u.action_space.high.tolist()},
        "timestep": dm_env.physics.timestep(),
        "n_sub_steps": dm_env._n_sub_steps,
        "step_limit": dm_env._step_limit,
        "integrator": int(dm_env.physics.model.opt.integrator),
        "state_every": STATE_EVERY,
        "trajectories": [{"name": t["name"], "description": t["description"], "seed": t["seed"],
                          "steps": int(n)} for t, n in zip(trajs, lengths)],
    }
    env.close()
    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / f"{stem}.npz", **arrays)
    (out / f"{stem}.json").write_text(json.dumps(meta, indent=1) + "\n")
    print(f"wrote {out / stem}.npz ({(out / f'{stem}.npz').stat().st_size / 1e3:.0f} kB)",
          file=sys.stderr)


SIGMOIDS = ["gaussian", "hyperbolic", "long_tail", "reciprocal", "cosine", "linear", "quadratic",
            "tanh_squared"]
# (bounds, margin, value_at_margin) per case; the value 0 only where the sigmoid allows it.
TOLERANCE_CASES = {
    "point": ((0.0, 0.0), 1.0, 0.1),
    "interval": ((-0.5, 0.25), 1.7, 0.3),
    "wide_margin": ((0.0, 0.2), 5.0, 0.1),
    "zero_at_margin": ((0.0, 0.0), 1.0, 0.0),
    "no_margin": ((-0.5, 0.25), 0.0, 0.1),
}


def tolerance_table(out: Path) -> None:
    x = np.concatenate([np.linspace(-4.0, 4.0, 41), [-0.5, 0.25, 1e-9, -1e-9, 0.0, 1.0, -1.0,
                                                      1.7, 2.7, -2.2, 1e3, -1e3]])
    arrays = {"x": x}
    cases = {}
    for sig in SIGMOIDS:
        for case, (bounds, margin, vam) in TOLERANCE_CASES.items():
            if vam == 0.0 and sig not in ("cosine", "linear", "quadratic"):
                continue
            key = f"{sig}_{case}"
            kw = dict(bounds=bounds, margin=margin, sigmoid=sig, value_at_margin=vam)
            with np.errstate(over="ignore"):  # cosh(1e3 * scale) is inf: the sigmoid is 0
                arrays[f"scalar_{key}"] = np.array([rewards.tolerance(float(v), **kw) for v in x])
                arrays[f"array_{key}"] = np.asarray(rewards.tolerance(x.copy(), **kw),
                                                    dtype=np.float64)
            cases[key] = {"sigmoid": sig, "bounds": list(bounds), "margin": margin,
                          "value_at_margin": vam}
    np.savez(out / "tolerance.npz", **arrays)
    (out / "tolerance.json").write_text(json.dumps({"versions": versions(), "cases": cases},
                                                   indent=1) + "\n")
    print(f"wrote {out / 'tolerance.npz'} ({len(cases)} cases)", file=sys.stderr)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--setup-only", action="store_true", help="only create the venv")
    args = ap.parse_args()
    for stem, make, extra in [
        ("pendulum", pendulum, {"cosine_bound": np.array([dmc_pendulum._COSINE_BOUND])}),
        ("cartpole", cartpole, {}),
        ("acrobot", acrobot, {}),
    ]:
        env_id = f"dm_control/{stem}-swingup-v0"
        print(f"{env_id}:", file=sys.stderr)
        write(args.out, stem, env_id, make(), extra)
    tolerance_table(args.out)


if __name__ == "__main__":
    main()
