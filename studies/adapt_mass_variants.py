"""What feeding the estimated mass to the MPC does, per variant: none, the mass (R scaled to match), the
mass and the inertia scaled by the same ratio (mpc.adapt_inertia).

    .venv/bin/python studies/adapt_mass_variants.py [--seeds 16] [--loads 0 5 10]

The fixed robust schedule (data/robust_q.parquet) and the manual Q, at the paper's two commands, each
payload on from the start at an offset drawn per seed (adaptive_validate's), paired seeds. Prints the
mean composite, the height, attitude and angular-velocity errors, and the falls, per (load, method).
"""

from __future__ import annotations

import argparse
import dataclasses

import polars as pl

from quad.compare.paired_runs import run_all, seed_of, table, with_noise
from quad.config import load_params, q_from_set
from quad.methods.adaptive_validate import Method, _loaded
from quad.parallel import executor_spec
from quad.store.q_table import QSchedule


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=16)
    ap.add_argument("--loads", type=float, nargs="+", default=[0.0, 5.0, 10.0])
    args = ap.parse_args()
    params = load_params("params.yaml")
    base = with_noise(params, params.adaptive.validate.initial_joint_noise_rad)
    variants = {"": None, "+mass": False, "+mass+inertia": True}
    q_sets = {"robust": {"schedule": QSchedule.load("data/robust_q.parquet")},
              "manual": {"q": tuple(q_from_set(params, "manual"))}}
    runs = []
    for kg in args.loads:
        for command in ((0.7, 0.0), (0.0, 0.2)):
            for j in range(args.seeds):
                loaded = _loaded(base, j, kg)
                for name, how in q_sets.items():
                    for suffix, inertia in variants.items():
                        p = loaded if inertia is None else dataclasses.replace(
                            loaded, mpc=dataclasses.replace(loaded.mpc, adapt_inertia=inertia))
                        m = Method(name + suffix, adapt_mass=inertia is not None, **how)
                        runs.append(m.run(p, seed_index=j, seed=seed_of(0, j), duration_s=3.0, command=command,
                                          labels=(("load_kg", kg), ("vx", command[0]), ("vy", command[1]))))
    t = table(run_all(runs, executor_spec(params.collect, 0), log=lambda line: None))
    cols = ["e_composite", "e_pz", "e_roll", "e_pitch", "e_wx", "e_wy"]
    with pl.Config(tbl_rows=100, tbl_cols=12, tbl_width_chars=200):
        print(t.group_by(["load_kg", "method"], maintain_order=True).agg(
            *(pl.col(c).mean().round(3) for c in cols), pl.col("fell").sum()))


if __name__ == "__main__":
    main()
