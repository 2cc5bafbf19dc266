"""The package's shape (issue 13): no import cycles, one module per command, a command line that
parses before it imports torch, and every user-facing failure a one-line ``error:``."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from cuprl.commands import COMMANDS, build_parser, command_module, main

SRC = Path(__file__).resolve().parents[1] / "src" / "cuprl"


# ---------------------------------------------------------------------- the import graph
def _module_name(path: Path) -> str:
    parts = ("cuprl", *path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def import_graph() -> dict[str, set[str]]:
    """Module -> the cuprl modules it imports, anywhere in its body (functions included, ``if
    TYPE_CHECKING`` blocks excluded). A package's lazy exports (:mod:`cuprl._lazy`) are not edges: they
    are imported on first access, after the package itself has been imported."""
    modules = {_module_name(p): p for p in SRC.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        skipped = {
            id(n)
            for node in ast.walk(tree)
            if isinstance(node, ast.If) and _is_type_checking(node)
            for n in ast.walk(node)
        }
        edges: set[str] = set()
        for node in ast.walk(tree):
            if id(node) in skipped:
                continue
            if isinstance(node, ast.Import):
                edges |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for alias in node.names:  # `from cuprl import viz` imports the module cuprl.viz
                    sub = f"{node.module}.{alias.name}"
                    edges.add(sub if sub in modules else node.module)
        graph[name] = {e for e in edges if e in modules and e != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle as a path ``[a, b, ..., a]``, or None."""
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_find_cycle_finds_a_planted_cycle() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_the_package_has_no_import_cycle() -> None:
    graph = import_graph()
    assert "cuprl.train" in graph["cuprl.commands.train"]  # imports inside functions count
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_library_modules_never_import_the_command_line() -> None:
    graph = import_graph()
    offenders = sorted(
        m
        for m, edges in graph.items()
        if not m.startswith(("cuprl.commands", "cuprl.cli"))
        and any(e.startswith("cuprl.commands") or e == "cuprl.cli" for e in edges)
    )
    assert offenders == []


# ---------------------------------------------------------------------- one module per command
def test_every_command_is_a_module_with_help_arguments_and_run() -> None:
    for name in COMMANDS:
        module = command_module(name)
        for attr in ("HELP", "DESCRIPTION", "add_arguments", "run"):
            assert hasattr(module, attr), f"{module.__name__} lacks {attr}"
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert tuple(sub.choices) == COMMANDS


def test_help_and_argument_errors_come_before_torch_is_imported() -> None:
    code = (
        "import sys\n"
        "from cuprl.commands import main\n"
        "try:\n    main(['train', '--algo', 'nope'])\nexcept SystemExit as e:\n    code = e.code\n"
        "print(code, 'torch' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["2", "False"]
    assert "invalid choice: 'nope'" in out.stderr


# ---------------------------------------------------------------------- one-line errors
def _bad_commands(tmp: Path) -> dict[str, list[str]]:
    """A command line per command that reaches the command's own checks and must fail there."""
    missing = str(tmp / "missing")
    (tmp / "a_file").write_text("x")
    return {
        "render": ["render", "--out", str(tmp / "r"), "--pose", "1,2"],
        "worlds": None,  # takes no arguments: argparse's error is the case below
        "train": [
            "train",
            "--algo",
            "sac",
            "--world",
            "no-such-world",
            "--steps",
            "16",
            "--out",
            str(tmp / "t"),
        ],
        "evaluate": ["evaluate", "--run", missing],
        "report": ["report", missing, "--out", str(tmp / "rep")],
        "reproduce": ["reproduce", "--out", missing],
        "export": ["export", "--run", missing, "--format", "onnx", "--out", str(tmp / "p.onnx")],
        "demo": ["demo", "--set", "agent.no_such_key=1", "--out", str(tmp / "d")],
        "bench": ["bench", "train", "--set", "schedule.nope=1", "--seconds", "1"],
        "ros-node": ["ros-node", "--model", missing],
        "ros-sim": ["ros-sim", "--world", "no-such-world"],
    }


@pytest.mark.parametrize("command", COMMANDS)
def test_a_bad_argument_is_one_error_line_without_traceback(command, tmp_path, capsys) -> None:
    argv = _bad_commands(tmp_path)[command]
    if argv is None:
        argv = [command, "--no-such-option"]
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse's usage error
        status = exc.code
    err = capsys.readouterr().err
    assert status == 2, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if "error:" in line]
    assert len(lines) == 1, err
    assert err.rstrip().splitlines()[-1] == lines[0]  # the error is the last thing said


@pytest.mark.parametrize("command", COMMANDS)
def test_a_usage_error_is_one_error_line(command, capsys) -> None:
    argv = [command, "--no-such-option"] if command != "bench" else ["bench", "sim", "--no-such-option"]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert len([line for line in err.splitlines() if "error:" in line]) == 1, err
