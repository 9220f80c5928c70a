"""Two (or more) runs of the study side by side: the verdict's figures from their validation metrics.

    .venv/bin/python studies/study_table.py LABEL=VALIDATION_JSON [LABEL=VALIDATION_JSON ...]

Each VALIDATION_JSON is a validate stage's reports/validation.json (the committed one, or an
experiment's: `git show REF:reports/validation.json > jtf.json` after `dvc exp run -n jtf ...`).
Prints, per method and run: the reduction against manual at the paper's two commands and over the
grid with their 95 % CIs, nodes significantly better / worse than manual, falls and rollouts used.
Reads only the files.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _ci(entry: dict, key: str) -> str:
    return f"{entry[f'{key}_pct']:+.1f} [{entry[f'{key}_lo']:+.1f}, {entry[f'{key}_hi']:+.1f}]"


def rows(label: str, m: dict) -> list[str]:
    """One Markdown row per method of one run's metrics."""
    out = []
    for method, e in m["methods"].items():
        if method == "manual":
            continue
        cells = [label, method]
        for node in ("vx+0.70_vy+0.00", "vx+0.00_vy+0.20"):
            at = e["paper_nodes"].get(node, {})
            cells.append(_ci(at, "reduction_vs_manual") if "reduction_vs_manual_pct" in at else "-")
        g = e["grid"].get("vs_manual", {})
        if g.get("nodes"):
            cells += [f"{g['mean_pct']:+.1f} [{g['lo_pct']:+.1f}, {g['hi_pct']:+.1f}]",
                      f"{g['nodes_above']} / {g['nodes_below']} of {g['nodes']}"]
        else:
            cells += ["-", "-"]
        cells += [str(m["falls"].get(method, "-")), f"{e['rollouts']:,}" if e.get("rollouts") is not None else "-"]
        out.append("| " + " | ".join(cells) + " |")
    return out


def main(argv: list[str]) -> None:
    if not argv or any("=" not in a for a in argv):
        sys.exit("usage: studies/study_table.py LABEL=VALIDATION_JSON [LABEL=VALIDATION_JSON ...]")
    print("| run | method | vs manual (0.7, 0) % | vs manual (0, 0.2) % | grid mean vs manual % | better / worse "
          "than manual | falls | rollouts |\n|---|---|---|---|---|---|---:|---:|")
    for arg in argv:
        label, path = arg.split("=", 1)
        for line in rows(label, json.loads(Path(path).read_text())):
            print(line)


if __name__ == "__main__":
    main(sys.argv[1:])
