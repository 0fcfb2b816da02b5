"""Argument types shared by the project's command lines (one definition, one message)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def _integer(text: str, least: int) -> int:
    try:
        value = int(text.replace("_", "").replace(",", ""))  # 1_000_000 and 1,000,000 too
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"must be at least {least}, got {value}")
    return value


def positive_int(text: str) -> int:
    """An argparse type: an integer of at least 1."""
    return _integer(text, 1)


def non_negative_int(text: str) -> int:
    """An argparse type: an integer of at least 0."""
    return _integer(text, 0)


def positive_float(text: str) -> float:
    """An argparse type: a number above 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


MAX_TIMEOUT = 1e6  # [s] about 11.6 days; beyond about 2.2e6 s the OS's wait refuses the number


def timeout_seconds(text: str) -> float:
    """An argparse type: a finite number of seconds above 0, at most ``MAX_TIMEOUT``."""
    value = positive_float(text)
    if not value <= MAX_TIMEOUT:
        raise argparse.ArgumentTypeError(
            f"must be at most {MAX_TIMEOUT:g} s (about 11.6 days), got {text}"
        )
    return value


def output_folder(text: str) -> Path:
    """An argparse type: a folder to write into, created if missing. Refused where it cannot
    be: the path names a file, or a file stands where one of its parents would be."""
    path = Path(text)
    if text.strip() == "":
        raise argparse.ArgumentTypeError("the output folder's name is empty")
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a file, not a folder")
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise argparse.ArgumentTypeError(
                    f"{text!r} cannot be created: {str(parent)!r} is a file"
                )
            break
    return path


def replaced_folder(text: str) -> Path:
    """An argparse type: ``output_folder`` for a run that replaces its folder whole, so neither
    the current folder nor one of its parents (``.``, ``..``, ``/``)."""
    path = output_folder(text)
    here = Path.cwd().resolve()
    target = path.resolve()
    if target == here or target in here.parents:
        raise argparse.ArgumentTypeError(
            f"{text!r} is the current folder or one of its parents, and a run replaces its "
            "output folder whole: name a folder of its own (for example bench-out)"
        )
    return path


def create_folder(parser: argparse.ArgumentParser, path: Path, option: str = "--out") -> None:
    """Create the output folder ``path`` before any work, or end with ``parser``'s error: what
    a run measured must not be lost to a folder it cannot write at the end."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        parser.error(f"{option} {str(path)!r}: cannot create it ({e.strerror})")
    if not os.access(path, os.W_OK):
        parser.error(f"{option} {str(path)!r}: cannot write into it")


def output_file(text: str) -> Path:
    """An argparse type: a file to write, in a folder that exists or can be made. Refused
    where it cannot be: an empty name, a folder, or a file where one of its parents would be."""
    if text.strip() == "":
        raise argparse.ArgumentTypeError("the file's name is empty")
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder; give a file's name")
    output_folder(str(path.parent))
    return path


def picture_file(text: str) -> Path:
    """An argparse type: ``output_file`` whose suffix names a format matplotlib writes."""
    path = output_file(text)
    from matplotlib.figure import Figure

    formats = Figure().canvas.get_supported_filetypes()
    if path.suffix[1:].lower() not in formats:
        raise argparse.ArgumentTypeError(
            f"{text!r}: a picture's name ends in one of {', '.join('.' + f for f in formats)}"
        )
    return path
