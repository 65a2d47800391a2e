"""The ``dtapp`` command line, run as a user runs it: exit codes, one-line errors, clean stdout."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from tests import builders as b


def dtapp(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, DTAPP_DISABLE_PLUGIN_AUTOLOAD="1")
    return subprocess.run(
        [sys.executable, "-m", "dtapp.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=300,
        check=False,
    )


def write(path: Path, data: Any) -> Path:
    path.write_text(json.dumps(data))
    return path


@pytest.fixture
def files(tmp_path: Path) -> tuple[Path, Path]:
    s = b.scenario()
    sol = b.solution([b.path("u0", b.roundtrip_rows((1, 1, 0), (5, 1, 0), 1.0, 2.0))])
    return write(tmp_path / "s.json", s), write(tmp_path / "p.json", sol)


def test_validate_valid_plan(files: tuple[Path, Path]) -> None:
    r = dtapp("validate", str(files[0]), str(files[1]))
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("valid: 1/1 UAVs planned, 0 conflicting pairs")
    assert r.stderr == ""  # Taichi's banners and logs stay silent


def test_validate_json_stdout_is_pure_json(files: tuple[Path, Path]) -> None:
    r = dtapp("validate", str(files[0]), str(files[1]), "--json", "--checker", "numpy-reference")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["valid"] is True and report["conflicts"] == 0
    assert report["flowtime"] == pytest.approx(10.0)


def test_validate_invalid_plan_lists_each_violation(tmp_path: Path) -> None:
    s = b.scenario([b.uav(), b.uav("u1", hub=(5, 1, 0), delivery=(1, 1, 0))])
    sol = b.solution(
        [
            b.path("u0", b.roundtrip_rows((1, 1, 0), (5, 1, 0), 1.0, 2.0)),
            b.path("u1", b.roundtrip_rows((5, 1, 0), (1, 1, 0), 1.0, 2.0)),
        ]
    )
    r = dtapp("validate", str(write(tmp_path / "s.json", s)), str(write(tmp_path / "p.json", sol)))
    assert r.returncode == 1
    first = r.stdout.splitlines()[0]
    assert first.startswith("separation: u0,u1: t=") and "voxel=[" in first
    assert "INVALID (1 violations)" in r.stdout


@pytest.mark.parametrize(
    ("scenario_text", "solution_text", "message"),
    [
        ('{"format": ', None, "line 1 column 12: not valid JSON"),
        (None, "[1, 2", "line 1 column 6: not valid JSON"),
        (json.dumps(b.scenario([b.uav(speed=-1)])), None, "uavs[0].speed: must be > 0, got -1"),
        (
            None,
            json.dumps({"format": "other", "status": "solved", "paths": []}),
            "format: must be 'dtapp-solution/1'",
        ),
        (
            None,
            json.dumps({"format": "dtapp-solution/1", "status": "solved", "paths": [[]]}),
            "paths[0]: must be an object",
        ),
    ],
)
def test_unreadable_input_exits_2_with_one_line(
    tmp_path: Path,
    files: tuple[Path, Path],
    scenario_text: str | None,
    solution_text: str | None,
    message: str,
) -> None:
    s, sol = files
    if scenario_text is not None:
        s.write_text(scenario_text)
    if solution_text is not None:
        sol.write_text(solution_text)
    r = dtapp("validate", str(s), str(sol))
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_missing_file_exits_2(tmp_path: Path, files: tuple[Path, Path]) -> None:
    r = dtapp("validate", str(tmp_path / "nope.json"), str(files[1]))
    assert r.returncode == 2 and "nope.json: cannot read" in r.stderr


def test_bad_flag_is_one_line(files: tuple[Path, Path]) -> None:
    r = dtapp("plan", str(files[0]), "-o", "x.json", "--time-limit", "-5")
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1
    assert "--time-limit" in r.stderr


def test_plan_writes_a_valid_plan(tmp_path: Path, files: tuple[Path, Path]) -> None:
    out = tmp_path / "plan.json"
    r = dtapp("plan", str(files[0]), "-o", str(out), "--seed", "3", "--quiet")
    assert r.returncode == 0, r.stderr
    assert r.stderr == "" and r.stdout == ""
    check = dtapp("validate", str(files[0]), str(out))
    assert check.returncode == 0, check.stdout
    plan = json.loads(out.read_text())
    assert plan["status"] == "solved" and plan["stats"]["conflicts"] == 0
    for key in ("runtime_s", "compile_s", "iterations", "conflicts_history", "flowtime",
                "lower_bound", "takeoff_delay", "expansions"):  # fmt: skip
        assert key in plan["stats"], key


def test_plan_improve_reports_the_first_conflict_free_plan(tmp_path: Path) -> None:
    from tests.test_improve import transit_over_a_handover_data

    scenario = tmp_path / "s.json"
    scenario.write_text(json.dumps(transit_over_a_handover_data()))
    out = tmp_path / "plan.json"
    r = dtapp("plan", str(scenario), "-o", str(out), "--improve", "5")
    assert r.returncode == 0, r.stderr
    assert "improvement iterations kept" in r.stderr.strip().splitlines()[-1]
    assert dtapp("validate", str(scenario), str(out)).returncode == 0
    stats = json.loads(out.read_text())["stats"]
    assert stats["improvements"] >= 1 and stats["flowtime"] < stats["flowtime_solved"]
    assert stats["solved_s"] <= stats["runtime_s"] and stats["flowtime_history"]
    bad = dtapp("plan", str(scenario), "-o", str(out), "--improve", "-1")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "--improve" in bad.stderr


def test_plan_bad_input_writes_nothing(tmp_path: Path, files: tuple[Path, Path]) -> None:
    out = tmp_path / "plan.json"
    files[0].write_text(json.dumps(b.scenario([b.uav(radius=0)])))
    r = dtapp("plan", str(files[0]), "-o", str(out))
    assert r.returncode == 2 and "uavs[0].radius: must be > 0" in r.stderr
    assert not out.exists()
    files[0].write_text(json.dumps(b.scenario()))
    r = dtapp("plan", str(files[0]), "-o", str(out), "--planner", "astar")
    assert r.returncode == 2 and "--planner: unknown planner 'astar'" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()
    for flag, value in (("--heuristic-weight", "0.5"), ("--max-traffic-wait", "-1")):
        r = dtapp("plan", str(files[0]), "-o", str(out), flag, value)
        assert r.returncode == 2 and f"{flag}: must be >= " in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()


def test_plan_interrupted_writes_the_best_plan(tmp_path: Path) -> None:
    import signal
    import time

    # 40 UAVs on one hub, and a pair whose handovers clash, planned anyway: the repair can
    # never finish, so the run is still going when it is interrupted
    uavs = [
        b.uav(f"u{k}", hub=(1, 1, 0), delivery=(2 + k % 6, 8, 1 + k % 2), t_init=1.0 + k % 3)
        for k in range(40)
    ]
    uavs += [
        b.uav("c1", hub=(5, 5, 0), delivery=(5, 5, 1), radius=1.0, wait=300.0, deadline=3.0),
        b.uav("c2", hub=(0, 5, 1), delivery=(5, 5, 2), t_init=2.0, radius=1.0, deadline=30.0),
    ]
    scenario = write(tmp_path / "s.json", b.scenario(uavs, shape=(10, 10, 3), safety_buffer=0.3))
    out = tmp_path / "plan.json"
    env = dict(os.environ, DTAPP_DISABLE_PLUGIN_AUTOLOAD="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "dtapp.cli", "plan", str(scenario), "-o", str(out),
         "--planner", "sfipp-st-reference", "--handover-clashes", "plan", "--quiet"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    time.sleep(6.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    plan = json.loads(out.read_text())
    assert plan["stats"]["interrupted"] is True
    check = dtapp("validate", str(scenario), str(out), "--json")
    report = json.loads(check.stdout)
    assert not any(v["rule"] == "claims" for v in report["violations"]), report["violations"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_generate_is_byte_identical_whatever_the_output_name(tmp_path: Path) -> None:
    a = tmp_path / "a.json"
    c = tmp_path / "sub" / "c.json"
    c.parent.mkdir()
    for out in (a, c):
        r = dtapp("generate", "mcs", "--agents", "20", "--nfz", "2", "--seed", "5", "-o", str(out))
        assert r.returncode == 0, r.stderr
    assert a.read_bytes() == c.read_bytes()
    r = dtapp("generate", "mcs", "--agents", "20", "--nfz", "2", "--seed", "5", "-o", "-")
    assert r.stdout.encode() == a.read_bytes()
    assert json.loads(a.read_text())["format"] == "dtapp-scenario/1"


def test_generate_bad_value_names_the_flag(tmp_path: Path) -> None:
    r = dtapp("generate", "mcs", "--agents", "-3", "-o", str(tmp_path / "x.json"))
    assert r.returncode == 2 and "--agents" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.json").exists()


def test_plugins_lists_every_kind() -> None:
    r = dtapp("plugins")
    assert r.returncode == 0, r.stderr
    for kind in (
        "solver:",
        "planner:",
        "pruning:",
        "neighbourhood:",
        "conflict-checker:",
        "generator:",
    ):
        assert kind in r.stdout
    assert "taichi" in r.stdout and "numpy-reference" in r.stdout
    assert "mcs" in r.stdout and "city" in r.stdout


def test_help_does_not_start_taichi() -> None:
    r = dtapp("--help")
    assert r.returncode == 0 and "validate" in r.stdout
    assert "Taichi" not in r.stdout + r.stderr


def test_written_files_get_the_usual_mode(tmp_path: Path) -> None:
    from dtapp.formats.atomic import write_text_atomic

    target = tmp_path / "out.json"
    write_text_atomic(target, "{}")
    mask = os.umask(0)
    os.umask(mask)
    assert target.read_text() == "{}"
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask  # not the temp file's 0o600


def test_plan_check_validates_the_written_plan(tmp_path: Path, files: tuple[Path, Path]) -> None:
    out = tmp_path / "plan.json"
    r = dtapp("plan", str(files[0]), "-o", str(out), "--check", "--quiet")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("valid: 1/1 UAVs planned, 0 conflicting pairs")


def test_validate_example_checks_a_plan_of_the_built_in_example(tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    r = dtapp("plan", "--example", "mcs-10", "-o", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    r = dtapp("validate", "--example", "mcs-10", str(out))
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("valid: 10/10 UAVs planned")
    # the same plan checked against another scenario breaks the rules: exit 1
    wrong = dtapp("validate", "--example", "mcs-100", str(out))
    assert wrong.returncode == 1 and "INVALID" in wrong.stdout


def test_validate_needs_two_files_without_example(files: tuple[Path, Path]) -> None:
    r = dtapp("validate", str(files[1]))
    assert r.returncode == 2
    assert r.stderr.strip() == "dtapp: error: validate: give a scenario file and a solution file"
    r = dtapp("validate", "--example", "mcs-10", str(files[0]), str(files[1]))
    assert r.returncode == 2 and "give the solution file alone" in r.stderr
