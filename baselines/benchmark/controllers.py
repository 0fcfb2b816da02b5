"""Controller specs: from a name on the command line to an object with ``predict``.

A spec is one of

- a builtin name: ``scripted``, ``ppo``, ``random``;
- ``package.module:Factory`` (``Factory`` may be a dotted path, ``module:Class.method``),
  imported with the current directory on ``sys.path`` as ``python -m`` would;
- ``path/to/file.py:Factory``, a Python file loaded by path;

each optionally followed by keyword arguments for the factory as Python literals:
``baselines.ppo:NumpyPolicy.load(path='runs/ppo/policy.npz')``.
"""

from __future__ import annotations

import ast
import hashlib
import importlib
import importlib.util
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

BUILTINS = {
    "scripted": "baselines.scripted:ScriptedAvoider",
    # v0/v1's float32 pass and the policy they published (release 0.3's); v2 names today's
    # shipped policy and the exact pass itself (protocol.BUILTIN_PAIRS_V2)
    "ppo": "baselines.ppo:NumpyPolicy.load(exact=False, release='0.3')",
    "random": "baselines.scripted:RandomController",
}
SPEC_FORMS = (
    f"a builtin ({', '.join(BUILTINS)}), 'package.module:Factory', 'path/to/file.py:Factory', "
    "optionally with keyword arguments as literals: 'module:Factory(key=1, name=\"x\")'"
)


class ControllerSpecError(ValueError):
    """A ``--controller`` spec that cannot be turned into a controller."""


@dataclass(frozen=True)
class Spec:
    """A parsed spec: where the factory lives and the keyword arguments to call it with."""

    text: str  # as the user typed it
    module: str  # a module name, or a path ending in .py
    attr_path: str  # dotted attribute path inside the module
    kwargs: tuple[tuple[str, Any], ...]


def parse_spec(text: str) -> Spec:
    """Split a spec into module, attribute path and literal keyword arguments."""
    if not isinstance(text, str) or not text.strip():
        raise ControllerSpecError(f"controller {text!r}: expected {SPEC_FORMS}")
    target = BUILTINS.get(text, text).strip()
    kwargs: tuple[tuple[str, Any], ...] = ()
    if target.endswith(")") and "(" in target:
        target, args = target.split("(", 1)
        kwargs = _literal_kwargs(text, args[:-1])
    # rsplit: a Windows drive letter or a path may contain ':' before the factory's.
    if ":" not in target:
        raise ControllerSpecError(f"controller {text!r}: expected {SPEC_FORMS}")
    module, attr_path = target.rsplit(":", 1)
    if not module or not attr_path or not all(p.isidentifier() for p in attr_path.split(".")):
        raise ControllerSpecError(f"controller {text!r}: expected {SPEC_FORMS}")
    return Spec(text, module, attr_path, kwargs)


def _literal_kwargs(text: str, args: str) -> tuple[tuple[str, Any], ...]:
    try:
        call = ast.parse(f"f({args})", mode="eval").body
        assert isinstance(call, ast.Call)
        if call.args:
            raise ValueError("positional arguments are not accepted, name them")
        if any(kw.arg is None for kw in call.keywords):  # **{...}: it was dropped silently
            raise ValueError("** unpacking is not accepted, name each argument")
        return tuple((kw.arg, ast.literal_eval(kw.value)) for kw in call.keywords)
    except (SyntaxError, ValueError, AssertionError) as e:
        raise ControllerSpecError(
            f"controller {text!r}: the factory's arguments must be keyword=literal pairs "
            f"(numbers, strings, lists, dicts, True/False/None): {e}"
        ) from None


def _import(spec: Spec) -> Any:
    if spec.module.endswith(".py"):
        path = Path(spec.module)
        if not path.is_file():
            raise ControllerSpecError(f"controller {spec.text!r}: no file {str(path)!r}")
        name = "diffdrive_user_" + hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:12]
        module_spec = importlib.util.spec_from_file_location(name, path)
        assert module_spec is not None and module_spec.loader is not None
        module = importlib.util.module_from_spec(module_spec)
        sys.modules[name] = module
        module_spec.loader.exec_module(module)
        return module
    # A console script does not put the working directory on sys.path; python -m does.
    if os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.insert(0, os.getcwd())
    return importlib.import_module(spec.module)


def import_spec_module(text: str) -> Any:
    """Import the module a spec names (its import-time code runs, nothing else).

    Raises:
        ControllerSpecError: if the spec is malformed or the module cannot be imported.
    """
    spec = parse_spec(text)
    try:
        return _import(spec)
    except ControllerSpecError:
        raise
    except BaseException as e:  # noqa: BLE001 - any import failure (even SystemExit) is the spec's
        if isinstance(e, KeyboardInterrupt):
            raise
        raise ControllerSpecError(
            f"controller {text!r}: cannot import {spec.module!r}: {type(e).__name__}: {e}"
        ) from e


def load_controller(text: str, module: Any = None) -> Any:
    """Build a controller from a spec (see the module docstring); ``module``: the spec's module
    imported already (``import_spec_module``), so that its import-time code does not run again.

    Raises:
        ControllerSpecError: if the spec is malformed, the module cannot be imported, the
            factory is missing or fails, or what it returns has no ``predict``.
    """
    spec = parse_spec(text)
    if module is None:
        module = import_spec_module(text)
    obj: Any = module
    for part in spec.attr_path.split("."):
        if not hasattr(obj, part):
            raise ControllerSpecError(
                f"controller {text!r}: {spec.module} has no {spec.attr_path!r}"
            )
        obj = getattr(obj, part)
    if not callable(obj):
        raise ControllerSpecError(f"controller {text!r}: {spec.attr_path!r} is not callable")
    try:
        controller = obj(**dict(spec.kwargs))
    except BaseException as e:  # noqa: BLE001
        if isinstance(e, KeyboardInterrupt):
            raise
        raise ControllerSpecError(
            f"controller {text!r}: calling {spec.attr_path}() failed: {type(e).__name__}: {e}"
        ) from e
    if not callable(getattr(controller, "predict", None)):
        raise ControllerSpecError(
            f"controller {text!r}: {spec.attr_path}() returned {type(controller).__name__}, "
            "which has no predict(obs, state=None, episode_start=None, deterministic=True)"
        )
    return controller


def folder_name(name: str) -> str:
    """A file-system-safe folder name for a controller, unique per spec text.

    Builtin-like names that are safe already stay as they are; any other spec gets its
    characters replaced and a short hash of the exact text appended, so that ``x.y:C`` and
    ``x_y:C`` never share a folder.
    """
    if name and all(c.isalnum() or c in "-_" for c in name):
        return name
    slug = "".join(c if c.isalnum() or c in "-_" else "_" for c in name).strip("_")[:60]
    return f"{slug}-{hashlib.sha1(name.encode()).hexdigest()[:8]}"
