"""``conic-planner sweep``: a grid of runs written as CSV."""

from __future__ import annotations

from conic_planner.cli import main


def test_sweep_writes_a_csv_of_metrics(tmp_path, capsys):
    import csv

    config = tmp_path / "sweep.toml"
    config.write_text('[base]\nsteps = 10\n[grid]\nseed = [0, 1]\npolicy = ["hover", "cone"]\n')
    out = tmp_path / "rows.csv"
    assert main(["sweep", str(config), "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader(out.open()))
    assert [(r["seed"], r["policy"]) for r in rows] == [
        ("0", "hover"),
        ("0", "cone"),
        ("1", "hover"),
        ("1", "cone"),
    ]
    assert all(0.0 <= float(r["good_fraction"]) <= 1.0 for r in rows)
    config.write_text("[base]\ncolour = 3\n")
    assert main(["sweep", str(config), "--out", str(out), "--force"]) == 2
    err = capsys.readouterr().err
    assert "unknown fields ['colour']" in err and err.count(str(config)) == 1


def test_the_csv_is_named_after_the_config_and_kept(tmp_path, capsys):
    # grid.toml writes grid.csv; a second run does not overwrite it without --force.
    import csv

    config = tmp_path / "grid.toml"
    config.write_text('[base]\nsteps = 3\npolicy = "hover"\n[grid]\nseed = 4\n')
    assert main(["sweep", str(config), "--quiet"]) == 0
    out = tmp_path / "grid.csv"
    assert [r["seed"] for r in csv.DictReader(out.open())] == ["4"]  # a scalar: one value
    before = out.read_text()
    assert main(["sweep", str(config), "--quiet"]) == 2
    assert "exists: pass --force" in capsys.readouterr().err
    assert out.read_text() == before
    assert main(["sweep", str(config), "--quiet", "--force"]) == 0


def test_an_unreachable_scheduler_fails_within_its_timeout(tmp_path, capsys):
    import time

    from conic_planner.cli.sweep import SCHEDULER_TIMEOUT

    config = tmp_path / "grid.toml"
    config.write_text('[base]\nsteps = 3\npolicy = "hover"\n')
    t0 = time.monotonic()
    code = main(["sweep", str(config), "--quiet", "--scheduler", "tcp://127.0.0.1:1"])
    elapsed = time.monotonic() - t0
    err = capsys.readouterr().err
    assert code == 2 and "cannot reach the scheduler" in err and err.count("\n") == 1
    assert elapsed < SCHEDULER_TIMEOUT + 5.0  # the timeout, plus dask's start-up
