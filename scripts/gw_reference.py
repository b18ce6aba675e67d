#!/usr/bin/env python3
"""Record small Gromov-Wasserstein and exact optimal-transport problems solved by POT 0.9.7, as
JSON in learner/tests/data/gw/, for the unit tests of learner/src/gromov.rs and
learner/src/emd.rs (they must agree with these to 1e-6).

    scripts/setup_python.sh                      # once: .venv with the pinned pot, numpy, scipy
    .venv/bin/python scripts/gw_reference.py     # rewrites learner/tests/data/gw/*.json
    .venv/bin/python scripts/gw_reference.py --bench 1000   # POT's time for one coupling
    # (OMP_NUM_THREADS=T OPENBLAS_NUM_THREADS=T to set its BLAS threads)

The problems are fixed by the seed, so a rerun with the pinned versions writes the same files.

* gw.json: random point clouds (2-D and 3-D) turned into Euclidean distance matrices scaled to
  a maximum of 1, n, m in {5, 8, 13} (square and rectangular couplings), uniform and
  non-uniform weights, and one pair of asymmetric matrices (POT's non-symmetric gradient).
  For each, ``ot.gromov.gromov_wasserstein`` (exact, conditional gradient, defaults) and
  ``ot.gromov.entropic_gromov_wasserstein`` (``solver='PGD'``, defaults ``max_iter=1000``,
  ``tol=1e-9``) for epsilon in {5e-3, 1e-2, 1e-1}, all with ``loss_fun='square_loss'`` and
  ``log=True`` (the loss is ``log['gw_dist']``); with the exact coupling, GWIL's per-step
  rewards ``-(tensor_product(init_matrix(...), T) * T).sum(axis=0)`` as the GWIL reference
  code computes them; and ``ot.gromov.fused_gromov_wasserstein`` (defaults, exact line search)
  with a random feature cost matrix for alpha in {0.1, 0.5, 0.9}.
* emd.json: ``ot.emd`` on random cost matrices (distinct costs, so that the optimal plan is
  unique), one with zero weights, and one with few distinct integer costs (``"ties": true``:
  many optimal plans, to check that the network simplex breaks ties as POT's does), and one
  stopped by a small ``numItermax`` (the plan POT returns then, marginals not met).

Matrices are written row-major as flat lists; floats as Python's repr, which reads back to the
same float64.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np
import ot
import scipy

OUT = Path(__file__).resolve().parent.parent / "learner" / "tests" / "data" / "gw"
EPSILONS = [5e-3, 1e-2, 1e-1]
FUSED_ALPHAS = [0.1, 0.5, 0.9]


def distances(x: np.ndarray) -> np.ndarray:
    """Euclidean distance matrix of the rows of x, scaled to a maximum of 1 (exactly symmetric,
    zero diagonal)."""
    d = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(-1))
    return d / d.max()


def weights(rng: np.random.Generator, n: int, uniform: bool) -> np.ndarray:
    if uniform:
        return ot.unif(n)
    w = rng.uniform(0.2, 1.0, n)
    return w / w.sum()


def flat(a: np.ndarray) -> list[float]:
    return [float(x) for x in np.asarray(a, dtype=np.float64).ravel()]


def caught(fn):
    """fn() and the warnings it raised."""
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        out = fn()
    return out, sorted({str(x.message).split("\n")[0] for x in w})


def gw_problems(rng: np.random.Generator) -> list[dict]:
    specs = [
        ("sq5-unif", 5, 5, 2, True),
        ("sq8-nonunif", 8, 8, 2, False),
        ("sq13-unif", 13, 13, 3, True),
        ("rect5x8-nonunif", 5, 8, 2, False),
        ("rect13x8-unif", 13, 8, 3, True),
        ("rect8x13-nonunif", 8, 13, 2, False),
    ]
    problems = []
    for name, n, m, dim, uniform in specs:
        c1 = distances(rng.normal(size=(n, dim)))
        c2 = distances(rng.normal(size=(m, dim)))
        problems.append(dict(name=name, c1=c1, c2=c2, p=weights(rng, n, uniform),
                             q=weights(rng, m, uniform)))
    # Asymmetric structure matrices: POT averages the gradients of C and of C^T.
    n, m = 5, 8
    c1 = rng.uniform(0, 1, (n, n))
    c2 = rng.uniform(0, 1, (m, m))
    np.fill_diagonal(c1, 0)
    np.fill_diagonal(c2, 0)
    problems.append(dict(name="asym5x8-nonunif", c1=c1, c2=c2, p=weights(rng, n, False),
                         q=weights(rng, m, False)))
    out = []
    feature_rng = np.random.default_rng(29)
    for pr in problems:
        c1, c2, p, q = pr["c1"], pr["c2"], pr["p"], pr["q"]
        (t, log), warn = caught(lambda: ot.gromov.gromov_wasserstein(
            c1, c2, p, q, loss_fun="square_loss", log=True))
        # GWIL's per-step reward of the second trajectory (facebookresearch/gwil,
        # replay_buffer.compute_gw_reward): minus the column sums of tens * T.
        const_c, h1, h2 = ot.gromov.init_matrix(c1, c2, p, q, loss_fun="square_loss")
        rewards = -(ot.gromov.tensor_product(const_c, h1, h2, t) * t).sum(axis=0)
        exact = dict(plan=flat(t), loss=float(log["gw_dist"]), iterations=len(log["loss"]) - 1,
                     warnings=warn, gwil_rewards=flat(rewards))
        entropic = []
        for eps in EPSILONS:
            (t, log), warn = caught(lambda: ot.gromov.entropic_gromov_wasserstein(
                c1, c2, p, q, loss_fun="square_loss", epsilon=eps, max_iter=1000, tol=1e-9,
                solver="PGD", log=True))
            entropic.append(dict(epsilon=eps, max_iter=1000, tol=1e-9, plan=flat(t),
                                 loss=float(log["gw_dist"]), checks=len(log["err"]),
                                 warnings=warn))
        # Fused GW with a feature cost between the two sides, from a stream of its own (so
        # that every other recorded problem stays as it was).
        feat = feature_rng.uniform(0, 1, (len(p), len(q)))
        fused = []
        for alpha in FUSED_ALPHAS:
            (t, log), warn = caught(lambda: ot.gromov.fused_gromov_wasserstein(
                feat, c1, c2, p, q, loss_fun="square_loss", alpha=alpha, log=True))
            fused.append(dict(alpha=alpha, plan=flat(t), loss=float(log["fgw_dist"]),
                              iterations=len(log["loss"]) - 1, warnings=warn))
        out.append(dict(name=pr["name"], n=len(p), m=len(q), c1=flat(c1), c2=flat(c2),
                        p=flat(p), q=flat(q), exact=exact, entropic=entropic,
                        features=flat(feat), fused=fused))
    return out


def emd_problems(rng: np.random.Generator) -> list[dict]:
    specs = [
        ("emd5x5-unif", 5, 5, True),
        ("emd8x13-nonunif", 8, 13, False),
        ("emd13x8-nonunif", 13, 8, False),
        ("emd13x13-unif", 13, 13, True),
    ]
    problems = []
    for name, n, m, uniform in specs:
        problems.append(dict(name=name, a=weights(rng, n, uniform), b=weights(rng, m, uniform),
                             M=rng.uniform(0, 1, (n, m)), ties=False))
    a, b = weights(rng, 8, False), weights(rng, 8, False)
    a[[1, 6]] = 0
    b[[3]] = 0
    problems.append(dict(name="emd8x8-zeros", a=a / a.sum(), b=b / b.sum(),
                         M=rng.uniform(0, 1, (8, 8)), ties=False))
    problems.append(dict(name="emd13x13-ties", a=ot.unif(13), b=ot.unif(13),
                         M=rng.integers(0, 4, (13, 13)).astype(np.float64), ties=True))
    # The pivot cap: the simplex stops after numItermax - 1 pivots, with the flow it has.
    problems.append(dict(problems[1], name="emd8x13-nonunif-cap6", max_iter=6))
    out = []
    for pr in problems:
        max_iter = pr.get("max_iter", 100000)
        (g, log), warn = caught(lambda: ot.emd(pr["a"], pr["b"], pr["M"], numItermax=max_iter,
                                               log=True))
        out.append(dict(name=pr["name"], n=len(pr["a"]), m=len(pr["b"]), ties=pr["ties"],
                        max_iter=max_iter, a=flat(pr["a"]), b=flat(pr["b"]), M=flat(pr["M"]),
                        plan=flat(g), cost=float(log["cost"]), optimal=log["result_code"] == 1,
                        warnings=warn))
    return out


def walk(seed: int, n: int) -> np.ndarray:
    """A 2-D random walk of n steps from 0, each coordinate's step uniform in [-1, 1) from
    splitmix64(seed): the trajectories `dail bench`'s gw/ lines build the same way
    (launch/src/bench_learner.rs), so both sides time the same problem."""
    mask = (1 << 64) - 1
    state = seed
    steps = np.empty((n, 2))
    for i in range(2 * n):
        state = (state + 0x9E3779B97F4A7C15) & mask
        z = state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
        z ^= z >> 31
        steps.flat[i] = (z >> 11) * 2.0**-53 * 2.0 - 1.0
    x = np.zeros((n, 2))
    for t in range(1, n):
        x[t] = x[t - 1] + steps[t]
    return x


def bench(n: int) -> None:
    """POT's time for one coupling of two random 2-D trajectories of n steps (uniform weights),
    the problem `dail bench --only gw/` times."""
    x, y = walk(1, n), walk(2, n)
    c1, c2, p, q = distances(x), distances(y), ot.unif(n), ot.unif(n)
    for name, fn in [
        ("exact", lambda: ot.gromov.gromov_wasserstein(c1, c2, p, q, log=True)),
        ("entropic eps=1e-2", lambda: ot.gromov.entropic_gromov_wasserstein(
            c1, c2, p, q, epsilon=1e-2, log=True)),
        ("entropic eps=1e-1", lambda: ot.gromov.entropic_gromov_wasserstein(
            c1, c2, p, q, epsilon=1e-1, log=True)),
    ]:
        t0, c0 = time.perf_counter(), time.process_time()
        (_, log), warn = caught(fn)
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
        print(json.dumps({"pot": name, "n": n, "seconds": dt, "cpu_seconds": dc,
                          "loss": float(log["gw_dist"]), "warnings": warn}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bench", type=int, metavar="N",
                    help="time POT on one N x N problem instead of writing the data")
    args = ap.parse_args()
    if args.bench:
        bench(args.bench)
        return
    rng = np.random.default_rng(17)
    meta = dict(pot=ot.__version__, numpy=np.__version__, scipy=scipy.__version__,
                script="scripts/gw_reference.py")
    OUT.mkdir(parents=True, exist_ok=True)
    for fname, rows in [("gw.json", gw_problems(rng)), ("emd.json", emd_problems(rng))]:
        path = OUT / fname
        path.write_text(json.dumps(dict(meta=meta, problems=rows), indent=None) + "\n")
        print(f"{path.relative_to(OUT.parents[3])}: {len(rows)} problems, "
              f"{path.stat().st_size} bytes")


if __name__ == "__main__":
    main()
