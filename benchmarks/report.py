"""``summary.md`` and plots from ``results.csv``, in the layout of the paper's Tables 1 and 2.

As the paper does (Sec. 5, "Average runtime"), the runtime of an unsolved run counts as the
time limit, and runtimes are given as mean ± standard deviation (population std, as numpy);
the paper's own figure sits beside ours, with the ratio of the means (paper / ours).
"""

from __future__ import annotations

import datetime as dt
import math
import statistics
from collections import defaultdict
from pathlib import Path

from dtapp.formats.atomic import write_text_atomic

from .harness import Row
from .spec import Experiment, PaperFigure


def _runtime(row: Row) -> float:
    """Seconds to the first conflict-free plan (the whole run where that is not recorded)."""
    limit = float(row["time_limit"]) if row["time_limit"] not in ("", None) else math.nan
    if row["solved"] != "true" or row["runtime_s"] in ("", None):
        return limit
    if row.get("solved_s") not in ("", None):
        return float(row["solved_s"])
    return float(row["runtime_s"])


def _flowtime_ratios(rows: list[Row], column: str) -> list[float]:
    """``column`` over the lower bound, for the rows that have both."""
    return [
        float(r[column]) / float(r["lower_bound"])
        for r in rows
        if r.get(column) not in ("", None)
        and r["lower_bound"] not in ("", None)
        and float(r["lower_bound"]) > 0
    ]


def _mean_std(values: list[float]) -> tuple[float, float]:
    if not values:
        return math.nan, math.nan
    return statistics.fmean(values), statistics.pstdev(values)


def _fmt(x: float, digits: int = 2) -> str:
    return "-" if math.isnan(x) else f"{x:.{digits}f}"


def _group_key(row: Row) -> tuple[int, str]:
    return int(row["nfz"]), str(row["density"])


def _paper_for(
    paper: tuple[PaperFigure, ...], variant: str, agents: int, nfz: int, density: str
) -> PaperFigure | None:
    for fig in paper:
        if variant not in fig.variants or fig.agents != agents or fig.nfz != nfz:
            continue
        if fig.density is not None and density and float(density) != fig.density:
            continue
        return fig
    return None


def summarize(experiment: Experiment, rows: list[Row], out: Path) -> str:
    """Write ``out/summary.md`` and the plots; returns the markdown."""
    rows = [r for r in rows if r["experiment"] == experiment.name]
    labels = {v.name: v.label for v in experiment.variants}
    order = [v.name for v in experiment.variants]
    machines = sorted({str(r["machine"]) for r in rows})
    lines = [
        f"# {experiment.title}",
        "",
        experiment.description,
        "",
        f"- Date: {dt.date.today().isoformat()}; machine: {'; '.join(machines) or '-'}",
        f"- Runs: {len(rows)}; instances per cell: up to {experiment.seeds} seeds; "
        f"generator `{experiment.generator}` {experiment.options or ''}",
        "- Runtime: seconds to the first conflict-free plan, mean ± std over the cell's runs, "
        "the time limit counted for unsolved runs (as the paper); flowtime ratio: median of "
        "flowtime / lower bound over solved runs, for the returned plan (and, where a "
        "variant improves flowtime after its first conflict-free plan, that plan's in "
        "brackets); ratio: the paper's mean runtime / ours.",
        "- Every plan was re-checked with `dtapp.validate`; a run is solved only if the "
        "solver said `solved` and the validator agreed.",
        "",
    ]
    if experiment.paper_reading:
        lines += ["## The paper's reading of its figure", "", experiment.paper_reading, ""]
    skipped = [r for r in rows if r["status"] == "skipped"]
    if skipped:
        lines[7:7] = [
            f"- {len(skipped)} runs were skipped (`--stop-unsolved`): their variant solved no "
            "run of a smaller fleet with the same NFZs and density. They count as unsolved "
            "at the time limit."
        ]
    groups: dict[tuple[int, str], list[Row]] = defaultdict(list)
    for r in rows:
        groups[_group_key(r)].append(r)
    for (nfz, density), members in sorted(groups.items()):
        head = f"## NFZ {nfz}" + (f", obstacle density {density}" if density else "")
        lines += [
            head,
            "",
            "| variant | N | runs | success % | runtime (s) | flowtime ratio | peak RSS (MiB) "
            "| paper success % | paper runtime (s) | ratio |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        cells: dict[tuple[str, int], list[Row]] = defaultdict(list)
        for r in members:
            cells[(str(r["variant"]), int(r["agents"]))].append(r)
        for n in sorted({a for _, a in cells}):
            for name in order:
                cell = cells.get((name, n))
                if not cell:
                    continue
                lines.append(_table_row(experiment, cell, labels[name], name, n, nfz, density))
        lines.append("")
        _plot(out, experiment, nfz, density, cells, labels, order)
    failures = [r for r in rows if r["reason"] and r["status"] != "skipped"]
    if failures:
        lines += ["## Runs with a reason recorded", ""]
        lines += [
            f"- {r['variant']} N={r['agents']} nfz={r['nfz']} seed={r['seed']}: {r['reason']}"
            for r in failures[:50]
        ]
        lines.append("")
    text = "\n".join(lines)
    write_text_atomic(out / "summary.md", text)
    return text


def _table_row(
    experiment: Experiment, cell: list[Row], label: str, name: str, n: int, nfz: int, density: str
) -> str:
    solved = [r for r in cell if r["solved"] == "true"]
    success = 100.0 * len(solved) / len(cell)
    mean, std = _mean_std([_runtime(r) for r in cell])
    ratios = _flowtime_ratios(solved, "flowtime")
    ratio = statistics.median(ratios) if ratios else math.nan
    at_first = _flowtime_ratios(solved, "flowtime_solved")
    flow = _fmt(ratio, 4)
    if at_first and len(at_first) == len(ratios) and statistics.median(at_first) != ratio:
        flow += f" ({statistics.median(at_first):.4f})"
    rss = max(
        (float(r["peak_rss_mb"]) for r in cell if r["peak_rss_mb"] not in ("", None)),
        default=math.nan,
    )
    fig = _paper_for(experiment.paper, name, n, nfz, density)
    paper_s = paper_r = speed = "-"
    if fig is not None:
        paper_s = f"{fig.success:.0f}"
        paper_r = f"{fig.runtime_mean:.2f} ± {fig.runtime_std:.2f}"
        speed = f"{fig.runtime_mean / mean:.1f}x" if mean > 0 else "-"
    return (
        f"| {label} | {n} | {len(cell)} | {success:.0f} | {_fmt(mean)} ± {_fmt(std)} | "
        f"{flow} | {_fmt(rss, 0)} | {paper_s} | {paper_r} | {speed} |"
    )


def _plot(
    out: Path,
    experiment: Experiment,
    nfz: int,
    density: str,
    cells: dict[tuple[str, int], list[Row]],
    labels: dict[str, str],
    order: list[str],
) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_s, ax_t) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for name in order:
        sizes = sorted(n for v, n in cells if v == name)
        if not sizes:
            continue
        success = [
            100.0 * sum(r["solved"] == "true" for r in cells[(name, n)]) / len(cells[(name, n)])
            for n in sizes
        ]
        means = [_mean_std([_runtime(r) for r in cells[(name, n)]]) for n in sizes]
        ax_s.plot(sizes, success, marker="o", label=labels[name])
        ax_t.errorbar(
            sizes, [m for m, _ in means], yerr=[s for _, s in means], marker="o", capsize=3,
            label=labels[name],
        )  # fmt: skip
    for ax in (ax_s, ax_t):
        ax.set_xlabel("UAVs")
        ax.grid(True, alpha=0.3)
    if len({n for _, n in cells}) > 2:
        ax_s.set_xscale("log")
        ax_t.set_xscale("log")
    ax_s.set_ylabel("success (%)")
    ax_s.set_ylim(-5, 105)
    ax_t.set_ylabel("runtime (s, limit for unsolved)")
    ax_t.set_yscale("log")
    ax_t.legend(fontsize=8)
    where = f"NFZ {nfz}" + (f", density {density}" if density else "")
    fig.suptitle(f"{experiment.name}: {where}")
    name = f"{experiment.name}-nfz{nfz}" + (f"-d{density}" if density else "") + ".png"
    path = out / name
    tmp = out / f".{name}.tmp.png"
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path
