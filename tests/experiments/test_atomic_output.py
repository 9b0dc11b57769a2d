"""experiments.campaign_store.atomic_output: the one temp-file-and-rename writer behind the campaign
files, the plots and the GIF — a finished write replaces the file, a failed one leaves it as it was."""

from __future__ import annotations

from pathlib import Path

import pytest

from synsimplex.experiments.campaign_store import atomic_output, atomic_write_text


def test_finished_write_replaces_the_file(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "summary.json"
    atomic_write_text(target, "old")
    with atomic_output(target, suffix=".json") as tmp:
        assert tmp.endswith(".json") and Path(tmp).parent == target.parent
        Path(tmp).write_text("new")
    assert target.read_text() == "new"
    assert [p.name for p in target.parent.iterdir()] == ["summary.json"]  # no temp file left


def test_failed_write_keeps_the_old_file_and_no_temp(tmp_path: Path) -> None:
    target = tmp_path / "plot.png"
    atomic_write_text(target, "old")
    with pytest.raises(RuntimeError):
        with atomic_output(target, suffix=".png") as tmp:
            Path(tmp).write_text("half")
            raise RuntimeError("savefig failed")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["plot.png"]
