"""Tables, CSV, Markdown and figures of a benchmark run, from the per-episode results as pandas
DataFrames: :func:`episode_frame` (one row per episode, also what :func:`benchmarks.load_results`
returns), :func:`summarize` (mean, std and count per condition: a ``groupby``) and the Markdown
and terminal tables written from the summary frame."""

from __future__ import annotations

import math
import os
import platform
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .episode_metrics import COMPUTE_COLUMNS, REGIONS

SPEC_COLUMNS = (
    "experiment",
    "condition",
    "seed",
    "scenario",
    "predictor",
    "k_sigma",
    "eta_d",
    "jacobians",
    "entities",
    "zeta",
    "duration",
    "people",
    "method",
    "perception",
)
#: Columns of an episode row that are neither configuration nor a metric.
_NOT_METRICS = ("status", "error", "key", "d_safe", "stop_reasons")
#: Speed-aware safety columns every table shows (benchmarks/episode_metrics.py).
SPEED_COLUMNS = ("time_inside_moving_any", "moving_contact_steps", "closing_speed_max_inside")
#: Forecast error columns (rows with a predictor), in their own table.
FORECAST_COLUMNS = ("forecast_ade", "forecast_err_0.5s", "forecast_err_1s", "forecast_fde", "forecast_coverage")
REGION_COLOURS = {"arms": "tab:blue", "torso": "tab:orange", "head": "tab:red"}


def episode_row(r: Mapping[str, Any]) -> dict[str, Any]:
    """One episode result as a flat row: its configuration, status, error and metrics."""
    s = r["spec"]
    row: dict[str, Any] = {k: s.get(k) for k in SPEC_COLUMNS}
    row["entities"] = "+".join(s["entities"])
    row["people"] = s.get("people", "scripted")
    row["method"] = s.get("method", "vfi")
    perception = s.get("perception")
    row["perception"] = (
        "" if perception is None
        else "calibrated" + "".join(f" {k}={v}" for k, v in sorted(perception.items()) if k != "calibration")
    )
    d = r.get("d_safe") or s.get("d_safe") or {}
    row["d_safe"] = "/".join(f"{d.get(k, 0):g}" for k in REGIONS)
    row["status"] = r["status"]
    row["error"] = r.get("error", "")
    row["wall_s"] = round(float(r.get("wall_s", 0.0)), 3)
    row.update(r.get("metrics", {}))
    row["key"] = r["key"]
    return row


def episode_frame(results: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """One row per episode (:func:`episode_row`); the columns in first-seen order. The values keep
    their Python types (``object`` columns), so the CSV and the summary see exactly what the
    episodes stored; a metric an episode lacks is NaN."""
    return pd.DataFrame([episode_row(r) for r in results], dtype=object)


def metric_columns(frame: pd.DataFrame) -> list[str]:
    """The metric columns of an episode frame (neither configuration nor bookkeeping)."""
    return [c for c in frame.columns if c not in SPEC_COLUMNS and c not in _NOT_METRICS]


def write_csv(path: Path, frame: pd.DataFrame) -> None:
    """``frame`` as CSV, atomically: floats to 9 decimals (``repr``), NaN and None empty."""
    tmp = path.with_suffix(path.suffix + f".tmp{os.getpid()}")
    frame.map(_csv_value).to_csv(tmp, index=False, lineterminator="\r\n")
    os.replace(tmp, path)


def _csv_value(v: Any) -> Any:
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(round(v, 9))
    return "" if v is None else v


def _numbers(values: pd.Series) -> np.ndarray:
    """The finite numbers (bools count) of an object column; text and missing values dropped."""
    vals = np.array([float(v) for v in values if isinstance(v, (int, float))], dtype=float)
    return vals[np.isfinite(vals)]


def summarize(frame: pd.DataFrame, columns: Sequence[str]) -> pd.DataFrame:
    """Per (experiment, condition), in first-seen order: ``n`` ok and ``failed`` episodes, and the
    mean, std (ddof 1; 0 for one value) and count of each of ``columns`` over the ok episodes."""
    out = []
    for (exp, cond), members in frame.groupby(["experiment", "condition"], sort=False):
        ok = members[members["status"] == "ok"]
        s: dict[str, Any] = {"experiment": exp, "condition": cond, "n": len(ok), "failed": len(members) - len(ok)}
        for c in columns:
            vals = _numbers(ok[c]) if c in ok else np.zeros(0)
            s[f"{c}_mean"] = float(vals.mean()) if len(vals) else float("nan")
            s[f"{c}_std"] = (
                float(vals.std(ddof=1)) if len(vals) > 1 else (0.0 if len(vals) else float("nan"))
            )
            s[f"{c}_n"] = len(vals)
        out.append(s)
    return pd.DataFrame(out, dtype=object)


def _fmt(mean: float, std: float) -> str:
    if not np.isfinite(mean):
        return "-"
    digits = 3 if abs(mean) < 10 else 1
    return (
        f"{mean:.{digits}f} ± {std:.{digits}f}"
        if np.isfinite(std) and std > 0
        else f"{mean:.{digits}f}"
    )


def cells(summary: pd.DataFrame, columns: Sequence[str]) -> pd.DataFrame:
    """The summary as table cells: condition, n (and failed), ``mean ± std`` of each column."""
    n = [f"{k}" + (f" ({f} failed)" if f else "") for k, f in zip(summary["n"], summary["failed"], strict=True)]
    body = {"condition": list(summary["condition"]), "n": n}
    for c in columns:
        body[c] = [_fmt(m, s) for m, s in zip(summary[f"{c}_mean"], summary[f"{c}_std"], strict=True)]
    return pd.DataFrame(body, columns=["condition", "n", *columns])


def markdown_table(frame: pd.DataFrame) -> str:
    """A frame of strings as a GitHub Markdown table."""
    lines = ["| " + " | ".join(map(str, frame.columns)) + " |", "|" + "|".join("---" for _ in frame.columns) + "|"]
    lines += ["| " + " | ".join(map(str, row)) + " |" for row in frame.itertuples(index=False)]
    return "\n".join(lines)


def text_table(frame: pd.DataFrame) -> str:
    """A frame of strings as aligned terminal text (the first column left, the others right)."""
    header = [str(h) for h in frame.columns]
    body = [[str(x) for x in row] for row in frame.itertuples(index=False)]
    widths = [max(len(x) for x in col) for col in zip(header, *body, strict=False)]

    def line(items: list[str]) -> str:
        return "  ".join(x.rjust(w) if i else x.ljust(w) for i, (x, w) in enumerate(zip(items, widths, strict=True)))

    return "\n".join([line(header), "  ".join("-" * w for w in widths), *(line(r) for r in body)])


def table(summary: pd.DataFrame, columns: Sequence[str], markdown: bool) -> str:
    """A text (terminal) or Markdown table of mean ± std per condition."""
    frame = cells(summary, columns)
    return markdown_table(frame) if markdown else text_table(frame)


def stop_reasons_by_condition(rows: Iterable[Mapping[str, Any]]) -> dict[str, str]:
    """Condition -> ``"reason:steps; ..."`` summed over its episodes (conditions without stops
    left out), from the rows' ``stop_reasons`` (``"reason:steps;..."``)."""
    out: dict[str, dict[str, int]] = {}
    for r in rows:
        text = r.get("stop_reasons")
        for item in filter(None, (text if isinstance(text, str) else "").split(";")):
            reason, _, steps = item.rpartition(":")
            counts = out.setdefault(r["condition"], {})
            counts[reason] = counts.get(reason, 0) + int(steps)
    return {c: "; ".join(f"{k}:{v}" for k, v in sorted(n.items())) for c, n in out.items()}


def _durations(frame: pd.DataFrame) -> str:
    found = sorted({float(d) for d in frame["duration"]})
    if len(found) == 1:
        return f"{found[0]:g} s"
    return f"{found[0]:g}-{found[-1]:g} s (by condition)"


def machine() -> str:
    return f"{platform.node()} {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, {platform.platform()}"


def write_all(
    out: Path,
    experiments: Sequence[Any],
    results: Sequence[dict[str, Any]],
    plots: bool = True,
    elapsed: float = 0.0,
    quick: bool = False,
    notes: Sequence[str] = (),
) -> str:
    """Write ``episodes.csv``, ``summary.csv``, ``summary.md`` and the figures; return the terminal text."""
    frame = episode_frame(results)
    write_csv(out / "episodes.csv", frame)
    failed_total = int((frame["status"] != "ok").sum()) if len(frame) else 0
    md = [
        f"# hri-gym benchmark{' (quick)' if quick else ''}",
        "",
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {machine()}; {len(frame)} episodes, "
        f"{failed_total} failed; this invocation took {elapsed:.0f} s (stored episodes are loaded, not rerun).",
        "",
    ]
    md += [f"- {n}" for n in notes]
    md.append("")
    text = []
    summaries: list[pd.DataFrame] = []
    for exp in experiments:
        # Each experiment's own frame: its columns are the keys its episodes have.
        erows = episode_frame(r for r in results if r["spec"].get("experiment") == exp.name)
        if erows.empty:
            continue
        metric_cols = metric_columns(erows)
        summary = summarize(erows, metric_cols)
        summaries.append(summary)
        head = [c for c in exp.headline if c in erows.columns] or metric_cols[:6]
        head += [c for c in SPEED_COLUMNS if c not in head and c in erows.columns]
        seeds = sorted(set(erows["seed"]))
        text += [
            f"\n== {exp.name}: {exp.title} ({len(seeds)} seed(s)) ==",
            table(summary, head, markdown=False),
        ]
        compute_cols = [
            c
            for c in ("solve_us_per_tick", "predictor_us_per_tick", "realtime_factor")
            if c in metric_cols
        ]
        md += [
            f"## {exp.name}: {exp.title}",
            "",
            f"Seeds: {seeds[0]}..{seeds[-1]} ({len(seeds)}); "
            f"simulated {_durations(erows)} per episode. {exp.note}",
            "",
            table(summary, head, markdown=True),
            "",
        ]
        if "forecast_ade_mean" in summary.columns:
            forecast = summary[[np.isfinite(v) for v in summary["forecast_ade_mean"]]]
            if len(forecast):
                md += [
                    "Forecast error of each predictor against the true future of the people it "
                    "saw (m; coverage: fraction of true joints within 2 sigma):",
                    "",
                    table(forecast, [c for c in FORECAST_COLUMNS if c in metric_cols], markdown=True),
                    "",
                ]
        md += [
            "Compute (wall-clock, this machine):",
            "",
            table(summary, compute_cols, markdown=True),
            "",
        ]
        records = erows.to_dict("records")
        reasons = stop_reasons_by_condition(records)
        if reasons:
            md += ["Stop reasons (policy steps with the reason, summed over seeds):", ""]
            md += [f"- {cond}: {text}" for cond, text in reasons.items()] + [""]
        failed = [r for r in records if r["status"] != "ok"]
        if failed:
            md += (
                ["Failed episodes:", ""]
                + [f"- {r['condition']} seed {r['seed']}: {r['error']}" for r in failed]
                + [""]
            )
        if plots:
            try:
                figs = make_plots(out / "plots", exp, results, summary.to_dict("records"), head)
                md += [f"![{p.stem}](plots/{p.name})" for p in figs] + [""]
            except Exception as err:  # a figure must not lose the tables
                md += [f"(figures failed: {type(err).__name__}: {err})", ""]
    all_summary = pd.concat(summaries, ignore_index=True, sort=False) if summaries else pd.DataFrame()
    write_csv(out / "summary.csv", all_summary)
    tmp = out / f"summary.md.tmp{os.getpid()}"
    tmp.write_text("\n".join(md) + "\n")
    os.replace(tmp, out / "summary.md")
    return "\n".join(text)


# -- figures ------------------------------------------------------------------------------------


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def make_plots(
    folder: Path,
    exp: Any,
    results: Sequence[dict[str, Any]],
    summary: list[dict[str, Any]],
    headline: Sequence[str],
) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    series = [
        r
        for r in results
        if r["status"] == "ok" and r["spec"]["experiment"] == exp.name and "series" in r
    ]
    paths = []
    if exp.name == "faults":
        paths.append(plot_faults(folder / f"{exp.name}_levels.png", exp, summary))
    if series:
        paths.append(plot_distance_grid(folder / f"{exp.name}_distance.png", exp, series))
        if exp.policy == "pick_place":
            paths.append(plot_paths_3d(folder / f"{exp.name}_paths3d.png", exp, series))
    paths.append(
        plot_bars(
            folder / f"{exp.name}_bars.png",
            exp,
            summary,
            [h for h in headline if h not in COMPUTE_COLUMNS][:4],
        )
    )
    return paths


def plot_distance_grid(path: Path, exp: Any, series: list[dict[str, Any]]) -> Path:
    """Thesis-style distance over time (one panel per condition, the representative seed)."""
    plt = _plt()
    n = len(series)
    ncol = min(n, 5 if n > 8 else 3 if n > 4 else n)
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(
        nrow, ncol, figsize=(3.6 * ncol, 2.6 * nrow), dpi=100, squeeze=False, sharey=True
    )
    per_entity = exp.name == "entities"
    for ax, r in zip(axes.flat, series, strict=False):
        s = r["series"]
        t = np.array(s["time"])
        dist = np.array(s["distance"])  # (T, E, 3)
        d_safe = r["d_safe"]
        for i, (_name, a, b) in enumerate(s.get("phases", [])):
            ax.axvspan(max(a, t[0]), min(b, t[-1]), color=("#f2f2f2", "#e4e4e4")[i % 2], zorder=0)
        stopped = np.array(s["stopped"]) > 0
        if stopped.any():
            ax.fill_between(
                t,
                0,
                1,
                where=stopped,
                transform=ax.get_xaxis_transform(),
                color="k",
                alpha=0.12,
                lw=0,
                label="stopped",
            )
        for i, reg in enumerate(REGIONS):
            if d_safe.get(reg, 0) <= 0:
                continue
            c = REGION_COLOURS[reg]
            if per_entity:
                for k, e in enumerate(s["entities"]):
                    ax.plot(
                        t, dist[:, k, i], lw=1.2, ls=("-", "-.", ":")[k % 3], label=f"{e}-{reg}"
                    )
            else:
                ax.plot(t, dist[:, :, i].min(axis=1), color=c, lw=1.3, label=reg)
            ax.axhline(d_safe[reg], color=c, lw=0.9, ls="--")
        ax.set_xlim(t[0], t[-1])
        ax.set_title(r["spec"]["condition"], fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_ylim(0, 2.0)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    seen: dict[str, Any] = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)
    fig.legend(
        list(seen.values()), list(seen), loc="lower center", ncol=6, fontsize=7, frameon=False
    )
    fig.suptitle(
        f"{exp.title}: distance to the robot [m] over time [s], seed {series[0]['spec']['seed']} "
        "(dashed: safe distance)",
        fontsize=9,
    )
    fig.tight_layout(rect=(0, 0.05, 1, 0.95))
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_paths_3d(path: Path, exp: Any, series: list[dict[str, Any]]) -> Path:
    """Pick-and-place end-effector paths in 3D, one per condition (the representative seed)."""
    plt = _plt()
    fig = plt.figure(figsize=(7, 5.5), dpi=100)
    ax = fig.add_subplot(projection="3d")
    for r in series:
        ee = np.array(r["series"]["ee"])
        ax.plot(ee[:, 0], ee[:, 1], ee[:, 2], lw=1.2, label=r["spec"]["condition"])
    for p, name in (((0.6, 0.5, 0.4), "p1"), ((0.4, -0.5, 0.4), "p2")):
        ax.scatter(*p, color="k", s=20)
        ax.text(*p, name, fontsize=8)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(f"{exp.title}: end-effector paths, seed {series[0]['spec']['seed']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_bars(path: Path, exp: Any, summary: list[dict[str, Any]], columns: Sequence[str]) -> Path:
    """Bar charts (mean ± std over seeds) of the headline metrics per condition."""
    plt = _plt()
    cols = list(columns) or ["time_inside_any"]
    fig, axes = plt.subplots(
        1,
        len(cols),
        figsize=(max(3.2 * len(cols), 6), 3.6 + 0.06 * len(summary)),
        dpi=100,
        squeeze=False,
    )
    labels = [s["condition"] for s in summary]
    x = np.arange(len(labels))
    for ax, c in zip(axes.flat, cols, strict=True):
        mean = np.array([s.get(f"{c}_mean", np.nan) for s in summary], dtype=float)
        std = np.array([s.get(f"{c}_std", np.nan) for s in summary], dtype=float)
        ax.bar(
            x, np.nan_to_num(mean), yerr=np.nan_to_num(std), color="tab:blue", alpha=0.8, capsize=2
        )
        ax.set_xticks(x)
        ax.set_xticklabels(labels, rotation=70, ha="right", fontsize=6)
        ax.set_title(c, fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"{exp.name}: mean ± std over seeds", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_faults(path: Path, exp: Any, summary: list[dict[str, Any]]) -> Path:
    """Safety against fault level: one panel per metric, fault levels along x (the file's
    order), one line per method; conditions are labelled ``<fault>/<method>``."""
    plt = _plt()
    faults: list[str] = []
    methods: list[str] = []
    by: dict[tuple[str, str], dict[str, Any]] = {}
    for s in summary:
        fault, _, method = s["condition"].partition("/")
        faults += [fault] if fault not in faults else []
        methods += [method] if method not in methods else []
        by[(fault, method)] = s
    cols = ["time_inside_any", "time_inside_moving_any", "closing_speed_max_inside", "stop_fraction"]
    fig, axes = plt.subplots(1, len(cols), figsize=(4.2 * len(cols), 4.2), dpi=100, squeeze=False)
    x = np.arange(len(faults))
    for ax, c in zip(axes.flat, cols, strict=True):
        for m in methods:
            mean = np.array([by.get((f, m), {}).get(f"{c}_mean", np.nan) for f in faults], dtype=float)
            std = np.array([by.get((f, m), {}).get(f"{c}_std", np.nan) for f in faults], dtype=float)
            ax.errorbar(x, mean, yerr=np.nan_to_num(std), marker="o", ms=3, lw=1, capsize=2, label=m)
        ax.set_xticks(x)
        ax.set_xticklabels(faults, rotation=60, ha="right", fontsize=7)
        ax.set_title(c, fontsize=9)
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"{exp.name}: safety against fault level (mean ± std over seeds)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
