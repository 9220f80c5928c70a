"""Where the robust surrogate is weak: its test-split error by disturbance kind (docs/robust.md).

    .venv/bin/python studies/robust_surrogate_errors.py [--params params.yaml]
        [--dataset data/robust_dataset.parquet] [--model data/robust_model.npz]

On the walked rollouts of the robust dataset's test split, the predicted composite against the
simulated one per group of draws (no push, pushes below and from 15 N s, payloads, low friction):
R^2, the median relative error and the mean relative bias. Then, for the pushes from 15 N s over the
whole dataset, the walked rollouts' mean composite and the fall rate by the gait phase at which the
push starts (five bins of the gait cycle): the push's start time is a raw input of the surrogate,
so a strong dependence on phase would call for a phase feature.
"""

from __future__ import annotations

import argparse

import numpy as np
import polars as pl

from quad.config import load_params
from quad.surrogate.robust_model import RobustSurrogate, nominal_foot_friction, robust_inputs

BIG_PUSH_NS = 15.0
PHASE_BINS = 5


def groups(frame: pl.DataFrame) -> dict[str, np.ndarray]:
    """Masks (N,) of the draws' groups."""
    push, payload = frame["push_impulse_Ns"].to_numpy(), frame["payload_kg"].to_numpy()
    mu = frame["friction_coefficient"].to_numpy()
    return {"no push": push == 0, f"push below {BIG_PUSH_NS:g} N s": (push > 0) & (push < BIG_PUSH_NS),
            f"push from {BIG_PUSH_NS:g} N s": push >= BIG_PUSH_NS, "no payload": payload == 0,
            "payload from 5 kg": payload >= 5.0, "friction below 0.5": (mu > 0) & (mu < 0.5)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--dataset", default="data/robust_dataset.parquet")
    ap.add_argument("--model", default="data/robust_model.npz")
    args = ap.parse_args()
    params = load_params(args.params)
    model = RobustSurrogate.load(args.model)
    frame = pl.read_parquet(args.dataset)
    test = frame.filter((pl.col("split") == "test") & ~pl.col("fell"))
    predicted = model.predict(robust_inputs(test, nominal_foot_friction(params)))[:, 12]
    simulated = test["e_composite"].to_numpy()
    relative = (predicted - simulated) / simulated
    print(f"test split, walked: {test.height} rollouts; predicted composite against simulated")
    print("| draws | rollouts | R^2 | median abs. rel. error | mean rel. bias |\n|---|---:|---:|---:|---:|")
    for name, mask in groups(test).items():
        p, s = predicted[mask], simulated[mask]
        r2 = 1.0 - np.sum((p - s) ** 2) / np.sum((s - s.mean()) ** 2)
        print(f"| {name} | {mask.sum()} | {r2:.3f} | {np.median(np.abs(relative[mask])):.3f} | "
              f"{np.mean(relative[mask]):+.3f} |")
    cycle_s = params.gait.cycle_segments * params.ticks_per_mpc * params.sim.control_tick_s
    pushed = frame.filter(pl.col("push_impulse_Ns") >= BIG_PUSH_NS)
    phase_bin = np.floor((pushed["push_time_s"].to_numpy() % cycle_s) / cycle_s * PHASE_BINS).astype(int)
    fell, composite = pushed["fell"].to_numpy(), pushed["e_composite"].to_numpy()
    print(f"\npushes from {BIG_PUSH_NS:g} N s, all splits, by the gait phase at the push's start "
          f"(cycle {cycle_s:.3f} s)\n| phase | rollouts | fall rate | mean composite, walked |\n|---|---:|---:|---:|")
    for b in range(PHASE_BINS):
        mask = phase_bin == b
        print(f"| {b / PHASE_BINS:.1f}-{(b + 1) / PHASE_BINS:.1f} | {mask.sum()} | {fell[mask].mean():.3f} | "
              f"{composite[mask & ~fell].mean():.3f} |")


if __name__ == "__main__":
    main()
