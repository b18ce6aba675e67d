#!/usr/bin/env python3
"""Generate the Gymnasium reference trajectories that the Rust env tests replay.

Requires exactly the Gymnasium version pinned below (checked at start-up). Run from the
repository root:

    python3 -m venv /tmp/gymref && /tmp/gymref/bin/pip install gymnasium==1.4.0 numpy
    /tmp/gymref/bin/python scripts/gym_reference.py            # writes actor/tests/data/gym/*.json
    /tmp/gymref/bin/python scripts/gym_reference.py --out DIR  # write elsewhere

Every trajectory is produced with ``gymnasium.make(ID)`` (so the TimeLimit wrapper is
active), ``reset(seed=0)`` followed by ``env.unwrapped.state = np.array(init_state)``
(TimeLimit's elapsed-step counter is 0 after reset), then the fixed action sequence is
stepped until ``terminated or truncated``. Output is deterministic: all randomness comes
from fixed ``numpy.random.default_rng`` seeds.

File layout (one JSON object per env)::

    {"env_id": ..., "gymnasium_version": ..., "numpy_version": ..., "python_version": ...,
     "trajectories": [{"name": ..., "description": ...,
                       "init_state": [...],          # float64 physical state
                       "init_obs": [...],            # observation of init_state
                       "actions": [...],             # int (discrete) or [float32] (Pendulum)
                       "obs": [[...], ...],          # per step, float32 widened to float64
                       "reward": [...], "terminated": [...], "truncated": [...]}]}

``actions`` has exactly one entry per recorded step. Floats are written with Python's
``repr`` of the float64 value (shortest round-trip), so float32 observations and actions
are exact.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
from pathlib import Path

EXPECTED_GYMNASIUM = "1.4.0"

try:
    import gymnasium as gym
    import numpy as np
except ImportError as exc:  # pragma: no cover - environment problem
    sys.exit(f"gym_reference.py: {exc}; install with: pip install gymnasium=={EXPECTED_GYMNASIUM} numpy")

if gym.__version__ != EXPECTED_GYMNASIUM:
    sys.exit(
        f"gym_reference.py: expected gymnasium=={EXPECTED_GYMNASIUM}, found {gym.__version__} "
        f"(pip install gymnasium=={EXPECTED_GYMNASIUM})"
    )
if int(np.__version__.split(".")[0]) < 2:
    sys.exit(f"gym_reference.py: numpy >= 2 required (NEP 50 promotion), found {np.__version__}")

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUT = REPO / "actor" / "tests" / "data" / "gym"


def _obs(env_id: str, env) -> list[float]:
    """Observation of the current unwrapped state, as Gymnasium builds it."""
    u = env.unwrapped
    if env_id == "CartPole-v1":
        ob = np.array(u.state, dtype=np.float32)
    elif env_id == "Acrobot-v1":
        ob = u._get_ob()
    else:
        ob = u._get_obs()
    return [float(v) for v in ob]


def short(values) -> list[float]:
    """Round to 9 significant digits.

    Initial states are kept short on purpose: serde_json's default float parser (no
    `float_roundtrip` feature) is not correctly rounded for 17-digit literals, and a 1-ulp
    error in an Acrobot initial state grows chaotically. Literals with <= 15 significant
    digits parse exactly.
    """
    return [float(f"{float(v):.9g}") for v in values]


def rollout(env_id: str, name: str, description: str, init_state, policy, max_steps: int = 10_000) -> dict:
    """Run one trajectory. `policy(state, step_index)` returns the action for the step."""
    init_state = short(init_state)
    env = gym.make(env_id)
    env.reset(seed=0)
    env.unwrapped.state = np.array(init_state, dtype=np.float64)
    traj = {
        "name": name,
        "description": description,
        "init_state": [float(v) for v in init_state],
        "init_obs": _obs(env_id, env),
        "actions": [],
        "obs": [],
        "reward": [],
        "terminated": [],
        "truncated": [],
    }
    for k in range(max_steps):
        a = policy(np.array(env.unwrapped.state, dtype=np.float64), k)
        if env_id == "Pendulum-v1":
            act = np.array([a], dtype=np.float32)
            traj["actions"].append([float(act[0])])
        else:
            act = int(a)
            traj["actions"].append(act)
        obs, reward, terminated, truncated, _ = env.step(act)
        traj["obs"].append([float(v) for v in obs])
        traj["reward"].append(float(reward))
        traj["terminated"].append(bool(terminated))
        traj["truncated"].append(bool(truncated))
        if terminated or truncated:
            break
    env.close()
    return traj


def _summary(traj: dict) -> str:
    n = len(traj["obs"])
    return f"{traj['name']}: {n} steps, terminated={traj['terminated'][-1]}, truncated={traj['truncated'][-1]}"


# ---------------------------------------------------------------- CartPole-v1


def cartpole_balance(s, _k) -> int:
    """Linear state-feedback controller that keeps the pole up for 500 steps."""
    return int(0.5 * s[0] + 1.0 * s[1] + 10.0 * s[2] + 2.0 * s[3] > 0)


def cartpole() -> list[dict]:
    trajs = []
    for seed in range(4):
        rng = np.random.default_rng(100 + seed)
        s0 = rng.uniform(-0.05, 0.05, size=4)
        acts = rng.integers(0, 2, size=1000)
        trajs.append(
            rollout("CartPole-v1", f"random_{seed}", "uniform initial state, random actions until the pole falls",
                    s0, lambda s, k, acts=acts: acts[k]))
    trajs.append(rollout("CartPole-v1", "always_left", "constant action 0 from a tilted pole",
                         [0.0, 0.0, 0.05, 0.0], lambda s, k: 0))
    trajs.append(rollout("CartPole-v1", "x_threshold", "cart runs off the right edge (x > 2.4) while upright",
                         [2.3, 1.5, 0.0, 0.0], cartpole_balance))
    trajs.append(rollout("CartPole-v1", "x_threshold_left", "cart runs off the left edge (x < -2.4)",
                         [-2.35, -1.0, 0.01, -0.02], cartpole_balance))
    trajs.append(rollout("CartPole-v1", "theta_negative", "pole falls to theta < -12 deg",
                         [0.0, 0.3, -0.15, -0.5], lambda s, k: 1))
    trajs.append(rollout("CartPole-v1", "balanced_truncation", "controller balances for 500 steps: truncated only",
                         [0.01, -0.02, 0.03, 0.01], cartpole_balance))
    # Balance for k steps, then always push right; pick k so that the pole falls exactly at
    # step 500: terminated and truncated are both true on the same step.
    for switch in range(499, 450, -1):
        pol = lambda s, k, switch=switch: cartpole_balance(s, k) if k < switch else 1
        t = rollout("CartPole-v1", "terminate_at_500", "balance, then push right so that the pole falls exactly on "
                    "step 500: terminated and truncated both true", [0.0, 0.0, 0.01, 0.0], pol)
        if len(t["obs"]) == 500 and t["terminated"][-1]:
            trajs.append(t)
            break
    else:
        raise RuntimeError("no switch step found for terminate_at_500")
    return trajs


# ---------------------------------------------------------------- Acrobot-v1


def acrobot() -> list[dict]:
    trajs = []
    rng = np.random.default_rng(200)
    s0 = rng.uniform(-0.1, 0.1, size=4)
    acts = rng.integers(0, 3, size=1000)
    trajs.append(rollout("Acrobot-v1", "random_short", "uniform initial state, random actions, first 60 steps",
                         s0, lambda s, k: acts[k], max_steps=60))
    trajs.append(rollout("Acrobot-v1", "energy_pump_goal",
                         "torque follows sign(dtheta2): pumps energy until the tip reaches the goal",
                         [0.05, -0.03, 0.0, 0.0], lambda s, k: 2 if s[3] > 0 else 0))
    trajs.append(rollout("Acrobot-v1", "energy_pump_goal_2",
                         "torque opposes sign(dtheta1) from a swinging start until the goal",
                         [0.5, 1.0, -1.0, 2.0], lambda s, k: 0 if s[2] > 0 else 2))
    # Seed chosen so that the episode is truncated (never reaches the goal) and is chaotic
    # enough that computing numpy's `x**2` (libm pow) as `x*x` instead moves the observation
    # by more than 1e-6 before the end (from step 469 on).
    rng = np.random.default_rng(447)
    s0 = rng.uniform([-np.pi, -np.pi, -6.0, -12.0], [np.pi, np.pi, 6.0, 12.0])
    acts_long = rng.integers(0, 3, size=500)
    trajs.append(rollout("Acrobot-v1", "random_truncation_chaotic",
                         "energetic start, random actions for 500 steps without reaching the goal: truncated; "
                         "sensitive to 1-ulp differences (pow vs multiply)",
                         s0, lambda s, k: acts_long[k]))
    trajs.append(rollout("Acrobot-v1", "angles_outside_pi",
                         "fast start with angles outside [-pi, pi] exercising wrap(); reaches the goal quickly",
                         [4.0, -4.5, 12.0, -30.0], lambda s, k: (0, 2, 1)[k % 3], max_steps=40))
    trajs.append(rollout("Acrobot-v1", "velocity_bound_2",
                         "second link spinning beyond 9*pi: bound() clips dtheta2 on several steps",
                         [0.0, 0.0, 0.0, 30.0], lambda s, k: k % 3, max_steps=40))
    trajs.append(rollout("Acrobot-v1", "velocity_bounds_both",
                         "both velocities beyond their bounds (4*pi, 9*pi) at the start",
                         [0.3, -0.2, -14.0, 35.0], lambda s, k: k % 3, max_steps=40))
    trajs.append(rollout("Acrobot-v1", "immediate_goal", "starts above the goal line: terminates on step 1",
                         [2.5, 0.2, 0.0, 0.0], lambda s, k: 2))
    return trajs


# ---------------------------------------------------------------- Pendulum-v1


def pendulum() -> list[dict]:
    trajs = []
    rng = np.random.default_rng(300)
    s0 = rng.uniform([-np.pi, -1.0], [np.pi, 1.0])
    acts = rng.uniform(-2.0, 2.0, size=200).astype(np.float32)
    trajs.append(rollout("Pendulum-v1", "random_truncation", "uniform initial state, random in-bound torques, 200 steps",
                         s0, lambda s, k: acts[k]))
    wide = rng.uniform(-6.0, 6.0, size=200).astype(np.float32)
    edge = [2.0, -2.0, 2.0000002, -2.0000002, 1e6, -1e6, 1.9999999, -1.9999999, 0.0, -0.0, 3.4e38, -3.4e38]
    wide[: len(edge)] = np.array(edge, dtype=np.float32)
    trajs.append(rollout("Pendulum-v1", "clipped_torques",
                         "torques outside [-2, 2] (clipped), exact bounds and huge values",
                         [0.3, -0.7], lambda s, k: wide[k]))
    trajs.append(rollout("Pendulum-v1", "speed_limit_spin",
                         "constant max torque from full speed: thdot clipped at 8, theta winds far past pi",
                         [3.0, 7.9], lambda s, k: 2.0))
    trajs.append(rollout("Pendulum-v1", "unnormalized_start",
                         "theta starts far outside [-pi, pi] (angle_normalize), negative torque",
                         [-10.0, -3.0], lambda s, k: -1.5 + 0.01 * k))
    trajs.append(rollout("Pendulum-v1", "energy_swing_up",
                         "bang-bang swing-up: torque = 2*sign(thdot)",
                         [math.pi, 0.0], lambda s, k: 2.0 if s[1] >= 0 else -2.0, max_steps=120))
    return trajs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for env_id, fname, gen in [
        ("CartPole-v1", "cartpole.json", cartpole),
        ("Acrobot-v1", "acrobot.json", acrobot),
        ("Pendulum-v1", "pendulum.json", pendulum),
    ]:
        trajs = gen()
        doc = {
            "env_id": env_id,
            "gymnasium_version": gym.__version__,
            "numpy_version": np.__version__,
            "python_version": platform.python_version(),
            "trajectories": trajs,
        }
        path = args.out / fname
        # Compact JSON, one trajectory per line (readable diffs, small files).
        compact = dict(separators=(",", ":"), allow_nan=False)
        head = json.dumps({k: v for k, v in doc.items() if k != "trajectories"}, **compact)[:-1]
        body = ",\n".join(json.dumps(t, **compact) for t in trajs)
        text = f'{head},"trajectories":[\n{body}\n]}}\n'
        assert json.loads(text) == doc
        path.write_text(text)
        steps = sum(len(t["obs"]) for t in trajs)
        print(f"{path}: {len(trajs)} trajectories, {steps} steps, {len(text) // 1024} KiB")
        for t in trajs:
            print("   ", _summary(t))


if __name__ == "__main__":
    main()
