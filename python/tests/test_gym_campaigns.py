"""Gymnasium campaigns (``env = "gymnasium"``, ``python -m navfi run``) on Gymnasium's own
FrozenLake: the exported navfi DQN under weight and activation faults gives the records
navfi's native Grid World campaign gives, bit for bit; the store is the same on 1 or 2
workers and after a kill -9 and a resume; what cannot run is refused before any trial."""

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from test_gymnasium import ROOT, low_map, trained_dqn

SWEEPS = """
[[sweep]]
model = "none"

[[sweep]]
model = ["flip", "stuck0", "stuck1"]
ber = [0.01, 0.05]
site = "*.weights"

[[sweep]]
model = "flip"
ber = 0.02
mode = "transient-1"
site = ["fc*.weights", "fc1.activation"]
"""


@pytest.fixture(scope="module")
def exported(navfi_bin, tmp_path_factory):
    """A DQN trained by navfi on the low map, as ONNX, with its settings."""
    folder = tmp_path_factory.mktemp("gym")
    model = folder / "low-dqn.onnx"
    return folder, trained_dqn(navfi_bin, model)["settings"]


def gym_campaign(folder, settings, name="frozen", repetitions=6, system="", evaluation=""):
    """A Gymnasium campaign of the exported model on FrozenLake (the low map, not slippery)."""
    desc = json.dumps(low_map())
    path = folder / f"{name}.toml"
    path.write_text(
        f"[campaign]\nname = \"{name}\"\nseed = 5\nrepetitions = {repetitions}\n\n"
        "[system]\nenv = \"gymnasium\"\nid = \"FrozenLake-v1\"\n"
        f"kwargs = {{ desc = {desc}, is_slippery = false }}\n"
        "policy = \"low-dqn.onnx\"\n"
        f"weight_format = \"{settings['weight_format']}\"\nactivation_format = \"{settings['activation_format']}\"\n"
        "observation = { one_hot = true }\n"
        "action = \"argmax\"\naction_map = [3, 1, 0, 2]\n"
        f"episodes = 3\nstep_cap = {settings['eval_step_cap']}\nsuccess = \"reward>0\"\n{system}\n\n"
        f"[evaluation]\n{evaluation}\n{SWEEPS}"
    )
    return path


def python_navfi(*args, check=True):
    return subprocess.run([sys.executable, "-m", "navfi", *map(str, args)], capture_output=True, text=True, check=check)


def records(navfi_bin, store):
    """The store's records as navfi export writes them, without their wall times."""
    exported = subprocess.run([navfi_bin, "export", str(store), "--json"], check=True, capture_output=True, text=True)
    return sorted((dict(r, duration_us=0) for r in json.loads(exported.stdout)), key=lambda r: (r["point"], r["repetition"]))


def test_frozenlake_campaign_gives_the_native_grid_world_campaigns_records(navfi_bin, exported):
    folder, settings = exported
    campaign = gym_campaign(folder, settings)
    native = folder / "native.toml"
    native.write_text(
        "[campaign]\nname = \"native\"\nseed = 5\nrepetitions = 6\n\n"
        "[system]\nenv = \"gridworld\"\nmap = \"low\"\npolicy = \"low-dqn.onnx\"\n"
        f"format = \"{settings['weight_format']}\"\nactivation_format = \"{settings['activation_format']}\"\n"
        f"eval_step_cap = {settings['eval_step_cap']}\n\n[evaluation]\nstage = \"inference\"\nrollouts = 3\n{SWEEPS}"
    )
    subprocess.run([navfi_bin, "run", str(native), "--store", str(folder / "native.sqlite")], check=True, capture_output=True)
    python_navfi("run", campaign, "--store", folder / "gym.sqlite", "--workers", 2)
    gym_records, native_records = records(navfi_bin, folder / "gym.sqlite"), records(navfi_bin, folder / "native.sqlite")
    assert len(gym_records) == len(native_records) == 6 * 9
    outcomes = set()
    for g, n in zip(gym_records, native_records):
        trial = f"{g['point']} #{g['repetition']}"
        assert (g["point"], g["repetition"], g["seed"]) == (n["point"], n["repetition"], n["seed"])
        for key in ("success", "success_rate", "steps_to_goal", "steps"):
            assert g["metrics"][key] == n["metrics"][key], f"{trial}: {key}"
        assert (g["faults_applied"], g["faults_digest"]) == (n["faults_applied"], n["faults_digest"]), trial
        # FrozenLake pays 1 at the goal and nothing elsewhere: the return is the success rate.
        assert g["metrics"]["mean_return"] == pytest.approx(g["metrics"]["success_rate"])
        outcomes.add(g["metrics"]["success"])
    assert outcomes == {True, False}, "faults that change outcomes and faults that do not"
    # The binary reads the store as any other (export above), and reports it.
    subprocess.run([navfi_bin, "report", str(folder / "gym.sqlite"), "-o", str(folder / "report")], check=True, capture_output=True)
    settings_csv = (folder / "report/settings.csv").read_text()
    assert "Gymnasium FrozenLake-v1" in settings_csv and "reward>0" in settings_csv


def test_one_or_two_workers_a_kill_and_a_resume_give_the_same_store(navfi_bin, exported):
    folder, settings = exported
    campaign = gym_campaign(folder, settings, name="workers", repetitions=20, evaluation="golden = true\nmitigation = [\"none\", \"range-guard\"]")
    python_navfi("run", campaign, "--store", folder / "one.sqlite", "--quiet")
    python_navfi("run", campaign, "--store", folder / "two.sqlite", "--workers", 2, "--quiet")
    one = records(navfi_bin, folder / "one.sqlite")
    assert len(one) == 20 * 18
    assert one == records(navfi_bin, folder / "two.sqlite")
    assert all(r["metrics"]["golden"]["class"] == "masked" for r in one if r["point"] == "none")
    # kill -9 of a run part-way, then a resume: the same store.
    killed = folder / "killed.sqlite"
    process = subprocess.Popen([sys.executable, "-m", "navfi", "run", str(campaign), "--store", str(killed), "--quiet"])
    deadline = time.monotonic() + 60
    stored = 0
    while time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.05)
        try:
            with sqlite3.connect(f"file:{killed}?mode=ro", uri=True, timeout=1) as db:
                stored = db.execute("select count(*) from trials").fetchone()[0]
        except sqlite3.Error:
            continue
        if stored >= 20:
            break
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert 0 < stored < len(one), "killed part-way"
    python_navfi("run", campaign, "--store", killed, "--quiet")
    assert records(navfi_bin, killed) == one


def test_sharded_stores_merge_into_the_single_runs_store(navfi_bin, exported):
    folder, settings = exported
    campaign = gym_campaign(folder, settings, name="shards", repetitions=4)
    python_navfi("run", campaign, "--store", folder / "whole.sqlite", "--quiet")
    for k in range(2):
        python_navfi("run", campaign, "--store", folder / f"shard-{k}.sqlite", "--shard", f"{k}/2", "--quiet")
    subprocess.run([navfi_bin, "merge", str(folder / "merged.sqlite"), str(folder / "shard-0.sqlite"), str(folder / "shard-1.sqlite")], check=True, capture_output=True)
    assert records(navfi_bin, folder / "merged.sqlite") == records(navfi_bin, folder / "whole.sqlite")


@pytest.mark.parametrize(
    "system, expected",
    [
        ("", None),
        ("module = \"no_such_package_navfi\"", "system.module: cannot import `no_such_package_navfi`"),
        ("wrappers = [\"no_such_package_navfi.wrappers:Wrap\"]", "system.wrappers"),
        ("wrappers = [\"gymnasium.wrappers:NoSuchWrapper\"]", "has no `NoSuchWrapper`"),
    ],
)
def test_what_cannot_run_is_refused_with_exit_2_and_one_line(exported, system, expected):
    folder, settings = exported
    campaign = gym_campaign(folder, settings, name="refused", repetitions=1, system=system)
    if expected is None:
        # The campaign as it is runs; the refusals below change one thing of it.
        python_navfi("run", campaign, "--store", folder / "refused-ok.sqlite", "--quiet")
        return
    store = folder / "refused.sqlite"
    result = python_navfi("run", campaign, "--store", store, check=False)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], result.stderr
    assert not store.exists(), "nothing written"


def test_an_id_or_an_observation_or_actions_the_model_cannot_take_are_refused(navfi_bin, exported):
    folder, settings = exported
    cases = [
        (("FrozenLake-v1", "NoSuchEnv-v9"), "system.id: `NoSuchEnv-v9` is not a registered Gymnasium environment"),
        (("observation = { one_hot = true }", "observation = {}"), "Discrete(25) observation gives 1 value(s)"),
        (("FrozenLake-v1", "CartPole-v1"), "the policy's input"),
        (("action = \"argmax\"\naction_map = [3, 1, 0, 2]", "action = \"clip\""), "system.action: clip takes a Box action space"),
    ]
    for (old, new), expected in cases:
        path = gym_campaign(folder, settings, name="bad", repetitions=1)
        text = path.read_text().replace(old, new)
        if "CartPole" in new:
            text = text.replace("kwargs = ", "# kwargs = ").replace("observation = { one_hot = true }", "")
        path.write_text(text)
        result = python_navfi("run", path, "--store", folder / "bad.sqlite", check=False)
        assert result.returncode == 2, (new, result.stderr)
        assert expected in result.stderr and len(result.stderr.strip().splitlines()) == 1, (new, result.stderr)
        assert not (folder / "bad.sqlite").exists()
    # The binary says what to type; plan works on the file.
    path = gym_campaign(folder, settings, name="binary", repetitions=1)
    result = subprocess.run([navfi_bin, "run", str(path)], capture_output=True, text=True, cwd=folder)
    assert result.returncode == 2 and f"python -m navfi run {path}" in result.stderr, result.stderr
    planned = subprocess.run([navfi_bin, "plan", str(path)], capture_output=True, text=True, check=True)
    assert "9 points" in planned.stdout and "python -m navfi run" in planned.stdout
    # Slurm: the binary cannot time Python's trials, so --time is asked for; given, each
    # array task runs the Python driver on its shard.
    jobs = folder / "binary-slurm"
    untimed = subprocess.run([navfi_bin, "slurm", str(path), "--shards", "2", "--dir", str(jobs)], capture_output=True, text=True)
    assert untimed.returncode == 2 and "give --time" in untimed.stderr, untimed.stderr
    timed = subprocess.run([navfi_bin, "slurm", str(path), "--shards", "2", "--dir", str(jobs), "--time", "00:30:00"], capture_output=True, text=True)
    assert timed.returncode == 0, timed.stderr
    script = (jobs / "array.sh").read_text()
    assert '-m navfi run' in script and "--shard" in script and "00:30:00" in script, script


def test_the_shipped_minigrid_campaign_runs_and_its_policy_solves_doorkey(navfi_bin, tmp_path):
    """campaigns/gym-minigrid-doorkey.toml at 2 repetitions: the committed DQN opens the door
    and reaches the goal in every fault-free episode, and the strongest faults break it."""
    campaign = ROOT / "campaigns/gym-minigrid-doorkey.toml"
    store = tmp_path / "doorkey.sqlite"
    python_navfi("run", campaign, "--store", store, "--repetitions", 2, "--workers", 2, "--quiet")
    stored = records(navfi_bin, store)
    assert len(stored) == 58 * 2
    fault_free = [r for r in stored if r["point"] == "none"]
    assert all(r["metrics"]["success_rate"] == 1.0 and r["metrics"]["golden"]["class"] == "masked" for r in fault_free)
    assert all(0 < r["metrics"]["mean_return"] < 1 for r in fault_free), "MiniGrid pays less than 1 for a goal reached late"
    strongest = [r for r in stored if "ber=0.05" in r["point"] and "stuck1" in r["point"]]
    assert any(r["metrics"]["success_rate"] < 1.0 for r in strongest), "stuck-at-1 at BER 5% breaks the policy"


def test_declared_info_metrics_are_summarised_as_point_columns(exported):
    """FrozenLake's info["prob"] (the transition's probability: 1 when not slippery) is
    recorded every episode and read back by navfi.Store.points() as `info:prob`."""
    import navfi

    folder, settings = exported
    campaign = gym_campaign(folder, settings, name="info", repetitions=2, system='metrics = ["info:prob"]')
    python_navfi("run", campaign, "--store", folder / "info.sqlite", "--quiet")
    # navfi.plan and navfi.run (native campaigns) say where such a campaign runs.
    planned = navfi.plan(str(campaign))
    assert planned["trials"] == 18 and planned["estimated_seconds"] is None
    assert planned["run_with"] == f"python -m navfi run {campaign}"
    with pytest.raises(ValueError, match="python -m navfi run"):
        navfi.run(str(campaign), store=str(folder / "refused-native.sqlite"))
    assert not (folder / "refused-native.sqlite").exists()
    points = navfi.Store(str(folder / "info.sqlite")).points(frame=False)
    assert len(points) == 9
    assert (points["info:prob"] == 1.0).all() and (points["info:prob_low"] <= 1.0).all()
