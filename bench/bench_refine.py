"""Projected wall time of the refine stage at paper scale, from small measured samples (this machine).

    python bench/bench_refine.py [--rollouts-per-s 20.8]

Measures, with the paper's network (4 x 256, quad.surrogate.network) and the params.yaml refine
defaults: one proposal descent step (all starts of a sample of nodes, every member), one
re-optimisation step (optimise's loss through the ensemble mean), one warm-start epoch of one
member on a sample of rows; then scales each linearly to 195 nodes, refine.ensemble members,
refine.replay_rows + the refinement's rows per member and round, and adds the rollouts at --rollouts-per-s (default: the
collection's measured paper-scale rate, README). Timings on a loaded machine are noisy; the
projection is what the defaults cost, to be checked by the paper-scale run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from quad.config import load_params
from quad.methods.refine_propose import descend
from quad.surrogate.bootstrap import fine_tune
from quad.surrogate.ensemble import Ensemble
from quad.surrogate.network import Normalisation, build_network


def _time(fn, repeat: int = 3) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - start) / repeat


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rollouts-per-s", type=float, default=20.8)
    ap.add_argument("--nodes", type=int, default=195)
    ap.add_argument("--train-rows", type=int, default=36_000)
    args = ap.parse_args()
    params = load_params("params.yaml")
    r, t = params.refine, params.train
    torch.set_num_threads(r.threads)
    norm = Normalisation(np.zeros(24), np.ones(24), np.zeros(13), np.ones(13))
    torch.manual_seed(0)
    ens = Ensemble([build_network(24, 13, t.hidden_layers, t.hidden_units) for _ in range(r.ensemble)], norm)
    sample_nodes, starts = 20, 2 + r.random_starts
    desired = np.zeros((sample_nodes, 12))
    x0 = np.random.default_rng(0).uniform(-2.3, 4.6, (sample_nodes, starts, 12))
    step = _time(lambda: descend(ens, desired, x0, lo=-2.3, hi=4.6, kappa=r.kappa, trust_radius=r.trust_radius,
                                 iterations=5, learning_rate=r.learning_rate)) / 5
    propose_s = step * args.nodes / sample_nodes * r.iterations

    log_q = torch.zeros((args.nodes, 12), requires_grad=True)
    d = torch.zeros((args.nodes, 12))

    def opt_step():
        loss = ens.scaled_from_log_q(log_q, d)[:, -1].mean()
        loss.backward()

    reopt_s = _time(opt_step) * params.optimise.iterations

    rows = 4000
    x = np.concatenate([np.exp(np.random.default_rng(1).uniform(-2.3, 4.6, (rows, 12))), np.zeros((rows, 12))], 1)
    y = np.random.default_rng(2).uniform(0, 1, (rows, 13))
    epoch = _time(lambda: fine_tune(ens, x, y, epochs=1, learning_rate=1e-4, batch_size=t.batch_size, seed=0,
                                    round_index=0, threads=r.threads, members=[0]), repeat=2)
    per_round_new = args.nodes * r.per_node
    replay = args.train_rows if r.replay_rows <= 0 else min(r.replay_rows, args.train_rows)
    train_s = sum(epoch * (replay + k * per_round_new) / rows * r.epochs * r.ensemble for k in range(1, r.rounds + 1))
    train_s += epoch * replay / rows * r.epochs * (r.ensemble - 1)   # the initial bootstrap members
    rollouts = r.rounds * per_round_new
    sim_s = rollouts / args.rollouts_per_s
    total = r.rounds * (propose_s + reopt_s) + train_s + sim_s
    print(f"measured: descent step {step * 1e3:.1f} ms ({sample_nodes} nodes x {starts} starts x {r.ensemble} "
          f"members), "
          f"re-optimisation step {reopt_s / params.optimise.iterations * 1e3:.1f} ms ({args.nodes} nodes), "
          f"warm-start epoch {epoch:.2f} s ({rows} rows, one member)")
    print(f"projected at {args.nodes} nodes, {r.rounds} rounds x {r.per_node} per node = {rollouts} rollouts:")
    print(f"  proposals      {r.rounds * propose_s:7.0f} s")
    print(f"  re-optimise    {r.rounds * reopt_s:7.0f} s")
    print(f"  retraining     {train_s:7.0f} s  ({r.ensemble} members x {r.epochs} epochs per round + initial)")
    print(f"  rollouts       {sim_s:7.0f} s  (at {args.rollouts_per_s} rollouts/s)")
    print(f"  total          {total:7.0f} s = {total / 60:.1f} min (target: 20 min)")


if __name__ == "__main__":
    main()
