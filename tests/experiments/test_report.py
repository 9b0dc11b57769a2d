"""Writers: summary.json against the Paper-run contract, table.md layout, runs.csv, plots, GIF."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from synsimplex.experiments.campaign import run_many
from synsimplex.experiments.report import (
    CSV_HEAD,
    build_summary,
    plot_interventions,
    plot_runs,
    runs_csv,
    table_md,
    write_gif,
    write_report,
    write_summary_json,
)
from tests.experiments.fake_runner import fake_episode
from synsimplex.experiments.campaign import EpisodeTask

ARCHS = ("ml", "ps", "ss-m2s", "ss-s2m", "ss")


def check_contract(summary: dict) -> None:
    """DESIGN.md "Contracts" / Paper run: the shape other tools rely on."""
    assert {"exp1", "exp2", "s2m", "meta"} <= set(summary)
    assert isinstance(summary["meta"], dict)
    for study in ("exp1", "exp2", "s2m"):
        for arch, g in summary[study].items():
            assert arch in ARCHS
            assert type(g["CR"]) is float and g["CR"] >= 0
            assert g["TC"] is None or (type(g["TC"]) is float and g["TC"] > 0)
            assert type(g["RCR"]) is float and 0 <= g["RCR"] <= 1
            assert type(g["runs"]) is int and g["runs"] > 0


def paper_like_records(tmp_path: Path, runs: int = 3) -> list[dict]:
    tasks = [EpisodeTask(exp, f"{exp}_scenario", a, s) for exp in ("exp1", "exp2") for a in ARCHS for s in range(runs)]
    tasks += [EpisodeTask("s2m", "s2m_scenario", a, s) for a in ("ps", "ss-s2m", "ss") for s in range(4)]
    return run_many(tasks, out=tmp_path / "records.jsonl", jobs=1, episode_fn=fake_episode, warm=False,
                    trace_dir=tmp_path / "traces")


def test_summary_json_contract_and_round_trip(tmp_path):
    recs = paper_like_records(tmp_path)
    summary = build_summary(recs, {"runs": 3, "seed": 0})
    check_contract(summary)
    assert list(summary["exp1"]) == list(ARCHS)
    assert summary["exp1"]["ml"]["CR"] == 1.0 and summary["exp1"]["ml"]["TC"] is None
    path = write_summary_json(summary, tmp_path / "summary.json")
    loaded = json.loads(path.read_text())
    check_contract(loaded)
    assert loaded == json.loads(json.dumps(summary))
    assert not list(tmp_path.glob(".summary.json.*"))  # no temp file left behind


def test_summary_has_every_study_even_when_empty():
    summary = build_summary([], {"runs": 0})
    assert summary == {"exp1": {}, "exp2": {}, "s2m": {}, "meta": {"runs": 0}}


def test_table_md_layout():
    g = lambda cr, tc, rcr, n=10: {"CR": cr, "TC": tc, "RCR": rcr, "runs": n, "completed": round(rcr * n),
                                    "interventions": {"brake": 1.0}, "branches": {}}
    summary = {
        "exp1": {"ml": g(1.0, None, 0.0), "ps": g(0.0, None, 0.0), "ss-m2s": g(0.0, None, 0.0)},
        "exp2": {"ml": g(0.0, 10.53, 1.0), "ps": g(0.0, 15.3, 0.1), "ss-m2s": g(0.0, 15.14, 0.7)},
        "s2m": {"ss-s2m": g(0.0, 12.0, 29 / 39, 39)},
        "meta": {"runs": 10, "wall_s": 42.0},
    }
    text = table_md(summary)
    lines = text.splitlines()
    header = next(l for l in lines if l.startswith("| Agent | Exp 1"))
    assert [c.strip() for c in header.strip("|").split("|")] == [
        "Agent", "Exp 1 CR", "Exp 1 TC, s", "Exp 1 RCR", "Exp 2 CR", "Exp 2 TC, s", "Exp 2 RCR", "runs"]
    rows = [l for l in lines if l.startswith("| ML |") or l.startswith("| PS |") or l.startswith("| SS(M2S) |")]
    assert rows[0] == "| ML | 1.00 | N/A | 0.00 | 0.00 | 10.53 | 1.00 | 10/10 |"
    assert rows[1] == "| PS | 0.00 | N/A | 0.00 | 0.00 | 15.30 | 0.10 | 10/10 |"
    assert rows[2].startswith("| SS(M2S) | 0.00 | N/A | 0.00 | 0.00 | 15.14 | 0.70 |")
    # paper order: ML before PS before SS rows
    assert text.index("| ML |") < text.index("| PS |") < text.index("| SS(M2S) |")
    assert "## S2M planner study" in text and "| SS(S2M) | 0.00 | 12.00 | 0.74 | 29/39 |" in text
    assert "wall time: 42.0 s" in text


def test_runs_csv_one_row_per_episode(tmp_path):
    recs = paper_like_records(tmp_path, runs=2)
    text = runs_csv(recs)
    rows = list(csv.DictReader(text.splitlines()))
    assert len(rows) == len(recs)
    header = text.splitlines()[0].split(",")
    assert tuple(header[: len(CSV_HEAD)]) == CSV_HEAD
    assert "param_ego_speed_mps" in header and "command" in header and "key" in header
    first = rows[0]
    assert first["experiment"] == "exp1" and first["architecture"] == "ml" and first["collided"] == "True"
    assert first["interventions_none"] == "90" and first["branches_fallback"] == "0"


def test_plots_and_report_folder(tmp_path):
    recs = paper_like_records(tmp_path)
    paths = write_report(tmp_path, recs, {"runs": 3, "v_max_safe_mps": 14.0})
    for name in ("summary.json", "table.md", "runs.csv", "exp2_runs.png", "exp2_interventions.png"):
        p = tmp_path / name
        assert p.exists() and p.stat().st_size > 0, name
    assert (tmp_path / "exp2_runs.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(paths) == {"summary", "table", "runs", "plot_runs", "plot_interventions"}


def test_plot_runs_needs_time_series(tmp_path):
    with pytest.raises(ValueError, match="'ps' has no time series"):
        plot_runs({"ps": {"speed_mps": [1, 2]}}, tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()
    plot_interventions({"ps": {"interventions": {"brake": 2.0}}}, tmp_path / "i.png")


def test_gif(tmp_path):
    frames = [np.full((20, 30, 3), i * 20, dtype=np.uint8) for i in range(5)]
    path = write_gif(frames, tmp_path / "a.gif", fps=5)
    import imageio.v2 as imageio

    back = imageio.mimread(path)
    assert len(back) == 5 and back[0].shape[:2] == (20, 30)
    with pytest.raises(ValueError, match="no frames"):
        write_gif([], tmp_path / "b.gif")
    with pytest.raises(ValueError, match="frame 1 has shape"):
        write_gif([frames[0], np.zeros((5, 5, 3), np.uint8)], tmp_path / "b.gif")
    assert not (tmp_path / "b.gif").exists()
