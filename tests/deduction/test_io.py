"""TUM files: exact round trip to the printed precision; broken files and unrepresentable poses
are clear errors naming the file and the line."""

import math

import numpy as np
import pytest

from deduction import load_tum, save_tum
from deduction.io import DECIMALS

HEADER = "# timestamp tx ty tz qx qy qz qw\n"
GOOD = "0.0 1.0 2.0 0.0 0.0 0.0 0.0 1.0\n0.05 1.1 2.0 0.0 0.0 0.0 0.0 1.0\n"


def _file(tmp_path, text, name="x.tum"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_round_trip_is_exact_to_the_printed_precision(tmp_path):
    rng = np.random.default_rng(0)
    n = 500
    t = 1.7e4 + np.cumsum(rng.uniform(0.001, 0.1, n))
    poses = np.column_stack(
        [rng.uniform(-50, 50, n), rng.uniform(-50, 50, n), rng.uniform(-math.pi, math.pi, n)]
    )
    poses[0, 2] = math.pi  # the wrap point: read back as pi or a hair below
    save_tum(tmp_path / "a.tum", t, poses)
    t2, p2 = load_tum(tmp_path / "a.tum")
    half_unit = 0.5 * 10.0**-DECIMALS
    assert np.abs(t2 - t).max() <= half_unit * (1 + 1e-6)
    assert np.abs(p2[:, :2] - poses[:, :2]).max() <= half_unit * (1 + 1e-6)
    assert np.abs(np.angle(np.exp(1j * (p2[:, 2] - poses[:, 2])))).max() < 4 * half_unit
    assert (p2[:, 2] > -math.pi).all() and (p2[:, 2] <= math.pi).all()
    # what was printed is what is read
    row = (tmp_path / "a.tum").read_text().splitlines()[1].split()
    assert [float(v) for v in row[:3]] == [t2[0], p2[0, 0], p2[0, 1]]


def test_comments_blank_lines_and_negated_quaternions_load(tmp_path):
    half = math.sin(0.6 / 2), math.cos(0.6 / 2)
    text = (
        HEADER
        + "\n"
        + f"0.0 1.0 2.0 0.5 0.0 0.0 {half[0]:.9f} {half[1]:.9f}  # a comment\n"
        + f"0.1 1.0 2.0 0.5 -0.0 -0.0 {-half[0]:.9f} {-half[1]:.9f}\n"
    )
    t, poses = load_tum(_file(tmp_path, text))
    assert t.tolist() == [0.0, 0.1]
    np.testing.assert_allclose(poses, [[1.0, 2.0, 0.6], [1.0, 2.0, 0.6]], atol=1e-9)


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "no poses"),
        (HEADER + "\n# nothing else\n", "no poses"),
        (HEADER + GOOD + "0.1 1.0 2.0 0.0 0.0 0.0 1.0\n", r"line 4: a TUM row has 8 numbers"),
        (HEADER + GOOD + "0.1 1.0 2.0 0.0 0.0 0.0 0,0 1.0\n", "line 4: not a number"),
        (HEADER + GOOD + "0.1 nan 2.0 0.0 0.0 0.0 0.0 1.0\n", "line 4: values must be finite"),
        (HEADER + GOOD + "0.1 1.0 2.0 0.0 0.0 0.0 inf 1.0\n", "line 4: values must be finite"),
        (HEADER + GOOD + "0.05 1.0 2.0 0.0 0.0 0.0 0.0 1.0\n", r"line 4: timestamp 0.05 is not"),
        (HEADER + GOOD + "0.01 1.0 2.0 0.0 0.0 0.0 0.0 1.0\n", "timestamps must increase"),
        (HEADER + GOOD + "0.1 1.0 2.0 0.0 0.0 0.0 2.0 2.0\n", r"line 4: .* has norm 2.8284"),
        (HEADER + GOOD + "0.1 1.0 2.0 0.0 0.0 0.0 0.0 1.00001\n", "allowed: 1 within 1e-06"),
        (
            HEADER + GOOD + f"0.1 1.0 2.0 0.0 {math.sin(0.05):.9f} 0.0 0.0 {math.cos(0.05):.9f}\n",
            r"line 4: .* not a rotation about z alone",
        ),
    ],
)
def test_broken_files_are_clear_errors_naming_the_file(tmp_path, text, match):
    path = _file(tmp_path, text, "broken.tum")
    with pytest.raises(ValueError, match=match) as info:
        load_tum(path)
    assert str(info.value).startswith(str(path))


def test_binary_file_is_a_clear_error(tmp_path):
    path = tmp_path / "x.tum"
    path.write_bytes(b"\xff\xfe\x00\x81" * 10)
    with pytest.raises(ValueError, match="not a text file"):
        load_tum(path)


@pytest.mark.parametrize(
    "t, poses, match",
    [
        ([0.0, 0.1], np.zeros((2, 2)), r"poses must have shape \(N, 3\)"),
        ([[0.0, 0.1]], np.zeros((2, 3)), r"t must have shape \(2,\)"),
        ([0.0], np.zeros((2, 3)), r"t must have shape \(2,\)"),
        ([], np.zeros((0, 3)), "poses are empty"),
        ([0.0, 0.1], [[0, 0, 0], [0, np.nan, 0]], r"poses must be finite: row 1 is \[0.0, nan"),
        ([0.0, np.inf], np.zeros((2, 3)), r"t must be finite: row 1 is \[inf\]"),
        ([0.0, 0.1, 0.1], np.zeros((3, 3)), r"t must increase .*t\[2\]=0.1 <= t\[1\]=0.1"),
        ([0.2, 0.1], np.zeros((2, 3)), r"t must increase"),
        ([0.0, 1e-11], np.zeros((2, 3)), r"by more than 1e-9 s, the printed precision"),
        (["a", "b"], np.zeros((2, 3)), "t must be numbers"),
    ],
)
def test_save_refuses_what_a_tum_file_cannot_represent(tmp_path, t, poses, match):
    with pytest.raises(ValueError, match=match):
        save_tum(tmp_path / "x.tum", t, poses)
    assert not (tmp_path / "x.tum").exists()
