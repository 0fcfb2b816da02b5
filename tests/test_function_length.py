"""No function in package code is longer than MAX_LINES lines (a def's first line to its last,
docstring included): long functions are where behaviour hides. Functions still over the limit
are listed in ALLOWED, which may only shrink: the test fails when one of them is split (take
it off the list) and when any function not on it is too long."""

import ast
from pathlib import Path

ROOT = Path(__file__).parents[1]
PACKAGES = ("diffdrive_env", "deduction", "baselines", "benchmarks")
MAX_LINES = 80
# (file, function) pairs still over MAX_LINES, in files being reworked elsewhere; remove an
# entry when its function is split. An empty set makes this a plain limit for every function.
ALLOWED: set[tuple[str, str]] = set()  # every function fits now; keep it so


def long_functions(limit: int = MAX_LINES) -> dict[tuple[str, str], int]:
    """(file relative to the repository, function name) -> lines, for every function (nested
    ones and methods included) in the packages longer than ``limit`` lines."""
    found = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            tree = ast.parse(path.read_text(), filename=str(path))
            for node in ast.walk(tree):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    lines = node.end_lineno - node.lineno + 1
                    if lines > limit:
                        found[(path.relative_to(ROOT).as_posix(), node.name)] = lines
    return found


def test_no_function_is_longer_than_the_limit_except_the_listed_ones():
    found = long_functions()
    new = {k: v for k, v in found.items() if k not in ALLOWED}
    assert not new, f"functions over {MAX_LINES} lines: {new} (split them)"


def test_the_allowed_list_only_shrinks():
    fixed = sorted(ALLOWED - set(long_functions()))
    assert not fixed, f"{fixed} are no longer over {MAX_LINES} lines: take them off ALLOWED"


def test_the_walk_sees_every_kind_of_function(tmp_path):
    """The measure itself: a method, a nested function and an async one are all counted."""
    source = "class A:\n    def m(self):\n" + "        x = 1\n" * 81
    source += "def outer():\n    def inner():\n" + "        y = 2\n" * 81
    source += "async def coro():\n" + "    z = 3\n" * 80
    tree = ast.parse(source)
    sizes = {
        n.name: n.end_lineno - n.lineno + 1
        for n in ast.walk(tree)
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
    }
    assert sizes == {"m": 82, "outer": 83, "inner": 82, "coro": 81}
