"""Copy the tables that stages write (reports/*.md) into the docs, between markers, never by hand.

    .venv/bin/python docs/sync_tables.py          # rewrite every marked block from its report
    .venv/bin/python docs/sync_tables.py --check  # exit 1 naming each block that differs (tests run this)

A marked block in README.md or docs/*.md reads

    <!-- table: reports/validation.md#Verdict -->
    ...the first Markdown table under that report's heading "## Verdict"...
    <!-- end table -->

and :func:`sync` replaces what lies between the two markers with that table, exactly as the
stage wrote it. So a figure in a generated table of the docs is the report's, and
tests/test_docs_tables.py fails when the two differ (rerun this script after `dvc repro`).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
START = re.compile(r"^<!-- table: (?P<report>[^#\s]+)#(?P<heading>[^>]+?) -->$")
END = "<!-- end table -->"


def report_table(report: Path, heading: str) -> list[str]:
    """The lines of the first Markdown table under ``## heading`` (any level) of ``report``."""
    lines = report.read_text().splitlines()
    starts = [i for i, ln in enumerate(lines) if re.match(r"^#+ ", ln) and ln.lstrip("#").strip() == heading]
    if not starts:
        raise ValueError(f"{report}: no heading {heading!r}")
    table: list[str] = []
    for ln in lines[starts[0] + 1:]:
        if re.match(r"^#+ ", ln):
            break
        if ln.startswith("|"):
            table.append(ln)
        elif table:
            break
    if not table:
        raise ValueError(f"{report}: no table under {heading!r}")
    return table


def synced(text: str, repo: Path = REPO) -> str:
    """``text`` with every marked block replaced by its report's table."""
    out: list[str] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        match = START.match(lines[i])
        out.append(lines[i])
        i += 1
        if not match:
            continue
        end = next((j for j in range(i, len(lines)) if lines[j] == END), None)
        if end is None:
            raise ValueError(f"marker {match.group(0)!r} has no {END!r}")
        out += report_table(repo / match.group("report"), match.group("heading"))
        i = end
    return "\n".join(out) + ("\n" if text.endswith("\n") else "")


def doc_files(repo: Path = REPO) -> list[Path]:
    return [repo / "README.md", *sorted((repo / "docs").glob("*.md"))]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="change nothing; exit 1 if a block differs")
    args = ap.parse_args()
    stale = []
    for path in doc_files():
        text = path.read_text()
        new = synced(text)
        if new != text:
            stale.append(path)
            if not args.check:
                path.write_text(new)
    for path in stale:
        print(f"{path.relative_to(REPO)}: {'differs from' if args.check else 'updated from'} its reports",
              file=sys.stderr)
    return 1 if stale and args.check else 0


if __name__ == "__main__":
    sys.exit(main())
