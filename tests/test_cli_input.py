"""What people type at ``conic-planner``: vectors with a leading minus in both
forms, and bad values of every subcommand, each one line on stderr and exit 2
before any long work starts."""

from __future__ import annotations

import json
import time

import cv2
import pytest

from conic_planner import paper
from conic_planner.cli import main


@pytest.fixture(scope="module")
def frame(tmp_path_factory):
    path = tmp_path_factory.mktemp("frames") / "b.png"
    cv2.imwrite(str(path), paper.scene_image("B"))
    return str(path)


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    folder = tmp_path_factory.mktemp("grids")

    def write(text: str) -> str:
        path = folder / f"g{len(list(folder.iterdir()))}.toml"
        path.write_text(text)
        return str(path)

    return write


PLAN = ["plan", "{frame}", "--threat", "0,0,50"]
SIM = ["simulate", "--steps", "3", "--quiet", "--json", "--policy", "hover"]


def expand(args, frame):
    return [a.replace("{frame}", frame) for a in args]


@pytest.mark.parametrize(
    ("typed", "flag", "value"),
    [
        (PLAN[:2], "--threat", "-5,0,50"),
        (PLAN, "--velocity", "-3,0,0"),
        (PLAN, "--pose", "-10,0,0,0,0"),
        (PLAN, "--host", "-.5,-1e-1,-2"),
        (SIM, "--threat-velocity", "-1,0,0"),
        (SIM, "--host", "-10,0,0"),
    ],
)
def test_vectors_take_a_leading_minus(typed, flag, value, frame, capsys):
    # "--flag -5,0,50" is read as the value, and gives what "--flag=-5,0,50" gives.
    spaced = main(expand([*typed, flag, value], frame))
    out, err = capsys.readouterr()
    assert spaced in (0, 1), err
    assert main(expand([*typed, f"{flag}={value}"], frame)) == spaced
    again = capsys.readouterr().out
    if typed[0] == "simulate":  # the same run: its metrics but the times
        timed = ("ms_", "_ms")
        out, again = (
            {k: v for k, v in json.loads(o).items() if not any(s in k for s in timed)}
            for o in (out, again)
        )
    assert again == out


BAD = {
    "plan: negative sigma": [*PLAN, "--threat-sigma", "-1"],
    "plan: zero sigma": [*PLAN, "--threat-sigma", "0,1,1"],
    "plan: threshold 1000": [*PLAN, "--threshold", "1000"],
    "plan: two numbers for a vector": ["plan", "{frame}", "--threat", "1,2"],
    "plan: words for a vector": ["plan", "{frame}", "--threat", "a,b,c"],
    "plan: nan": ["plan", "{frame}", "--threat", "nan,0,50"],
    "plan: negative range": [*PLAN, "--background-range", "-5"],
    "plan: negative standoff": [*PLAN, "--min-standoff", "-1"],
    "plan: confidence 1": [*PLAN, "--confidence", "1"],
    "plan: weights all zero": [*PLAN, "--weights", "0,0,0,0"],
    "plan: unknown robustness": [*PLAN, "--robustness", "eccentric"],
    "plan: no threat": ["plan", "{frame}"],
    "plan: missing image": ["plan", "/nonexistent.png", "--threat", "0,0,50"],
    "detect: threshold 1000": ["detect", "{frame}", "--threshold", "1000"],
    "detect: threshold -5": ["detect", "{frame}", "--threshold=-5"],
    "detect: a directory": ["detect", "/tmp"],
    "detect: overlay in no directory": ["detect", "{frame}", "--overlay", "/nonexistent/o.png"],
    "simulate: unknown scenario": [*SIM, "--scenario", "nope"],
    "simulate: dt 1e6": [*SIM, "--dt", "1e6"],
    "simulate: max accel 1e12": [*SIM, "--max-accel", "1e12"],
    "simulate: threat far out": [*SIM, "--threat", "0,0,1e9"],
    "simulate: host at the threat": [*SIM, "--host", "0,0,50"],
    "simulate: huge threat": [*SIM, "--threat-radius", "1e6"],
    "simulate: video without out": [*SIM, "--video"],
    "simulate: too many steps": ["simulate", "--steps", "10000000", "--quiet"],
    "simulate: log in no directory": [*SIM, "--log", "/nonexistent/x.csv"],
    "simulate: nine hosts": [*SIM, "--hosts", "9"],
    "simulate: noise 300": [*SIM, "--noise", "300"],
    "simulate: bad faults": [*SIM, "--faults", "drop=2"],
    "simulate: zero steps": [*SIM, "--steps", "0"],
    "sweep: zero workers": ["sweep", "{grid:[base]\nsteps = 3\n}", "--workers", "0"],
    "sweep: negative workers": ["sweep", "{grid:[base]\nsteps = 3\n}", "--workers=-3"],
    "sweep: empty grid": ["sweep", "{grid:[grid]\nseed = []\n}"],
    "sweep: unknown field": ["sweep", "{grid:[grid]\ncolour = [1]\n}"],
    "sweep: bad value": ["sweep", "{grid:[grid]\ndt = [0.1, -1]\n}"],
    "sweep: not toml": ["sweep", "{grid:[grid\n}"],
    "sweep: missing config": ["sweep", "/nonexistent.toml"],
    "fly: a camera it cannot open": ["fly", "--connect", "udpin:127.0.0.1:9", "--camera", "usb0"],
    "fly: rate 0": ["fly", "--connect", "udpin:127.0.0.1:9", "--rate", "0"],
    "fly: negative duration": ["fly", "--connect", "udpin:127.0.0.1:9", "--duration=-1"],
    "fly: log in no directory": ["fly", "--connect", "udpin:127.0.0.1:9", "--log", "/no/x.csv"],
    "fly: unknown policy": ["fly", "--connect", "udpin:127.0.0.1:9", "--policy", "team"],
}


@pytest.mark.parametrize("name", list(BAD))
def test_bad_values_are_one_line_and_exit_2(name, frame, grid, capsys):
    args = []
    for a in BAD[name]:
        if a.startswith("{grid:"):
            a = grid(a[len("{grid:") : -1])
        args.append(a.replace("{frame}", frame))
    t0 = time.monotonic()
    code = main(args)
    elapsed = time.monotonic() - t0
    out, err = capsys.readouterr()
    assert code == 2, (out, err)
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err and "usage:" not in err
    assert elapsed < 5.0  # refused before the run (a run of 10⁷ steps takes hours)


@pytest.mark.parametrize(
    "command", [["plan", "{frame}", "--threat", "0,0,50"], ["simulate"], ["detect", "{frame}"]]
)
def test_help_shows_every_default(command, frame, capsys):
    # Every option whose default is a value names it in --help, as argparse parses it.
    from conic_planner.cli import build_parser

    defaults = vars(build_parser().parse_args(expand(command, frame)))
    assert main([command[0], "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for dest, default in defaults.items():
        if default in (None, False) or callable(default) or dest in ("command", "threat", "image"):
            continue
        assert f"(default: {default})" in text, (command[0], dest)
