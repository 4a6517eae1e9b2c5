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
    assert main(["sweep", str(config), "--out", str(out)]) == 2
    assert "unknown fields ['colour']" in capsys.readouterr().err
