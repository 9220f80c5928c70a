"""Which order are Table II's unnamed columns in? Compare both readings with Tables III/V.

    .venv/bin/python studies/table2_reading.py [--params params.yaml] [--duration 2] [--stance jtf|wbic]

For each reading of Table II's manual Q (eq. 6 state order, or the order in
which Tables III/V list the errors) it simulates the paper's two validation
commands for the paper's rollout length and prints our per-element error
norms beside the paper's, with the log-space correlation and the composite.
"""

from __future__ import annotations

import argparse

import numpy as np

from quad.config import STATE_NAMES, load_params
from quad.metrics import COMPOSITE_ELEMENTS, composite_norm, error_norms
from quad.sim.rollout import rollout
from quad.study.controller_report import with_stance

TABLE_II = [30, 30, 400, 70, 70, 50, 100, 100, 100, 7, 7, 1]
READINGS = {
    # Q_1..Q_12 -> state element names
    "eq. 6 order": ("roll", "pitch", "yaw", "px", "py", "pz", "wx", "wy", "wz", "vx", "vy", "vz"),
    "Tables III/V order": ("px", "py", "pz", "vx", "vy", "vz", "roll", "pitch", "yaw", "wx", "wy", "wz"),
}
PAPER_MANUAL = {  # Tables III and V, manual Q: height, v xyz, rpy, w xyz
    (0.7, 0.0): [0.23, 1.94, 1.99, 1.06, 0.22, 1.08, 0.13, 1.76, 4.28, 1.07],
    (0.0, 0.2): [0.06, 1.02, 2.27, 0.43, 0.72, 0.17, 0.16, 1.79, 1.80, 1.67],
}


def reading_q(names: tuple[str, ...]) -> np.ndarray:
    by_name = dict(zip(names, TABLE_II, strict=True))
    return np.array([by_name[s] for s in STATE_NAMES], dtype=float)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--stance", default=None, help="jtf or wbic (default: params)")
    args = ap.parse_args()
    params = load_params(args.params)
    if args.stance:
        params = with_stance(params, args.stance)
    idx = [STATE_NAMES.index(n) for n in COMPOSITE_ELEMENTS]
    header = " | ".join(COMPOSITE_ELEMENTS)
    print(f"| reading | command | fell | {header} | composite | log-corr with paper |")
    print("|---|---|---|" + "---:|" * (len(COMPOSITE_ELEMENTS) + 2))
    for command, paper in PAPER_MANUAL.items():
        cells = " | ".join(f"{v:.2f}" for v in paper)
        print(f"| paper (Raisim) | {command} | no | {cells} | {np.linalg.norm(paper):.2f} | 1 |")
        for label, names in READINGS.items():
            q = reading_q(names)
            r = rollout(params=params, q_diag=q, command_xy=command, duration_s=args.duration)
            norms = error_norms(r.mpc_state, r.mpc_reference)
            ours = norms[idx]
            corr = float(np.corrcoef(np.log(ours + 1e-6), np.log(paper))[0, 1])
            cells = " | ".join(f"{v:.2f}" for v in ours)
            print(f"| {label} | {command} | {'yes' if r.fell else 'no'} | {cells} | {composite_norm(norms):.2f} | "
                  f"{corr:.2f} |", flush=True)


if __name__ == "__main__":
    main()
