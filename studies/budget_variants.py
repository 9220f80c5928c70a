"""What the collection's size buys: the study's runs at several collection sizes on one plot and one table.

    .venv/bin/python studies/budget_variants.py --run 45000=reports --run 5000=/tmp/small5k/reports \
        [--out reports/figures/budget_variants.png]

Each ``--run LABEL=DIR`` is the ``reports/`` folder of one run of the pipeline (this checkout's, or a
`dvc exp run` variant's, for example ``dvc exp run -n small5k -S collect.rollouts=5000 -S
baselines.budget=50``, its reports extracted with ``git archive small5k reports | tar -x -C DIR/..``).
From each run it reads ``baselines_curves.csv`` (the tuners' best composite seen against rollouts per
node, mean over nodes), ``refine_curves.csv`` (the refined method's, against its total rollouts per
node) and ``validation.json`` (the validated figures), draws every curve on one log-x plot (one line
style per run) and prints, per run and method, the validated reductions against manual at the paper's
two commands and over the grid, and the rollouts used. A best-seen curve is a minimum over noisy
rollouts (optimistic); the table's figures are the validation's fresh seeds.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import polars as pl

METHODS = ("optimised", "refined", "dataset_best", "random", "cmaes", "bo")
COLOURS = {"random": "tab:blue", "cmaes": "tab:orange", "bo": "tab:green", "refined": "tab:red"}
STYLES = ("-", "--", ":", "-.")


def _run(spec: str) -> tuple[str, Path]:
    label, sep, folder = spec.partition("=")
    if not sep or not label:
        raise SystemExit(f"budget_variants: --run {spec!r}: expected LABEL=REPORTS_DIR")
    path = Path(folder)
    for name in ("baselines_curves.csv", "refine_curves.csv", "validation.json"):
        if not (path / name).is_file():
            raise SystemExit(f"budget_variants: {path / name} not found")
    return label, path


def _cell(m: dict, node: str) -> str:
    p = m["paper_nodes"].get(node)
    if p is None:
        return "-"
    return f"{p['reduction_vs_manual_pct']:.1f} [{p['reduction_vs_manual_lo']:.1f}, {p['reduction_vs_manual_hi']:.1f}]"


def table(runs: list[tuple[str, Path]]) -> list[str]:
    """Markdown rows: run, method, vs manual at the paper's nodes and over the grid, rollouts."""
    lines = ["| collection | method | vs manual (0.7, 0) % | vs manual (0, 0.2) % | grid mean vs manual % "
             "| better / worse than manual | rollouts |", "|---|---|---|---|---|---|---:|"]
    for label, path in runs:
        methods = json.loads((path / "validation.json").read_text())["methods"]
        for name in METHODS:
            if name not in methods:
                continue
            m = methods[name]
            g = m.get("grid", {}).get("vs_manual")
            grid = "-" if g is None else f"{g['mean_pct']:.1f} [{g['lo_pct']:.1f}, {g['hi_pct']:.1f}]"
            counts = "-" if g is None else f"{g['nodes_above']} / {g['nodes_below']} of {g['nodes']}"
            lines.append(f"| {label} | `{name}` | {_cell(m, 'vx+0.70_vy+0.00')} | {_cell(m, 'vx+0.00_vy+0.20')} "
                         f"| {grid} | {counts} | {m.get('rollouts', 0):,} |")
    return lines


def plot(runs: list[tuple[str, Path]], out: Path) -> None:
    fig, ax = plt.subplots(figsize=(8, 4.8))
    for (label, path), style in zip(runs, STYLES, strict=False):
        curves = pl.concat([pl.read_csv(path / "baselines_curves.csv"), pl.read_csv(path / "refine_curves.csv")])
        for tuner in curves["tuner"].unique(maintain_order=True).to_list():
            part = curves.filter(pl.col("tuner") == tuner).sort("rollouts")
            ax.plot(part["rollouts"], part["best_so_far_mean"], style, color=COLOURS.get(tuner, "grey"),
                    label=f"{tuner}, collection {label} ({part['nodes'][0]} nodes)")
    ax.set_xscale("log")
    ax.set_xlabel("rollouts per node (tuners: at the node; refined: (collection + refinement) / 195)")
    ax.set_ylabel("best composite seen (mean over nodes)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", action="append", required=True, help="LABEL=REPORTS_DIR (repeatable)")
    ap.add_argument("--out", default="reports/figures/budget_variants.png")
    args = ap.parse_args()
    runs = [_run(spec) for spec in args.run]
    print("\n".join(table(runs)))
    plot(runs, Path(args.out))
    print(f"\nplot: {args.out}")


if __name__ == "__main__":
    main()
