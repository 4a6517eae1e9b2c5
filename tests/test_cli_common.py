"""What the subcommands share (``conic_planner.cli.common``): negative vectors,
numbers, output checks, images and progress."""

from __future__ import annotations

import io

import numpy as np
import pytest

from conic_planner import InputError
from conic_planner.cli import build_parser
from conic_planner.cli.common import (
    Progress,
    check_output,
    join_vectors,
    numbers,
    read_image,
)


def test_join_vectors_joins_only_vector_options_and_negative_values():
    build_parser()  # registers the vector options
    argv = ["plan", "f.png", "--threat", "-5,0,50", "--dt", "-1", "--velocity", "3,0,0"]
    assert join_vectors(argv) == [
        "plan",
        "f.png",
        "--threat=-5,0,50",
        "--dt",
        "-1",
        "--velocity",
        "3,0,0",
    ]
    # A flag after a vector option is left alone, and so is a lone trailing option.
    assert join_vectors(["--threat", "--json"]) == ["--threat", "--json"]
    assert join_vectors(["--threat"]) == ["--threat"]
    assert join_vectors(["--host", "-.5,1,2"]) == ["--host=-.5,1,2"]


@pytest.mark.parametrize(
    ("text", "counts", "want"),
    [("1,2,3", (3,), [1.0, 2.0, 3.0]), ("-1e3,0.5", (1, 2), [-1000.0, 0.5]), ("7", (1, 3), [7.0])],
)
def test_numbers_reads_comma_separated_floats(text, counts, want):
    assert numbers(text, counts, "x") == want


@pytest.mark.parametrize("text", ["1,2", "a,b,c", "1,,3", "nan,1,2", "1,2,inf", ""])
def test_numbers_refuses_what_is_not_three_finite_numbers(text):
    with pytest.raises(InputError, match="--x must be"):
        numbers(text, (3,), "x")


def test_check_output(tmp_path):
    assert check_output(None, "the log") is None
    assert check_output(str(tmp_path / "a.csv"), "the log") is None
    assert "no such directory" in check_output(str(tmp_path / "no" / "a.csv"), "the log")
    assert "is a directory" in check_output(str(tmp_path), "the log")
    (tmp_path / "a.csv").write_text("x")
    assert check_output(str(tmp_path / "a.csv"), "the CSV") is None  # force by default
    assert "--force" in check_output(str(tmp_path / "a.csv"), "the CSV", force=False)


def test_read_image_scales_16_bits_to_8(tmp_path):
    import cv2

    levels = np.arange(256, dtype=np.uint16).reshape(16, 16)
    cv2.imwrite(str(tmp_path / "deep.png"), levels * 257)
    image, code = read_image(str(tmp_path / "deep.png"))
    assert code is None and image.dtype == np.uint8
    np.testing.assert_array_equal(image, levels.astype(np.uint8))


def test_progress_prints_lines_without_a_terminal(monkeypatch):
    # Off a terminal: a line once PROGRESS_EVERY seconds have passed, none when quiet.
    import conic_planner.cli.common as common

    err = io.StringIO()
    monkeypatch.setattr(common.sys, "stderr", err)
    monkeypatch.setattr(common, "PROGRESS_EVERY", 0.0)
    with Progress(3, "simulate cone") as progress:
        for _ in range(3):
            progress.step()
    assert err.getvalue().splitlines() == [
        "simulate cone: 1/3 steps, 0 s",
        "simulate cone: 2/3 steps, 0 s",
        "simulate cone: 3/3 steps, 0 s",
    ]
    err.truncate(0)
    err.seek(0)
    with Progress(3, "x", quiet=True) as progress:
        progress.step()
    assert err.getvalue() == ""
