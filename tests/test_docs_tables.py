"""Generated tables in the docs equal the reports the stages wrote (docs/sync_tables.py)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("sync_tables", REPO / "docs" / "sync_tables.py")
sync_tables = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(sync_tables)


@pytest.mark.parametrize("doc", sync_tables.doc_files(), ids=lambda p: p.name)
def test_every_generated_table_equals_its_report(doc):
    text = doc.read_text()
    assert sync_tables.synced(text) == text, (f"{doc.name}: a generated table differs from its report; "
                                              "run .venv/bin/python docs/sync_tables.py")


def test_the_verdict_and_walking_tables_are_generated():
    assert "<!-- table: reports/validation.md#Verdict" in (REPO / "README.md").read_text()
    controller = (REPO / "docs" / "controller.md").read_text()
    assert "<!-- table: reports/controller.md#Q = reference, stance = wbic" in controller


def test_a_block_is_replaced_by_the_first_table_under_its_heading(tmp_path):
    (tmp_path / "r.md").write_text("# R\n\n## A\n\ntext\n\n| x |\n|---|\n| 1 |\n\n| y |\n\n## B\n\n| z |\n")
    doc = "intro\n<!-- table: r.md#A -->\n| stale |\n<!-- end table -->\nafter\n"
    assert sync_tables.synced(doc, tmp_path) == "intro\n<!-- table: r.md#A -->\n| x |\n|---|\n| 1 |\n" \
                                                "<!-- end table -->\nafter\n"
    with pytest.raises(ValueError, match="no heading 'C'"):
        sync_tables.synced("<!-- table: r.md#C -->\n<!-- end table -->\n", tmp_path)
    with pytest.raises(ValueError, match="has no"):
        sync_tables.synced("<!-- table: r.md#A -->\n| x |\n", tmp_path)
