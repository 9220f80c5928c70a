"""Which outputs of two pipeline runs are bit for bit: dvc.lock's output hashes against another commit's.

    .venv/bin/python studies/compare_locks.py REV [--lock dvc.lock]

Prints, per stage and output of ``--lock`` (default: this checkout's), ``same`` or ``differs`` against the
dvc.lock of git revision REV (for example the commit before a refactor, to show it moved no byte), and the
counts. Reads only the two lock files.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import yaml


def outputs(lock_text: str) -> dict[tuple[str, str], str]:
    """{(stage, path): md5} of every output (outs, metrics, plots) of a dvc.lock."""
    stages = (yaml.safe_load(lock_text) or {}).get("stages", {})
    return {(name, out["path"]): out.get("md5", "") for name, stage in stages.items() for out in stage.get("outs", [])}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rev", help="the git revision whose dvc.lock is the reference")
    ap.add_argument("--lock", default="dvc.lock")
    args = ap.parse_args()
    done = subprocess.run(["git", "show", f"{args.rev}:dvc.lock"], capture_output=True, text=True)
    if done.returncode != 0:
        print(f"compare_locks: {args.rev}: no dvc.lock there ({done.stderr.strip()})", file=sys.stderr)
        return 2
    old, new = outputs(done.stdout), outputs(Path(args.lock).read_text())
    same = 0
    for key, md5 in new.items():
        verdict = "same" if old.get(key) == md5 else ("new" if key not in old else "differs")
        same += verdict == "same"
        print(f"{key[0]:18s} {key[1]:44s} {verdict}")
    print(f"\n{same} of {len(new)} outputs bit for bit against {args.rev}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
