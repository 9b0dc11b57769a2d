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
    """docs/design.md "Contracts" / Paper run: the shape other tools rely on."""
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


# --- figures a reader can trust (issue 13) ------------------------------------------------------
def _five_runs_two_hidden():
    """Five traces where PS = SS(S2M) and SS(M2S) = SS exactly (as in Exp 2 seed 0)."""
    t = [0.1 * k for k in range(60)]
    brake = {"t": t, "speed": [max(0.0, 20 - 0.5 * x) for x in range(60)], "distance_to_obstacle": [90 - x for x in range(60)]}
    swerve = {"t": t, "speed": [20 - 0.05 * x for x in range(60)], "distance_to_obstacle": [90 - 1.5 * x for x in range(60)]}
    ml = {"t": t, "speed": [20.0] * 60, "distance_to_obstacle": [90 - 2 * x for x in range(60)]}
    return {"ml": ml, "ps": brake, "ss-m2s": swerve, "ss-s2m": dict(brake), "ss": dict(swerve)}


def _style(line):
    return line.get_color(), line.get_marker(), tuple(line._unscaled_dash_pattern[1] or ())


def _overlaps_any_axes(fig, legend):
    fig.canvas.draw()
    box = legend.get_window_extent()
    return any(box.overlaps(ax.get_window_extent()) for ax in fig.axes)


def test_runs_figure_keeps_identical_runs_visible():
    import matplotlib.pyplot as plt

    from synsimplex.experiments.plots import runs_figure

    fig = runs_figure(_five_runs_two_hidden(), v_max_safe_mps=18.0)
    try:
        lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines() if not ln.get_label().startswith("_")}
        archs = [lb for lb in lines if lb != "v_max_safe"]
        assert archs == ["ML", "PS", "SS(M2S)", "SS(S2M) (= PS)", "SS(M2S+S2M) (= SS(M2S))"]
        styles = [_style(lines[a]) for a in archs]
        for k in range(3):  # colour, marker and dash pattern each differ between every two runs
            assert len({s[k] for s in styles}) == len(styles), k
        # a run drawn over an identical one puts its markers elsewhere and is drawn thinner
        for top, under in (("SS(S2M) (= PS)", "PS"), ("SS(M2S+S2M) (= SS(M2S))", "SS(M2S)")):
            assert lines[top].get_markevery() != lines[under].get_markevery()
            assert lines[top].get_linewidth() < lines[under].get_linewidth()
        legend = fig.legends[0]
        assert [t.get_text() for t in legend.get_texts()] == [*archs, "v_max_safe"]
        assert not _overlaps_any_axes(fig, legend)
    finally:
        plt.close(fig)


def test_legend_overlap_check_can_fail():
    """The oracle above: a legend placed inside the axes (the old layout) is caught."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.bar([0, 1], [1.0, 0.5], label="brake")
    try:
        assert _overlaps_any_axes(fig, ax.legend())
    finally:
        plt.close(fig)


def test_interventions_legend_is_off_the_bars():
    import matplotlib.pyplot as plt

    from synsimplex.experiments.plots import interventions_figure

    groups = {a: {"occurred": {"brake": 1.0, "speed_cap": 1.0, "throttle_release": 1.0},
                  "interventions": {"brake": 52.0, "speed_cap": 61.0}} for a in ("ps", "ss", "ss-m2s")}
    groups["ml"] = {"occurred": {}, "interventions": {}}
    fig = interventions_figure(groups)
    try:
        assert len(fig.legends) == 1 and not any(ax.get_legend() for ax in fig.axes)
        assert not _overlaps_any_axes(fig, fig.legends[0])
        assert [t.get_text() for t in fig.legends[0].get_texts()] == ["throttle release", "brake", "speed cap"]
        # the all-zero ML group is labelled, not left blank
        assert "none" in [t.get_text() for t in fig.axes[0].texts]
    finally:
        plt.close(fig)


def test_gif_frames_carry_title_time_and_legend(tmp_path):
    import imageio.v2 as imageio

    from synsimplex.experiments.plots import HEADER_PX

    frames = [np.full((60, 400, 3), 100, dtype=np.uint8) for _ in range(3)]
    legend = [("none", (50, 200, 0)), ("brake", (220, 30, 30))]
    captions = [f"t = {k * 0.5:.2f} s   safety layer: none" for k in range(3)]
    path = write_gif(frames, tmp_path / "l.gif", fps=5, title="exp2, SS(M2S)", captions=captions, legend=legend)
    back = [np.asarray(f)[..., :3].astype(int) for f in imageio.mimread(path)]
    assert back[0].shape[:2] == (60 + HEADER_PX, 400)
    header = [f[:HEADER_PX] for f in back]
    assert (header[0].sum(-1) < 200).sum() > 50  # dark text pixels in the white band
    assert np.array_equal(header[0][:20], header[2][:20])  # the same title on every frame
    assert not np.array_equal(header[0][20:], header[2][20:])  # the time changes
    for rgb in (c for _, c in legend):  # the swatches
        assert (np.abs(header[0] - np.array(rgb)).sum(-1) < 40).any(), rgb
    assert np.array_equal(back[1][HEADER_PX:], np.full((60, 400, 3), 100))  # the picture itself untouched
    with pytest.raises(ValueError, match="2 captions for 3 frames"):
        write_gif(frames, tmp_path / "m.gif", captions=captions[:2])


def test_animation_captions_follow_the_rendered_ticks():
    from synsimplex.commands.paper import _frame_captions

    trace = {"t": [0.05 * k for k in range(7)], "level": ["none"] * 3 + ["brake"] * 4}
    caps = _frame_captions(trace, 5, 2)  # ticks 0, 2, 4, 6 and the final one (6)
    assert caps[0] == "t =  0.00 s   safety layer: none"
    assert caps[2] == "t =  0.20 s   safety layer: brake"
    assert caps[-1] == "t =  0.30 s   safety layer: brake"
    assert _frame_captions(None, 5, 2) is None
