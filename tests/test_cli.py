"""Headless smoke tests of every ``cuprl`` command, called in-process through ``cuprl.cli.main``."""

from __future__ import annotations

import json

import pytest
from PIL import Image

from cuprl.bench import sim as bench_sim
from cuprl.cli import main
from cuprl.commands.render import parse_pose
from cuprl.errors import ConfigError

VIEWS = ("air.png", "water.png", "surface_above.png", "surface_below.png")
MAPS = ("topdown.png", "topdown_water.png")
BENCH_KEYS = {
    "env_steps_per_s",
    "num_envs",
    "steps",
    "device",
    "world",
    "compile",
    "compile_s",
    "dynamics",
    "torch_version",
    "machine",
    "timestamp",
}
MACHINE_KEYS = {"processor", "cpu_model", "cpu_count", "torch_num_threads", "gpu"}


def _png_size(path) -> tuple[int, int]:
    with Image.open(path) as img:
        assert img.format == "PNG"
        return img.size


@pytest.mark.parametrize(
    "command",
    [[], ["render"], ["bench"], ["bench", "sim"], ["bench", "eval"], ["demo"], ["worlds"], ["train"]]
    + [["evaluate"], ["report"], ["reproduce"], ["export"], ["ros-node"], ["ros-sim"]],
)
def test_help_of_every_command(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([*command, "--help"])
    assert exc.value.code == 0
    assert "usage: cuprl" in capsys.readouterr().out


def test_render_world_writes_views_and_maps(tmp_path, capsys):
    assert main(["render", "--world", "pool4", "--out", str(tmp_path), "--image-size", "16"]) == 0
    printed = capsys.readouterr().out
    for name in VIEWS:
        # RGB beside depth, each upscaled 3x, 4 px apart, under a 24 px caption.
        assert _png_size(tmp_path / name) == (2 * 48 + 4, 48 + 24)
        assert name in printed
    for name in MAPS:
        _png_size(tmp_path / name)
        assert name in printed


def test_render_pose_writes_one_view(tmp_path):
    out = tmp_path / "view.png"
    args = ["render", "--world", "empty", "--pose=-1,2,0.15,0.5,-0.6", "--out", str(out)]
    assert main([*args, "--image-size", "16", "--scale", "2"]) == 0
    assert _png_size(out) == (2 * 32 + 4, 32 + 24)


@pytest.mark.parametrize(
    "pose, words",
    [
        ("1,2", ["2 value(s)", "X,Y,Z,YAW"]),
        ("1,2,3,4,5,6", ["6 value(s)"]),
        ("1,2,up,0", ["Z='up'", "not a number"]),
        ("1,2,nan,0", ["Z='nan'", "finite"]),
        ("1,2,1,0,2.0", ["PITCH"]),
        ("9,0,1,0", ["outside the arena", "4.9"]),
        ("0,0,-2,0", ["outside the arena"]),
        ("2,2,1,0", ["inside an obstacle"]),
    ],
)
def test_bad_pose_exits_2_naming_the_problem(pose, words, tmp_path, capsys):
    code = main(["render", "--world", "pool4", f"--pose={pose}", "--out", str(tmp_path / "x.png")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err
    for word in words:
        assert word in err
    assert not (tmp_path / "x.png").exists()


def test_parse_pose_accepts_four_or_five_numbers():
    assert parse_pose("1, -2, 0.5, 3") == (1.0, -2.0, 0.5, 3.0)
    assert parse_pose("0,0,0,0,-0.6")[4] == -0.6
    with pytest.raises(ConfigError):
        parse_pose("")


def test_unknown_world_is_a_one_line_error(tmp_path, capsys):
    assert main(["render", "--world", "no-such-world", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "no-such-world" in err and err.count("\n") == 1


def test_bench_sim_writes_json_and_markdown(tmp_path, capsys):
    js, md = tmp_path / "b.json", tmp_path / "b.md"
    args = ["bench", "sim", "--steps", "2", "--image-size", "16", "--world", "empty", "--device", "cpu"]
    assert main([*args, "--num-envs", "2", "--json", str(js), "--markdown", str(md)]) == 0
    result = json.loads(js.read_text())
    assert BENCH_KEYS <= result.keys() and MACHINE_KEYS <= result["machine"].keys()
    assert result["num_envs"] == 2 and result["steps"] == 2 and result["compile"] is False
    assert result["env_steps_per_s"] > 0 and result["compile_s"] is None
    assert result["world"] == "empty" and result["dynamics"] == "hydrone" and result["device"] == "cpu"
    assert "env-steps/s" in capsys.readouterr().out
    text = md.read_text()
    assert "<!-- bench-sim:eager:begin -->" in text and "| cpu |" in text

    # Several N -> a list, one row each; re-running the same configuration replaces its row.
    assert (
        main(
            [
                *args,
                "--dynamics",
                "kinematic",
                "--num-envs",
                "2",
                "1",
                "--json",
                str(js),
                "--markdown",
                str(md),
            ]
        )
        == 0
    )
    results = json.loads(js.read_text())
    assert [r["num_envs"] for r in results] == [2, 1]
    rows = [line for line in md.read_text().splitlines() if line.startswith("| cpu |")]
    assert len(rows) == 3  # hydrone N=2, kinematic N=1 and N=2


def test_update_markdown_replaces_rows_and_drops_placeholders(tmp_path):
    md = tmp_path / "bench.md"
    begin, end = "<!-- bench-sim:compiled:begin -->", "<!-- bench-sim:compiled:end -->"
    table = "| device | x |\n|---|---|\n| TODO (lead) | ... |"
    md.write_text(f"# B\n\nintro\n\n{begin}\n{table}\n{end}\n\nafter\n")
    machine = {"cpu_model": "CPU", "cpu_count": 2, "torch_num_threads": 2, "gpu": None}
    result = {
        "compile": True,
        "device": "cpu",
        "machine": machine,
        "world": "pool4",
        "dynamics": "hydrone",
        "image_size": 100,
        "num_envs": 64,
        "steps": 10,
        "env_steps_per_s": 2400.0,
        "step_ms": 26.7,
        "warmup_s": 40.0,
        "torch_version": "2.13.0",
        "timestamp": "2026-01-01T00:00:00+00:00",
    }
    bench_sim.update_markdown(md, [result])
    bench_sim.update_markdown(md, [dict(result, env_steps_per_s=2500.0)])
    text = md.read_text()
    assert "TODO" not in text and "intro" in text and text.rstrip().endswith("after")
    assert "2,500" in text and "2,400" not in text
    assert text.count("| cpu |") == 1


def test_worlds_lists_the_shipped_worlds(capsys):
    assert main(["worlds"]) == 0
    out = capsys.readouterr().out
    for name in ("empty", "pool4", "pool4-test", "maze", "maze-test"):
        assert name in out


def _sheet_size(rows: int, cols: int, cell_w: int, cell_h: int) -> tuple[int, int]:
    from cuprl import viz

    pad = viz.SHEET_PAD_PX
    return (
        viz.SHEET_LABEL_W_PX + cols * cell_w + (cols + 1) * pad,
        viz.SHEET_TITLE_H_PX + viz.SHEET_HEADER_H_PX + rows * cell_h + (rows + 1) * pad,
    )


def test_render_sheet_worlds_writes_one_png(tmp_path, capsys):
    from cuprl.sim.world import list_worlds

    out = tmp_path / "sheet.png"
    assert main(["render", "--sheet", "worlds", "--out", str(out), "--image-size", "16", "--scale", "1"]) == 0
    # Every shipped world x 4 views, each cell RGB | depth 4 px apart.
    assert _png_size(out) == _sheet_size(len(list_worlds()), 4, 2 * 16 + 4, 16)
    assert str(out) in capsys.readouterr().out


def test_render_sheet_water_writes_one_png_at_the_default_path(tmp_path, monkeypatch, capsys):
    from cuprl.sim.water import WATER_PRESETS

    monkeypatch.chdir(tmp_path)
    assert main(["render", "--sheet", "water", "--world", "maze", "--image-size", "16"]) == 0
    # Default --out; every preset x 3 views, RGB only, upscaled 2x by default.
    out = tmp_path / "out" / "render" / "sheet_water.png"
    assert _png_size(out) == _sheet_size(len(WATER_PRESETS), 3, 32, 32)
    assert "sheet_water.png" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, words",
    [
        (["--sheet", "worlds", "--pose", "0,0,1,0"], ["--pose", "--sheet"]),
        (["--sheet", "water", "--goal", "0,0,-0.5"], ["--goal", "--sheet"]),
        (["--sheet", "worlds", "--world", "pool4"], ["--world", "--sheet worlds"]),
        (["--sheet", "water", "--water", "turbid"], ["--water", "every water preset"]),
        (["--sheet", "water", "--out", "sheet.jpg"], ["sheet.jpg", "PNG"]),
        (["--world", "pool4"], ["needs --out"]),
    ],
)
def test_bad_render_combination_exits_2_naming_the_flags(args, words, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["render", *args, "--image-size", "16"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err
    for word in words:
        assert word in err
    assert not any(tmp_path.rglob("*.png")) and not any(tmp_path.rglob("*.jpg"))


def test_render_help_documents_the_sheets_and_their_default_paths(capsys):
    with pytest.raises(SystemExit):
        main(["render", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    for words in ("--sheet {worlds,water}", "out/render/sheet_worlds.png", "out/render/sheet_water.png"):
        assert words in out


def test_bench_render_times_both_optics_and_stereo(tmp_path, capsys):
    js = tmp_path / "r.json"
    args = ["bench", "render", "--num-envs", "2", "--frames", "1", "--image-size", "16", "--device", "cpu"]
    assert main([*args, "--world", "empty", "--stereo", "--json", str(js)]) == 0
    result = json.loads(js.read_text())
    for name in ("optics_off", "optics_on", "stereo"):
        assert result[name]["frames_per_s"] > 0 and result[name]["render_ms"] > 0
    assert result["stereo"]["match_ms"] > 0
    assert result["optics_ratio"] == pytest.approx(
        result["optics_on"]["render_ms"] / result["optics_off"]["render_ms"]
    )
    assert MACHINE_KEYS <= result["machine"].keys() and result["num_envs"] == 2
    assert "on/off time" in capsys.readouterr().out


@pytest.mark.parametrize("algo", ["cuprl", "sac"])
def test_bench_agent_writes_update_sample_and_memory_figures(tmp_path, capsys, algo):
    js = tmp_path / "a.json"
    args = ["bench", "agent", "--algo", algo, "--batch", "4", "--image-size", "16", "--capacity", "500"]
    assert main([*args, "--repeats", "2", "--device", "cpu", "--json", str(js)]) == 0
    result = json.loads(js.read_text())
    assert result["update_s"] > 0 and result["sample_ms"] > 0 and result["device"] == "cpu"
    assert result["bytes_per_transition"] > 0
    if algo == "cuprl":  # RGB and depth frames stored once: 3·16·16 + 16·16 bytes and a little more
        assert 4 * 16 * 16 <= result["bytes_per_transition"] < 4 * 16 * 16 + 200
        assert result["update_to_encoder_pass"] > 0
    else:
        assert result["update_to_encoder_pass"] is None and result["bytes_per_transition"] < 200
    assert f"agent {algo}" in capsys.readouterr().out
