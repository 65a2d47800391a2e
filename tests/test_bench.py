"""The benchmark harness end to end: CSV, summary, plots; Dask; resume; crashes and time-outs."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from dtapp.benchmarks import harness
from dtapp.benchmarks.harness import read_results, run_experiment
from dtapp.benchmarks.report import summarize
from dtapp.benchmarks.spec import SpecError, builtin_names, load, parse, shared_variants
from dtapp.cli import main

TINY = """
name = "tiny"
title = "Tiny"
generator = "mcs"
agents = [10]
seeds = 2
time_limit = 60.0
variants = ["dtapp-iicr", "pp"]

[[paper]]
variants = ["dtapp-iicr"]
agents = 10
success = 100.0
runtime = [1.31, 0.57]
"""


def tiny_file(tmp_path: Path, text: str = TINY) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(text, encoding="utf-8")
    return path


def rows_of(out: Path) -> list[dict[str, str]]:
    with (out / "results.csv").open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_cli_runs_a_tiny_experiment_into_csv_summary_and_plot(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main(["bench", str(tiny_file(tmp_path)), "--out", str(out), "--quiet"]) == 0
    rows = rows_of(out)
    assert [(r["variant"], r["seed"]) for r in rows] == [
        ("dtapp-iicr", "1"),
        ("dtapp-iicr", "2"),
        ("pp", "1"),
        ("pp", "2"),
    ]
    for r in rows:
        assert r["validated"] == "true" and r["solved"] == "true", r
        assert float(r["runtime_s"]) > 0 and float(r["peak_rss_mb"]) > 10
        assert float(r["flowtime"]) >= float(r["lower_bound"]) > 0
        assert r["machine"] and r["agents"] == "10" and r["density"] == "0.05"
    summary = (out / "summary.md").read_text()
    assert "| DTAPP-IICR | 10 | 2 | 100 |" in summary and "| PP | 10 | 2 | 100 |" in summary
    assert "1.31 ± 0.57" in summary  # the paper's figure beside ours
    png = out / "tiny-nfz0-d0.05.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000


def test_rerun_skips_finished_rows_and_redoes_a_missing_one(tmp_path: Path) -> None:
    experiment = parse(TINY, "tiny.toml").narrowed(variants=["dtapp-iicr"])
    out = tmp_path / "out"
    run_experiment(experiment, out)
    first = rows_of(out)
    starts: list[tuple[int, int]] = []
    run_experiment(experiment, out, on_start=lambda todo, done: starts.append((todo, done)))
    assert starts == [(0, 2)] and rows_of(out) == first
    # drop seed 2's row: only that run is redone
    kept = [r for r in first if r["seed"] == "1"]
    harness.write_results(out / "results.csv", kept)
    run_experiment(experiment, out, on_start=lambda todo, done: starts.append((todo, done)))
    assert starts[-1] == (1, 1)
    assert [r["seed"] for r in rows_of(out)] == ["1", "2"]


def test_runs_on_a_dask_cluster(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    experiment = parse(TINY, "tiny.toml").narrowed(variants=["dtapp-iicr"])
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        rows = run_experiment(experiment, tmp_path / "out", scheduler=cluster.scheduler_address)
    assert sorted(r["seed"] for r in rows) == [1, 2]
    assert all(r["solved"] == "true" and r["validated"] == "true" for r in rows)
    assert len(rows_of(tmp_path / "out")) == 2


def test_unreachable_scheduler_is_one_clear_error(tmp_path: Path) -> None:
    experiment = parse(TINY, "tiny.toml").narrowed(variants=["dtapp-iicr"])
    with pytest.raises(ConnectionError, match="--scheduler"):
        run_experiment(experiment, tmp_path / "out", scheduler="tcp://127.0.0.1:9")


def test_a_crash_and_a_time_out_are_recorded_as_unsolved(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    text = TINY.replace('variants = ["dtapp-iicr", "pp"]', 'variants = ["broken"]')
    text += '\n[define.broken]\nplanner = "no-such-planner"\n'
    experiment = parse(text, "tiny.toml").narrowed(seeds=1)
    rows = run_experiment(experiment, tmp_path / "crash")
    assert rows[0]["solved"] == "false" and rows[0]["status"] == "crashed"
    assert "no-such-planner" in rows[0]["reason"]
    monkeypatch.setattr(harness, "GRACE_S", 0.0)
    slow = parse(TINY, "tiny.toml").narrowed(seeds=1, variants=["pp"], time_limit=0.05)
    rows = run_experiment(slow, tmp_path / "slow")
    assert rows[0]["solved"] == "false" and rows[0]["status"] == "timeout"
    assert "killed after" in rows[0]["reason"]
    summary = summarize(slow, read_results(tmp_path / "slow" / "results.csv"), tmp_path / "slow")
    assert "killed after" in summary and "| 0 | 0.05 ± 0.00 |" in summary


def test_stop_unsolved_skips_the_larger_fleets_of_a_variant_that_solved_nothing(
    tmp_path: Path,
) -> None:
    text = TINY.replace("agents = [10]", "agents = [10, 12, 14]")
    text = text.replace('variants = ["dtapp-iicr", "pp"]', 'variants = ["broken", "dtapp-iicr"]')
    text += '\n[define.broken]\nplanner = "no-such-planner"\n'
    experiment = parse(text, "tiny.toml").narrowed(seeds=1)
    rows = run_experiment(experiment, tmp_path / "out", stop_unsolved=True)
    status = {(r["variant"], int(r["agents"])): r["status"] for r in rows}
    assert status[("broken", 10)] == "crashed"
    assert status[("broken", 12)] == status[("broken", 14)] == "skipped"
    assert all(status[("dtapp-iicr", n)] == "solved" for n in (10, 12, 14))
    skipped = [r for r in rows if r["status"] == "skipped"]
    assert all("no run of 10 UAVs solved" in r["reason"] for r in skipped)
    summary = summarize(experiment, read_results(tmp_path / "out" / "results.csv"), tmp_path)
    assert "2 runs were skipped" in summary
    # without the option every run is made
    rows = run_experiment(experiment, tmp_path / "all")
    assert sum(r["status"] == "crashed" for r in rows) == 3


def test_builtin_experiments_load_with_the_papers_figures() -> None:
    names = builtin_names()
    assert {"exp1", "exp2", "exp3", "exp4", "paper-faithful", "pruning"} <= set(names)
    for name in names:
        assert load(name).tasks()
    exp1 = load("exp1")
    assert exp1.agents == (10, 50, 100) and exp1.seeds == 20 and exp1.time_limit == 300
    assert len(exp1.paper) == 12
    exp3 = load("exp3")
    assert exp3.limit_for(1000) == 900 and exp3.limit_for(100) == 500
    exp2 = load("exp2")
    assert {"cbs", "ecbs", "dtapp-iicr", "pp"} <= {v.name for v in exp2.variants}
    for name in ("exp2", "exp3", "exp4"):  # the paper's own reading of its figure
        assert "DTAPP-IICR" in load(name).paper_reading
    faithful = next(v for v in exp1.variants if v.name == "paper-faithful")
    config = faithful.config(300.0, 1)
    assert (config.pruning, config.heuristic, config.max_traffic_wait, config.acceptance) == (
        "directional-paper",
        "euclidean",
        120.0,
        "all-planned",
    )


def test_a_variant_with_a_base_changes_only_its_own_options() -> None:
    text = TINY + '\n[define.a]\nbase = "paper-faithful"\npruning = "none"\n'
    text += '\n[define.b]\nbase = "a"\nheuristic = "octile"\n'
    pool = {
        v.name: v
        for v in parse(
            text.replace('variants = ["dtapp-iicr", "pp"]', 'variants = ["a", "b"]'), "t"
        ).variants
    }
    faithful = shared_variants()["paper-faithful"].values
    assert pool["a"].values == {**faithful, "pruning": "none"}
    assert pool["b"].values == {**faithful, "pruning": "none", "heuristic": "octile"}
    for name, variant in shared_variants().items():
        if name.startswith("paper-faithful+"):
            changed = {k for k, v in variant.values.items() if faithful.get(k) != v}
            assert len(changed) == 1, name


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (TINY.replace('generator = "mcs"', 'generator = "moon"'), "generator"),
        (TINY.replace('"pp"]', '"nope"]'), "unknown variant 'nope'"),
        (TINY.replace("seeds = 2", 'seeds = "2"'), "seeds: must be an integer"),
        (TINY + '\n[define.x]\nprunning = "none"\n', "define.x.prunning: not a plan option"),
        (TINY + '\n[define.x]\nbase = "nope"\n', "define.x.base: unknown variant 'nope'"),
        (TINY.replace("agents = [10]", "agents = 10"), "agents: must be a list"),
        ("name = ", "not valid TOML"),
    ],
)
def test_bad_experiment_files_get_one_line_naming_the_key(text: str, message: str) -> None:
    with pytest.raises(SpecError, match=message) as caught:
        parse(text, "tiny.toml")
    assert "\n" not in str(caught.value) and str(caught.value).startswith("tiny.toml")


def test_cli_rejects_bad_flags_without_a_traceback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["bench", "exp1", "--variants", "nope", "--out", str(tmp_path)]) == 2
    assert "--variants: 'nope'" in capsys.readouterr().err
    assert main(["bench", "no-such-file.toml", "--out", str(tmp_path)]) == 2
    assert "EXPERIMENT" in capsys.readouterr().err
    assert main(["bench", "exp1", "--agents", "ten", "--out", str(tmp_path)]) == 2
