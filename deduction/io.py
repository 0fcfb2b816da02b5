"""TUM trajectory files (``timestamp tx ty tz qx qy qz qw``), the format evo reads.

Planar poses are written with z = 0 and a yaw-only quaternion (qx = qy = 0,
qz = sin(theta/2), qw = cos(theta/2)), every value with ``DECIMALS`` decimals, one space between
values (evo's reader needs single spaces). ``load_tum`` reads such files back and refuses what
is not a planar trajectory: rows that are not 8 numbers, non-finite values, timestamps that do
not increase, quaternions that are not unit length or not a rotation about z (tz is ignored).
Errors name the file and the line.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from deduction.kinematics import wrap_angle

DECIMALS = 9  # save_tum's precision: a round trip is exact to 5e-10 (and yaw to ~1e-9 rad)
# load_tum's tolerance for |q| - 1 and for |qx|, |qy| (a rotation about z only). Our files are
# off by at most 1e-9; a unit quaternion printed with 6 decimals by at most 7.1e-7, so files of
# other tools with 6 or more decimals load. The yaw is 2 atan2(qz, qw), which does not depend on
# the norm, but a norm off by more than this means the file was not written as rotations.
QUATERNION_TOLERANCE = 1e-6
COLUMNS = "timestamp tx ty tz qx qy qz qw"


def _array(value: Any, name: str) -> np.ndarray:
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers, got {value!r:.80}") from None


def save_tum(path: str | Path, t: Any, poses: Any) -> None:
    """Write times (N,) [s] and planar poses (N, 3) [x, y, theta] as a TUM file.

    Raises:
        ValueError: if the arrays have the wrong shape, are empty or not finite, or if the
            times do not increase (also after rounding to ``DECIMALS`` decimals): a TUM file
            cannot represent them, and ``load_tum`` would refuse the file.
    """
    times = _array(t, "t")
    p = _array(poses, "poses")
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"poses must have shape (N, 3) [x, y, theta], got {p.shape}")
    if len(p) == 0:
        raise ValueError("poses are empty: a TUM file needs at least one pose")
    if times.shape != (len(p),):
        raise ValueError(f"t must have shape ({len(p)},) like poses, got {times.shape}")
    for name, arr in (("t", times), ("poses", p)):
        bad = ~np.isfinite(arr.reshape(len(p), -1)).all(axis=1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"{name} must be finite: row {k} is {np.atleast_1d(arr[k]).tolist()} "
                f"({int(bad.sum())} non-finite rows)"
            )
    # the times as the file prints them (np.round rounds otherwise than printf now and then)
    printed = np.array([float(f"{x:.{DECIMALS}f}") for x in times.tolist()])
    far = np.flatnonzero(np.abs(printed) > MAX_TIMESTAMP)
    if len(far):
        k = int(far[0])
        raise ValueError(
            f"t[{k}]={float(times[k])!r} is beyond +-{MAX_TIMESTAMP:g} s, which load_tum refuses"
        )
    back = np.flatnonzero(np.diff(printed) <= 0)
    if len(back):
        k = int(back[0]) + 1
        raise ValueError(
            f"t must increase (by more than 1e-{DECIMALS} s, the printed precision): "
            f"t[{k}]={float(times[k])!r} <= t[{k - 1}]={float(times[k - 1])!r}"
        )
    half = p[:, 2] / 2
    zeros = np.zeros(len(p))
    table = np.column_stack(
        [times, p[:, 0], p[:, 1], zeros, zeros, zeros, np.sin(half), np.cos(half)]
    )
    # through a handle: np.savetxt would gzip a path ending in .gz, which load_tum cannot read
    with open(path, "w", encoding="ascii", newline="\n") as out:
        np.savetxt(out, table, fmt=f"%.{DECIMALS}f", header=COLUMNS)


# load_tum reads the file in chunks of about this many bytes (cut at a line end), so its memory
# is the poses it returns plus a chunk, whatever the file's size.
CHUNK_BYTES = 1 << 20
# |timestamp| bound [s]: TUM timestamps are seconds (Unix time today is 1.7e9); 1e10 s is the
# year 2286. A larger one is a unit mistake (ns or us) or garbage, and near 1e308 the
# differences overflow.
MAX_TIMESTAMP = 1e10
# What a data line may hold: ASCII decimal numbers, spaces and tabs, and \r before the \n.
_DATA_BYTES = b"0123456789+-.eE \t\r\n"
_NUMBER = re.compile(rb"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NON_FINITE = {b"nan", b"inf", b"infinity"}
_BREAKS = {
    0x0B: "a vertical tab",
    0x0C: "a form feed",
    0x1C: "a file separator",
    0x1D: "a group separator",
    0x1E: "a record separator",
}


def load_tum(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM file back as times (N,) and planar poses (N, 3) (yaw from the quaternion).

    Strict: lines end with ``\n`` or ``\r\n`` (no other character breaks a line, so the line
    numbers in messages are those of any editor); a row is 8 ASCII decimal numbers
    (``-1.5``, ``2e-3``; not ``1_000``, full-width digits, ``nan`` or ``inf``) separated by
    spaces or tabs; timestamps finite, increasing and of at most ``MAX_TIMESTAMP`` s. Lines
    that are blank or start with ``#`` are skipped (and text after ``#``). Streaming: the file
    is read in chunks of ``CHUNK_BYTES``, parsed by numpy (a 100 MB file in about 2 s).

    Raises:
        ValueError: naming the file and the line, if a row is not 8 numbers, a line holds a
            character other than those above (a vertical tab or form feed, a bare ``\r``), a
            value is not finite, a timestamp is out of range or not after the previous one, or a
            quaternion is not of unit length or not a rotation about z, within
            ``QUATERNION_TOLERANCE``; or if the file has no poses or is not text.
    """
    chunks: list[np.ndarray] = []
    last: tuple[float, int] | None = None  # the previous chunk's last timestamp and its line
    for first_line, chunk in _chunks(Path(path)):
        table, lines = _parse_chunk(path, chunk, first_line)
        if len(table):
            _check_rows(path, table, lines, last)
            last = (float(table[-1, 0]), int(lines[-1]))
            chunks.append(table)
    if not chunks:
        raise ValueError(
            f"{path}: no poses (the file is empty or only comments); a TUM file has one row "
            f"'{COLUMNS}' per pose"
        )
    t = np.concatenate([c[:, 0] for c in chunks])
    poses = np.empty((len(t), 3))
    row = 0
    for c in chunks:  # filled chunk by chunk: no (N, 8) table of the whole file at once
        yaw = 2 * np.arctan2(c[:, 6], c[:, 7])
        poses[row : row + len(c), 0], poses[row : row + len(c), 1] = c[:, 1], c[:, 2]
        poses[row : row + len(c), 2] = wrap_angle(yaw)
        row += len(c)
    return t, poses


def _chunks(path: Path) -> Iterator[tuple[int, bytes]]:
    """The file in pieces that end at a ``\n`` (the last at the end of the file), each with
    the number of its first line."""
    line = 1
    with path.open("rb") as f:
        rest = b""
        while True:
            block = f.read(CHUNK_BYTES)
            if not block:
                break
            data = rest + block
            cut = data.rfind(b"\n") + 1
            if cut == 0:  # a line longer than a chunk: read on
                rest = data
                continue
            yield line, data[:cut]
            line += data.count(b"\n", 0, cut)
            rest = data[cut:]
        if rest:
            yield line, rest


def _parse_chunk(path: Any, chunk: bytes, first_line: int) -> tuple[np.ndarray, np.ndarray]:
    """The rows of a chunk as a (k, 8) table and their line numbers. The fast path (numpy)
    accepts only what the line-by-line reader ``_parse_lines`` would; anything else goes to
    it, for the message that names the line."""
    if b"#" in chunk:
        chunk = b"\n".join(line.split(b"#", 1)[0] for line in chunk.split(b"\n"))
    if chunk.translate(None, _DATA_BYTES) or chunk.count(b"\r") != chunk.count(b"\r\n"):
        return _parse_lines(path, chunk, first_line)
    arr = np.frombuffer(chunk, dtype=np.uint8)
    space = arr <= 32  # the only allowed bytes <= 32 are space, tab, \r and \n
    starts = np.flatnonzero(~space & np.concatenate([[True], space[:-1]]))
    breaks = np.flatnonzero(arr == 10)
    counts = np.bincount(np.searchsorted(breaks, starts), minlength=len(breaks) + 1)
    if ((counts != 0) & (counts != 8)).any():
        return _parse_lines(path, chunk, first_line)
    try:
        values = np.fromstring(chunk, sep=" ")  # text mode: C parsing, strict in numpy 2
    except ValueError:
        return _parse_lines(path, chunk, first_line)
    if values.size != len(starts):  # a token numpy read as two numbers, or none
        return _parse_lines(path, chunk, first_line)
    return values.reshape(-1, 8), np.flatnonzero(counts == 8) + first_line


def _parse_lines(path: Any, chunk: bytes, first_line: int) -> tuple[np.ndarray, np.ndarray]:
    """The strict reader, line by line, raising at the first line that breaks the format."""
    rows, lines = [], []
    for number, raw in enumerate(chunk.split(b"\n"), start=first_line):
        where = f"{path}, line {number}"
        data = raw.split(b"#", 1)[0]
        _check_line_bytes(where, raw, data)
        fields = data.split()
        if not fields:
            continue
        if len(fields) != 8:
            raise ValueError(
                f"{where}: a TUM row has 8 numbers ({COLUMNS}), found {len(fields)}: {_show(raw)}"
            )
        for value in fields:
            if _NUMBER.fullmatch(value) is None:
                if value.lower().lstrip(b"+-") in _NON_FINITE:
                    raise ValueError(f"{where}: values must be finite, got {value.decode()!r}")
                raise ValueError(
                    f"{where}: not a number: {value.decode(errors='replace')!r} in "
                    f"{_show(raw)}; allowed: ASCII decimal numbers such as -1.5 or 2e-3"
                )
        rows.append([float(v) for v in fields])
        lines.append(number)
    return np.array(rows, dtype=np.float64).reshape(-1, 8), np.array(lines, dtype=np.int64)


def _check_line_bytes(where: str, raw: bytes, data: bytes) -> None:
    """Refuse a line with a character no TUM line holds, naming it."""
    if b"\x00" in raw:
        raise ValueError(f"{where}: not a text file (a NUL byte); a TUM file has rows '{COLUMNS}'")
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError(
            f"{where}: not a text file (not UTF-8); a TUM file has rows '{COLUMNS}'"
        ) from None
    if b"\r" in (raw[:-1] if raw.endswith(b"\r") else raw):  # only the \r of a \r\n
        raise ValueError(
            f"{where}: a carriage return inside the line (an old Mac line break?): lines end "
            "with \\n or \\r\\n only"
        )
    bad = data.translate(None, _DATA_BYTES)
    if bad:
        byte = bad[0]
        if byte in _BREAKS:
            raise ValueError(
                f"{where}: {_BREAKS[byte]} ({bytes([byte])!r}) in {_show(raw)}: lines end with "
                "\\n or \\r\\n only, and values are separated by spaces or tabs"
            )
        text = data.decode("utf-8")
        char = next(c for c in text if c.encode() not in _DATA_BYTES or len(c.encode()) > 1)
        if not char.isascii():
            raise ValueError(
                f"{where}: {char!r} (U+{ord(char):04X}) is not ASCII in {_show(raw)}; allowed: "
                "ASCII decimal numbers such as -1.5 or 2e-3, spaces and tabs"
            )


def _show(raw: bytes) -> str:
    text = repr(raw.strip(b" \t\r").decode("utf-8", errors="replace"))
    return text if len(text) <= 120 else text[:117] + "..."


def _check_rows(
    path: Any, table: np.ndarray, lines: np.ndarray, last: tuple[float, int] | None
) -> None:
    """Values finite, timestamps in range and increasing (also from the previous chunk's last),
    quaternions unit rotations about z."""
    bad = np.flatnonzero(~np.isfinite(table).all(axis=1))
    if len(bad):
        k = int(bad[0])
        raise ValueError(
            f"{path}, line {lines[k]}: values must be finite, got {table[k].tolist()} "
            f"({len(bad)} such rows in this part of the file)"
        )
    t = table[:, 0]
    far = np.flatnonzero(np.abs(t) > MAX_TIMESTAMP)
    if len(far):
        k = int(far[0])
        raise ValueError(
            f"{path}, line {lines[k]}: timestamp {float(t[k])!r} is beyond +-{MAX_TIMESTAMP:g} "
            "s; TUM timestamps are seconds (nanoseconds or microseconds? divide them)"
        )
    if last is not None:
        t = np.concatenate([[last[0]], t])
        lines = np.concatenate([[last[1]], lines])
    back = np.flatnonzero(np.diff(t) <= 0)
    if len(back):
        k = int(back[0]) + 1
        raise ValueError(
            f"{path}, line {lines[k]}: timestamp {float(t[k])!r} is not after "
            f"{float(t[k - 1])!r} (line {lines[k - 1]}): timestamps must increase"
        )
    if last is not None:
        lines = lines[1:]
    _check_quaternions(path, table[:, 4:8], lines)


def _check_quaternions(path: Any, q: np.ndarray, lines: np.ndarray) -> None:
    with np.errstate(over="ignore"):  # a huge component: norm inf, refused below
        norm = np.linalg.norm(q, axis=1)
    off = np.flatnonzero(~(np.abs(norm - 1) <= QUATERNION_TOLERANCE))
    if len(off):
        k = int(off[0])
        raise ValueError(
            f"{path}, line {lines[k]}: quaternion (qx, qy, qz, qw) = {tuple(q[k].tolist())} "
            f"has norm {norm[k]:.9g}; allowed: 1 within {QUATERNION_TOLERANCE:g} "
            "(write unit quaternions)"
        )
    tilted = np.flatnonzero(np.abs(q[:, :2]).max(axis=1) > QUATERNION_TOLERANCE)
    if len(tilted):
        k = int(tilted[0])
        raise ValueError(
            f"{path}, line {lines[k]}: quaternion (qx, qy, qz, qw) = {tuple(q[k].tolist())} "
            f"is not a rotation about z alone; the poses must be planar: allowed "
            f"|qx|, |qy| <= {QUATERNION_TOLERANCE:g}"
        )
