"""``cuprl report`` on small synthetic run directories: figures are valid PNGs, tables equal the inputs."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from cuprl.cli import main
from cuprl.report import RunDirError, build_report, linked_figures, load_run, load_runs, pool_evals
from cuprl.report.figures import moving_average, seed_band
from cuprl.report.runs import base_algo

pytestmark = pytest.mark.usefixtures("one_torch_thread")

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SCENARIOS = {
    "air-water": ((3.6, -3.2, 2.5), (-2.65, 2.65, -0.4)),
    "water-air": ((3.6, -3.2, -0.5), (-2.65, 2.65, 2.5)),
}
EPISODES = 6
METRICS = ("train/episode_return", "eval/return", "eval/success")


def write_run(root: Path, name: str, algo: str, seed: int, world: str = "pool4", evals=()) -> Path:
    """A run directory as ``cuprl train`` writes it, plus one ``cuprl evaluate`` dir per (world, scenario).

    Per evaluation the episodes are random (seeded), and ``summary.json`` is computed from them as the
    evaluator's contract says.
    """
    rng = np.random.default_rng([seed, len(algo), len(name)])
    run = root / name
    run.mkdir(parents=True)
    config = {"algo": algo, "world": world, "steps": 2000, "seed": seed, "image_size": 32, "agent": {}}
    (run / "config.json").write_text(json.dumps(config))
    with (run / "metrics.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["step", "time_s", "steps_per_s", *METRICS])
        for k, step in enumerate(range(250, 2001, 250)):
            ep_return = f"{rng.normal(k * 0.1, 0.2):.4f}" if k % 2 == 0 else ""  # gaps, as in real logs
            ev = (f"{rng.normal(k * 0.2, 0.1):.4f}", f"{rng.uniform():.2f}") if k % 4 == 3 else ("", "")
            writer.writerow([step, step / 100, 100.0, ep_return, *ev])
    for test_world, scenario in evals:
        write_eval(
            run / "eval" / f"{test_world}_{scenario}", run, algo, world, test_world, scenario, seed, rng
        )
    return run


def write_eval(path: Path, run: Path, algo, train_world, world, scenario, seed, rng) -> dict:
    start, goal = (np.array(v) for v in SCENARIOS[scenario])
    outcomes = rng.choice(["success", "collision", "timeout"], EPISODES)
    steps = rng.integers(5, 20, EPISODES)
    final = np.where(
        outcomes == "success", rng.uniform(0.05, 0.39, EPISODES), rng.uniform(0.5, 8.0, EPISODES)
    )
    positions = np.full((EPISODES, 21, 3), np.nan, np.float32)
    for e in range(EPISODES):
        t = np.linspace(0, 1, steps[e] + 1)[:, None]
        end = goal + (final[e] / np.sqrt(3)) * np.ones(3)
        positions[e, : steps[e] + 1] = start + t * (end - start) + rng.normal(0, 0.05, (steps[e] + 1, 3))
    path.mkdir(parents=True)
    np.savez(
        path / "trajectories.npz",
        positions=positions,
        lengths=(steps + 1).astype(np.int64),
        starts=np.repeat(start[None], EPISODES, 0),
        goal=goal,
    )
    with (path / "episodes.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            ["episode", "outcome", "steps", "final_distance_m", "path_length_m", "crossings", "return"]
        )
        for e in range(EPISODES):
            writer.writerow([e, outcomes[e], steps[e], final[e], 9.0, 1, 0.5])
    pct = lambda o: 100.0 * float(np.mean(outcomes == o))
    won = steps[outcomes == "success"]
    summary = {
        "run": str(run),
        "algo": algo,
        "train_world": train_world,
        "world": world,
        "scenario": scenario,
        "episodes": EPISODES,
        "seed": seed,
        "success_pct": pct("success"),
        "collision_pct": pct("collision"),
        "timeout_pct": pct("timeout"),
        "success_ci95_pct": [max(0.0, pct("success") - 20), min(100.0, pct("success") + 20)],
        "final_distance_m": {
            "median": float(np.median(final)),
            "min": float(final.min()),
            "max": float(final.max()),
        },
        "steps_to_goal": None
        if not len(won)
        else {
            "median": float(np.median(won)),
            "mean": float(won.mean()),
            "min": int(won.min()),
            "max": int(won.max()),
        },
        "start": start.tolist(),
        "goal": goal.tolist(),
        "max_steps": 20,
        "time_s": 0.1,
        "device": "cpu",
    }
    (path / "summary.json").write_text(json.dumps(summary))
    return summary


POOL4_EVALS = [("pool4-test", "air-water"), ("pool4-test", "water-air")]


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> list[Path]:
    """2 algorithms x 2 seeds on pool4, evaluated on pool4-test in both scenarios, and one unevaluated run."""
    root = tmp_path_factory.mktemp("runs")
    made = [
        write_run(root, f"{algo}_s{seed}", algo, seed, evals=POOL4_EVALS)
        for algo in ("cuprl", "depth-cuprl")
        for seed in (0, 1)
    ]
    return made + [write_run(root, "curl_s0", "curl", 0)]


@pytest.fixture(scope="module")
def report(runs, tmp_path_factory) -> Path:
    return build_report(runs, tmp_path_factory.mktemp("report"))


def test_every_linked_figure_exists_and_is_a_valid_png(report):
    figures = linked_figures(report)
    names = sorted(p.name for p in figures)
    assert names == [
        "fig5a_training_pool4.png",
        "fig6_trajectories_pool4-test.png",
        "fig7_final_distance_pool4-test_air-water.png",
        "fig8_final_distance_pool4-test_water-air.png",
    ]
    for path in figures:
        assert path.is_file(), path
        assert path.read_bytes()[:8] == PNG_SIGNATURE
        with Image.open(path) as img:
            img.verify()
        with Image.open(path) as img:
            assert img.format == "PNG" and min(img.size) > 200


def test_table_1_cells_are_the_mean_and_std_over_seeds(runs, report):
    text = report.read_text()
    table = text[text.index("**Table 1.**") :]
    for algo, name, paper in (
        ("cuprl", "CUPRL", ("100", "24.5")),
        ("depth-cuprl", "Depth-CUPRL", ("97.7", "30.1")),
    ):
        cells = []
        for (world, scenario), paper_pct in zip(POOL4_EVALS, paper):
            pcts = [
                json.loads((run / "eval" / f"{world}_{scenario}" / "summary.json").read_text())["success_pct"]
                for run in runs
                if run.name.startswith(f"{algo}_s")
            ]
            cells.append(f"{np.mean(pcts):.1f} ± {np.std(pcts, ddof=1):.1f} ({paper_pct})")
        image = "RGB" if algo == "cuprl" else "Depth"
        assert f"| {name} | {image} | {cells[0]} | {cells[1]} |" in table
    # Paper rows without a run are listed as such; no maze runs, so no Table 2.
    assert "| CURL (Depth) | Depth | not run (0) | not run (0) |" in table
    assert "**Table 2.**" not in text


def test_pooled_distance_and_steps_equal_the_seed_oracle(runs):
    loaded = [load_run(r) for r in runs]
    cell = next(p for p in pool_evals(loaded) if (p.algo, p.scenario) == ("cuprl", "air-water"))
    summaries = [json.loads((r / "eval/pool4-test_air-water/summary.json").read_text()) for r in runs[:2]]
    assert cell.seeds == (0, 1) and cell.episodes == 2 * EPISODES
    assert cell.distance_median_m == pytest.approx(
        np.mean([s["final_distance_m"]["median"] for s in summaries])
    )
    assert cell.distance_min_m == min(s["final_distance_m"]["min"] for s in summaries)
    assert cell.distance_max_m == max(s["final_distance_m"]["max"] for s in summaries)
    won = [s["steps_to_goal"]["median"] for s in summaries if s["steps_to_goal"]]
    assert cell.steps_to_goal == (pytest.approx(np.mean(won)) if won else None)
    assert cell.collision_pct[0] == pytest.approx(np.mean([s["collision_pct"] for s in summaries]))


def test_run_without_evaluations_still_contributes_training_curves(runs, report):
    text = report.read_text()
    assert re.search(
        r"\| `[^`]*curl_s0` \| CURL \(Classic\) \| pool4 \| 0 \| 2,000 \| 2,000 \| no \| none \|", text
    )
    steps, values = load_run(runs[-1]).curve("train/episode_return")
    assert steps.tolist() == [250, 750, 1250, 1750] and np.isfinite(values).all()


def test_moving_average_and_seed_band_match_naive_references():
    rng = np.random.default_rng(0)
    x = rng.normal(size=23)
    naive = [x[max(0, i - 4) : i + 1].mean() for i in range(len(x))]
    np.testing.assert_allclose(moving_average(x, 5), naive)
    a = (np.array([0.0, 10, 20, 30]), np.array([0.0, 1, 2, 3]))
    b = (np.array([5.0, 15, 25]), np.array([1.0, 1, 1]))
    grid, mean, lo, hi = seed_band([a, b, (np.zeros(0), np.zeros(0))])
    np.testing.assert_array_equal(grid, [5, 10, 15, 20, 25])
    np.testing.assert_allclose(mean, (np.array([0.5, 1, 1.5, 2, 2.5]) + 1) / 2)
    np.testing.assert_allclose(lo, np.minimum([0.5, 1, 1.5, 2, 2.5], 1))
    np.testing.assert_allclose(hi, np.maximum([0.5, 1, 1.5, 2, 2.5], 1))


def test_other_worlds_get_a_generic_table_with_the_single_seed_interval(tmp_path):
    run = write_run(tmp_path, "demo", "cuprl", 3, world="empty", evals=[("empty", "air-water")])
    report = build_report([run], tmp_path / "out")
    text = report.read_text()
    summary = json.loads((run / "eval/empty_air-water/summary.json").read_text())
    lo, hi = summary["success_ci95_pct"]
    assert "Table 1" not in text and "## Trained on empty, tested on empty" in text
    assert f"| CUPRL | RGB | 1 | {EPISODES} | {summary['success_pct']:.1f} [{lo:.1f}, {hi:.1f}] |" in text
    names = sorted(p.name for p in linked_figures(report))
    assert names == [
        "final_distance_empty_empty_air-water.png",
        "training_empty.png",
        "trajectories_empty_empty.png",
    ]
    assert all(p.read_bytes()[:8] == PNG_SIGNATURE for p in linked_figures(report))


def test_a_run_passed_twice_counts_once(runs):
    assert [r.path for r in load_runs([runs[0], runs[1], runs[0]])] == [runs[0], runs[1]]


def test_missing_run_dir_and_missing_config_raise_run_dir_error(tmp_path):
    with pytest.raises(RunDirError, match="does not exist"):
        build_report([tmp_path / "nope"], tmp_path / "out")
    (tmp_path / "empty_dir").mkdir()
    with pytest.raises(RunDirError, match=r"config\.json does not exist.*cuprl train"):
        load_run(tmp_path / "empty_dir")


def test_corrupt_summary_names_the_file_and_the_fix(tmp_path):
    run = write_run(tmp_path, "r", "cuprl", 0, evals=POOL4_EVALS[:1])
    summary = run / "eval/pool4-test_air-water/summary.json"
    summary.write_text('{"algo": "cuprl", "world": ')
    with pytest.raises(
        RunDirError, match=re.escape(str(summary)) + r" is not valid JSON.*cuprl evaluate --run"
    ):
        load_run(run)
    summary.write_text(json.dumps({"algo": "cuprl", "world": "pool4-test", "scenario": "air-water"}))
    with pytest.raises(RunDirError, match="missing episodes, success_pct"):
        load_run(run)


def test_cli_report_prints_where_the_report_is(tmp_path, capsys):
    run = write_run(tmp_path, "r", "sac", 0)
    assert main(["report", str(run), "--out", str(tmp_path / "rep")]) == 0
    out = capsys.readouterr().out
    assert f"report: {tmp_path / 'rep' / 'report.md'} (1 figures" in out
    assert (tmp_path / "rep/figures/fig5a_training_pool4.png").read_bytes()[:8] == PNG_SIGNATURE
    assert main(["report", str(tmp_path / "missing"), "--out", str(tmp_path / "rep")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_distilled_runs_are_kept_apart_from_the_plain_algorithm(tmp_path):
    plain = write_run(tmp_path, "plain", "cuprl", 0, world="empty", evals=[("empty", "air-water")])
    distilled = write_run(tmp_path, "dist", "cuprl", 0, world="empty", evals=[("empty", "air-water")])
    config = json.loads((distilled / "config.json").read_text())
    (distilled / "config.json").write_text(json.dumps({**config, "teacher": "/runs/sac"}))
    assert [r.algo for r in load_runs([plain, distilled])] == ["cuprl", "cuprl (distilled)"]
    assert len(pool_evals(load_runs([plain, distilled]))) == 2
    text = build_report([plain, distilled], tmp_path / "out").read_text()
    assert "| CUPRL | RGB | 1 |" in text and "| CUPRL (distilled) | RGB | 1 |" in text


def test_runs_on_random_layouts_are_kept_apart_and_read_from_the_config_tree(tmp_path):
    plain = write_run(tmp_path, "plain", "cuprl", 0, world="empty", evals=[("empty", "air-water")])
    both = write_run(tmp_path, "both", "cuprl", 0, world="empty", evals=[("empty", "air-water")])
    tree = {
        "format": 2,
        "algo": "cuprl",
        "seed": 0,
        "env": {"world": "empty", "camera": {"width_px": 32}, "layouts": {"enabled": True}},
        "schedule": {"steps": 2000},
        "agent": {},
        "teacher": {"run": "/runs/sac"},
    }
    (both / "config.json").write_text(json.dumps(tree))
    runs = load_runs([plain, both])
    assert [r.algo for r in runs] == ["cuprl", "cuprl (distilled) (layouts)"]
    text = build_report([plain, both], tmp_path / "out").read_text()
    assert "| CUPRL (distilled) (layouts) | RGB | 1 |" in text


def _write_group(root: Path, group: str, seeds, **agent) -> list[Path]:
    """Runs of ``sac`` on maze in ``root/group/seed<i>``, their agent settings ``agent``."""
    runs = []
    for seed in seeds:
        run = write_run(root / group, f"seed{seed}", "sac", seed, world="maze", evals=[("maze", "water-air")])
        config = json.loads((run / "config.json").read_text())
        (run / "config.json").write_text(json.dumps({**config, "agent": agent}))
        runs.append(run)
    return runs


def test_runs_of_one_label_with_other_settings_are_kept_apart_by_their_folder(tmp_path):
    level = _write_group(tmp_path, "teacher_maze_level", [0, 1], range_beams=20)
    rows = _write_group(tmp_path, "teacher_maze_rows", [0, 1], range_beams=60)
    runs = load_runs(level + rows)
    assert [r.algo for r in runs] == ["sac [teacher_maze_level]"] * 2 + ["sac [teacher_maze_rows]"] * 2
    assert {r.group for r in runs} == {"teacher_maze_level", "teacher_maze_rows"}
    assert all(base_algo(r.algo) == "sac" for r in runs)
    cells = pool_evals(runs)
    assert sorted((p.algo, p.seeds) for p in cells) == [
        ("sac [teacher_maze_level]", (0, 1)),
        ("sac [teacher_maze_rows]", (0, 1)),
    ]
    text = build_report(level + rows, tmp_path / "out").read_text()
    assert "SAC (state) [teacher_maze_level]" in text and "SAC (state) [teacher_maze_rows]" in text


def test_seeds_of_one_experiment_in_two_folders_still_pool(tmp_path):
    runs = load_runs(
        _write_group(tmp_path, "a", [0], range_beams=20) + _write_group(tmp_path, "b", [1], range_beams=20)
    )
    assert [r.algo for r in runs] == ["sac", "sac"] and [r.group for r in runs] == ["", ""]
    assert [p.seeds for p in pool_evals(runs)] == [(0, 1)]
