"""A campaign run from Python is the campaign run from the command line."""

import json
import subprocess

import numpy as np

import navfi

CAMPAIGN = """
[campaign]
name = "python"
seed = 5
repetitions = 8

[system]
env = "gridworld"
map = "low"
episodes = 200

[[sweep]]
model = "flip"
ber = [0.01, 0.05]
episode = 150

[[sweep]]
model = "none"
"""


def records(navfi_bin, store, tmp_path):
    out = tmp_path / "export.json"
    subprocess.run([navfi_bin, "export", str(store), "--json", "-o", str(out)], check=True, capture_output=True)
    rows = json.loads(out.read_text())
    for row in rows:
        row.pop("duration_us")
    return sorted(rows, key=lambda r: (r["point"], r["repetition"]))


def test_run_from_python_equals_the_command_line(navfi_bin, tmp_path):
    campaign = tmp_path / "c.toml"
    campaign.write_text(CAMPAIGN)
    plan = navfi.plan(str(campaign), threads=2)
    assert plan["trials"] == 24 and len(plan["points"]) == 3
    assert plan["estimated_seconds"] > 0
    assert plan["setup_seconds"] >= 0
    summary = navfi.run(str(campaign), store=str(tmp_path / "py.sqlite"), threads=2, progress=False)
    assert (summary["ran"], summary["skipped"]) == (24, 0)
    again = navfi.run(str(campaign), store=str(tmp_path / "py.sqlite"), progress=False)
    assert (again["ran"], again["skipped"]) == (0, 24)
    subprocess.run([navfi_bin, "run", str(campaign), "--store", str(tmp_path / "cli.sqlite"), "--threads", "1"], check=True, capture_output=True)
    assert records(navfi_bin, tmp_path / "py.sqlite", tmp_path) == records(navfi_bin, tmp_path / "cli.sqlite", tmp_path)

    store = navfi.Store(str(tmp_path / "py.sqlite"))
    assert len(store) == 24 and store.campaign()["name"] == "python"
    assert repr(store) == f"<navfi.Store {str(tmp_path / 'py.sqlite')!r}: campaign 'python', 24 trials>"
    trials = store.trials(frame=False)
    assert isinstance(trials, np.ndarray) and len(trials) == 24
    assert set(trials["point"]) == {"flip:ber=0.01:episode=150", "flip:ber=0.05:episode=150", "none"}
    assert (trials["faults_applied"][trials["point"] == "none"] == 0).all()
    points = store.points(frame=False)
    assert list(points["point"]) == ["flip:ber=0.01:episode=150", "flip:ber=0.05:episode=150", "none"]
    assert ((points["success_low"] <= points["success"]) & (points["success"] <= points["success_high"])).all()
    # The paper's T: fault-free, the low map's agent is steady (>95% greedy success over 50
    # episodes) within the 200 episodes, in every trial.
    clean = trials[trials["point"] == "none"]
    assert (clean["episodes_to_steady"] < 150).all()
    none = points[points["point"] == "none"]
    assert none["steady"][0] == 1.0 and none["episodes_to_steady_low"][0] <= none["episodes_to_steady"][0]
    try:
        import pandas as pd
    except ImportError:
        pd = None
    if pd is not None:  # tests/all.sh installs pandas: the default is then a DataFrame
        frame = store.trials()
        assert isinstance(frame, pd.DataFrame) and len(frame) == 24
        assert list(frame["seed"]) == list(trials["seed"])
        assert isinstance(store.points(), pd.DataFrame)
    index = navfi.report(str(tmp_path / "py.sqlite"), str(tmp_path / "report"))
    assert index.endswith("index.html") and "python" in open(index).read()


def test_campaign_errors_raise_value_error_naming_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(CAMPAIGN.replace('map = "low"', 'map = "nowhere"'))
    try:
        navfi.run(str(bad), store=str(tmp_path / "s.sqlite"), progress=False)
    except ValueError as error:
        assert "bad.toml" in str(error)
    else:
        raise AssertionError("a campaign with a missing map ran")
    assert not (tmp_path / "s.sqlite").exists()
