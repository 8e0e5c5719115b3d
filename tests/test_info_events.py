"""`modal-db info` explains each kind of tracking event it lists, in the words the docs use."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from modal_db.build import build_database
from modal_db.cli import main as modal_db_main
from modal_db.tracking import EVENT_MEANING

ROOT = Path(__file__).resolve().parents[1]


def test_the_docs_table_is_the_programs():
    text = (ROOT / "docs" / "modal-database.md").read_text()
    rows = dict(re.findall(r"^\| (crossing|veering|weak|inconsistent) \| (.+) \|$", text,
                           flags=re.M))
    assert {k: v.replace("`", "") for k, v in rows.items()} == EVENT_MEANING


def test_info_explains_each_kind_it_lists(tmp_path, capsys):
    # The two-link arm's grid has weak matches (its fourth mode leaves the band near 0 deg)
    # and veerings of its guard modes.
    p = Path(shutil.copy(ROOT / "scenarios" / "two_link_arm.toml", tmp_path / "arm.toml"))
    build_database(p, tmp_path / "arm.db.h5", workers=1, progress=False)
    assert modal_db_main(["info", str(tmp_path / "arm.db.h5")]) in (0, None)
    out = capsys.readouterr().out
    kinds = set(re.findall(r"^(crossing|veering|weak|inconsistent): modes", out, flags=re.M))
    assert kinds  # not vacuous
    for kind in kinds:
        assert f"  ({kind}: {EVENT_MEANING[kind]})" in out
