#!/usr/bin/env python3
"""Rebuild a dail policy from a checkpoint file with numpy and safetensors alone, and print its
deterministic actions for given observations, one JSON line each, as `dail act` prints them.

    scripts/setup_python.sh                      # once: .venv with the pinned numpy, safetensors
    .venv/bin/python scripts/checkpoint_reference.py RUN/checkpoints/ckpt-00000004.safetensors \\
        --obs '[[1, 0, 0], [0, 1, 0.5]]'

The integration test `checkpoints::torch_names` compares these lines with `dail act` on the
same file and observations. Everything here is what a PyTorch user does (README, "Loading a
checkpoint in PyTorch"), in numpy and in float32 as torch computes:

* the policy network is ``meta["nets"]["policy"]``: sizes ``[in, h1, ..., out]`` and the
  activation between every two Linear layers; layer k of ``torch.nn.Sequential`` is child
  ``2k``, with ``policy.{2k}.weight`` of shape ``[out, in]`` and ``policy.{2k}.bias``;
* its input is the observation normalised by ``meta["policy"]["obs_normalizer"]``:
  ``clip((obs - mean) / sqrt(var + eps), -clip, clip)`` when ``enabled``, the raw observation
  otherwise;
* ``meta["policy"]["head"]`` turns the output into the action: ``categorical``: the outputs are
  logits, the action their argmax (the first on a tie); ``gaussian``: the outputs are the means
  (``policy.log_std`` holds the log standard deviation), the action is the mean clipped to
  ``[low, high]``, as the environment clips it.

Each line: ``{"logits": [...], "action": K}`` or ``{"mean": [...], "action": [...]}``, the
float32 values written as the float64 numbers they are.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
from safetensors import safe_open
from safetensors.numpy import load_file

ACTIVATIONS = {"tanh": np.tanh, "relu": lambda z: np.maximum(z, np.float32(0))}


def load(path: str) -> tuple[dict[str, np.ndarray], dict]:
    """The tensors and the ``meta`` JSON of a dail checkpoint."""
    tensors = load_file(path)
    with safe_open(path, framework="np") as f:
        md = f.metadata()
    if md.get("format") != "dail-gan-checkpoint":
        sys.exit(f"{path}: not a dail checkpoint")
    meta = json.loads(md["meta"])
    if "nets" not in meta:
        sys.exit(f"{path}: no per-layer networks (a checkpoint of format version 1)")
    return tensors, meta


class Policy:
    """The policy of a checkpoint: normaliser, Linear layers, action head."""

    def __init__(self, tensors: dict[str, np.ndarray], meta: dict):
        net = meta["nets"]["policy"]
        sizes = net["sizes"]
        self.act = ACTIVATIONS[net["activation"]]
        self.layers = []
        for k in range(len(sizes) - 1):
            w = tensors[f"policy.{2 * k}.weight"]
            b = tensors[f"policy.{2 * k}.bias"]
            assert w.shape == (sizes[k + 1], sizes[k]) and b.shape == (sizes[k + 1],), (w.shape, b.shape)
            self.layers.append((w, b))
        n = meta["policy"]["obs_normalizer"]
        self.enabled = n["enabled"]
        self.mean = np.asarray(n["mean"], np.float32)
        self.var = np.asarray(n["var"], np.float32)
        self.clip = np.float32(n["clip"])
        self.eps = np.float32(n["eps"])
        self.head = meta["policy"]["head"]

    def normalise(self, obs: np.ndarray) -> np.ndarray:
        if not self.enabled:
            return obs
        z = (obs - self.mean) / np.sqrt(self.var + self.eps)
        return np.clip(z, -self.clip, self.clip)

    def outputs(self, obs: np.ndarray) -> np.ndarray:
        """Logits or means of ``obs`` (rows × obs_dim, raw), float32."""
        h = self.normalise(obs.astype(np.float32))
        for k, (w, b) in enumerate(self.layers):
            h = h @ w.T + b
            if k + 1 < len(self.layers):
                h = self.act(h)
        return h

    def lines(self, obs: np.ndarray) -> list[dict]:
        out = self.outputs(obs)
        if self.head["kind"] == "categorical":
            return [{"logits": [float(v) for v in z], "action": int(np.argmax(z))} for z in out]
        low = np.asarray(self.head["low"], np.float32)
        high = np.asarray(self.head["high"], np.float32)
        return [{"mean": [float(v) for v in m], "action": [float(v) for v in np.clip(m, low, high)]}
                for m in out]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--obs", required=True, help="JSON: one observation or an array of them")
    a = ap.parse_args()
    obs = np.asarray(json.loads(a.obs), np.float64)
    if obs.ndim == 1:
        obs = obs[None, :]
    tensors, meta = load(a.checkpoint)
    for line in Policy(tensors, meta).lines(obs):
        print(json.dumps(line))


if __name__ == "__main__":
    main()
