"""The report of a sweep: ``<out>/<table>.png`` (mean +- std over seeds vs env steps, deterministic and stochastic
panels) and ``<out>/<table>.md`` (returns at 100k/300k/1M env steps, env steps to reach returns 1, 2, 3, training
wall-clock and env steps/s), both from the results CSV; with ``<out>/<table>_final.csv`` (``run.py --final-episodes``)
the table of the final evaluations as well."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from harness.config import METHODS, REPORT_RETURNS, REPORT_STEPS, TASK
from harness.results import final_path, read_rows


def _curves(rows: list[dict[str, str]], column: str) -> dict[str, dict[int, list[float]]]:
    curves: dict[str, dict[int, list[float]]] = {}
    for row in rows:
        curves.setdefault(row["method"], {}).setdefault(int(row["env_steps"]), []).append(float(row[column]))
    return curves


def _ordered(methods: Any) -> list[str]:
    return [m for m in METHODS if m in methods] + sorted(m for m in methods if m not in METHODS)


def _fmt_steps(steps: float) -> str:
    if steps < 1000:
        return str(int(steps))
    return f"{steps / 1000:g}k" if steps < 1_000_000 else f"{steps / 1e6:g}M"


def report_table(rows: list[dict[str, str]], column: str) -> list[str]:
    """Markdown rows: returns at ``REPORT_STEPS``, env steps to reach ``REPORT_RETURNS`` (seed means), speed."""
    curves = _curves(rows, column)
    head = (["method", "seeds", "env steps run"] + [f"return @ {_fmt_steps(s)}" for s in REPORT_STEPS]
            + [f"steps to return {r:g}" for r in REPORT_RETURNS] + ["train s / 100k steps", "train env steps/s"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for method in _ordered(curves):
        curve = curves[method]
        seeds = sorted({int(r["seed"]) for r in rows if r["method"] == method})
        if method == "oracle":  # the ceiling: the same value at every budget, it does not learn
            values = curve[0]
            cells = [method, str(len(seeds)), "-", *[f"{np.mean(values):.2f} +- {np.std(values):.2f}"] * len(REPORT_STEPS),
                     *["-"] * (len(REPORT_RETURNS) + 2)]
            lines.append("| " + " | ".join(cells) + " |")
            continue
        top = max(curve)
        cells = [method, str(len(seeds)), _fmt_steps(top)]
        for step in REPORT_STEPS:
            values = curve.get(step)
            cells.append(f"{np.mean(values):.2f} +- {np.std(values):.2f} (n={len(values)})" if values else "not run")
        for target in REPORT_RETURNS:
            hit = [s for s in sorted(curve) if np.mean(curve[s]) >= target]
            cells.append(_fmt_steps(hit[0]) if hit else f"> {_fmt_steps(top)}")
        last = {}
        for row in rows:  # the last evaluation of each seed carries its cumulative training time
            if row["method"] == method and int(row["env_steps"]) >= last.get(int(row["seed"]), (-1, None))[0]:
                last[int(row["seed"])] = (int(row["env_steps"]), row)
        speeds = [int(r["actual_env_steps"]) / float(r["train_wall_s"])
                  for _, r in last.values() if float(r["train_wall_s"]) > 0]
        cells.append(f"{1e5 / np.mean(speeds):.0f}" if speeds else "-")
        cells.append(f"{np.mean(speeds):.0f}" if speeds else "-")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def final_table(rows: list[dict[str, str]]) -> list[str]:
    """Markdown rows of the final evaluations: per method and budget, the mean +- std over seeds and each seed's value."""
    groups: dict[tuple[str, int, int], list[dict[str, str]]] = {}
    for row in rows:
        groups.setdefault((row["method"], int(row["env_steps"]), int(row["episodes"])), []).append(row)
    head = ["method", "env steps", "episodes per seed", "seeds", "deterministic", "stochastic", "deterministic by seed"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    order = {method: i for i, method in enumerate(_ordered({key[0] for key in groups}))}
    for method, steps, episodes in sorted(groups, key=lambda key: (order[key[0]], key[1], key[2])):
        group = sorted(groups[(method, steps, episodes)], key=lambda r: int(r["seed"]))
        det, sto = ([float(r[c]) for r in group] for c in ("return", "return_stochastic"))
        by_seed = ", ".join(f"{int(r['seed'])}: {float(r['return']):.2f}" for r in group)
        lines.append(f"| {method} | {_fmt_steps(steps)} | {episodes} | {len(group)} | {np.mean(det):.2f} +- "
                     f"{np.std(det):.2f} | {np.mean(sto):.2f} +- {np.std(sto):.2f} | {by_seed} |")
    return lines


def _selected_rows(paths: list[Path], methods: list[str] | None) -> tuple[list[dict[str, str]], dict[str, Path]]:
    """The rows of several tables, kept to ``methods`` if given; a method found in several tables takes its rows from
    the first of them. Returns the rows and the table each method's rows came from."""
    rows: list[dict[str, str]] = []
    source: dict[str, Path] = {}
    for path in paths:
        table_rows = [row for row in read_rows(path) if methods is None or row["method"] in methods]
        fresh = {row["method"] for row in table_rows} - set(source)
        source.update({method: path for method in fresh})
        rows += [row for row in table_rows if row["method"] in fresh]
    return rows, source


def _plot_curves(rows: list[dict[str, str]], png: Path) -> None:
    """Mean +- std over seeds vs env steps, deterministic and stochastic panels (written to a temporary name first)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    # one legend below both panels: variant names are long, and a legend inside a panel would cover the curves
    n_methods = len({row["method"] for row in rows})
    legend_inches = 0.18 * -(-n_methods // 2) + 0.25
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5 + legend_inches), sharey=True)
    panels = (("return", "deterministic policy"), ("return_stochastic", "stochastic policy"))
    for ax, (column, title) in zip(axes, panels, strict=True):
        curves = _curves(rows, column)
        for method in _ordered(curves):
            if method == "oracle":
                ax.axhline(float(np.mean(curves[method][0])), color="k", ls="--", lw=1, label="oracle (scripted expert)")
                continue
            steps = np.array(sorted(curves[method]))
            mean = np.array([np.mean(curves[method][s]) for s in steps])
            std = np.array([np.std(curves[method][s]) for s in steps])
            n = len({int(r["seed"]) for r in rows if r["method"] == method})
            ax.plot(steps, mean, label=f"{method} ({n} seed{'s' if n > 1 else ''})")
            ax.fill_between(steps, mean - std, mean + std, alpha=0.2)
        ax.set_title(f"Kitchen MKBL, {title}")
        ax.set_xlabel("environment steps")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda steps, _: _fmt_steps(steps) if steps > 0 else "0"))
        ax.grid(alpha=0.3)
    axes[0].set_ylim(-0.1, 4.1)
    axes[0].set_ylabel("return (subtasks done, max 4)\nmean +- std over seeds")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize="small", frameon=False)
    fig.tight_layout(rect=(0, legend_inches / (4.5 + legend_inches), 1, 1))
    tmp_png = png.with_name(f".{png.name}.tmp")
    fig.savefig(tmp_png, format="png", dpi=110)
    plt.close(fig)
    os.replace(tmp_png, png)


def write_report(out: Path, table: str = TASK, methods: list[str] | None = None, name: str | None = None
                 ) -> tuple[Path, Path]:
    """Plot and markdown table of ``<out>/<table>.csv`` (each written to a temporary name, then renamed).

    :param table: a table name, or several separated by commas (e.g. a variant world's table and the main table's
        SAC and oracle rows, which do not depend on the data); a method in several takes its rows from the first
    :param methods: the methods to report (default: all of the tables' rows)
    :param name: the report's name, ``<out>/<name>.png`` and ``.md`` (default: ``table``; required for several)
    """
    tables = [t for t in table.split(",") if t]
    if name is None:
        if len(tables) != 1:
            raise ValueError(f"A report of several tables ({table}) needs a name of its own: pass --name")
        name = tables[0]
    csv_paths = [out / f"{t}.csv" for t in tables]
    rows, source = _selected_rows(csv_paths, methods)
    if not rows:
        raise FileNotFoundError(f"No results in {', '.join(map(str, csv_paths))}"
                                + (f" for {', '.join(methods)}" if methods else "")
                                + ": run the sweep first (python benchmarks/run.py --methods ...)")
    missing = sorted(set(methods or []) - {row["method"] for row in rows})
    if missing:
        raise ValueError(f"No rows of {', '.join(missing)} in {', '.join(map(str, csv_paths))}")
    png = out / f"{name}.png"
    _plot_curves(rows, png)

    sources = ", ".join(f"`{path.name}`" for path in csv_paths)
    if len(csv_paths) > 1:  # which table each method came from: the first that has it
        sources += " (" + "; ".join(f"{', '.join(_ordered([m for m in source if source[m] == path]))} from "
                                    f"`{path.name}`" for path in csv_paths if path in source.values()) + ")"
    lines = ["# Kitchen benchmark (microwave, kettle, bottom burner, light switch)", "",
             f"From {sources} ({len(rows)} evaluations). `return`: mean over seeds of each seed's mean "
             "undiscounted return; steps to a return: first evaluation whose seed-mean reaches it ('> N': not "
             "within the N env steps run, a lower bound). Training time excludes evaluations and offline stages.", "",
             "## Deterministic policy", "", *report_table(rows, "return"), "",
             "## Stochastic policy", "", *report_table(rows, "return_stochastic"), "", f"![returns]({name}.png)", ""]
    # a method's final evaluations come from beside the table its milestone rows came from
    final_rows = [row for path in csv_paths for row in read_rows(final_path(path)) if source.get(row["method"]) == path]
    if final_rows:
        final_sources = ", ".join(f"`{final_path(path).name}`" for path in csv_paths if final_path(path).exists())
        lines += ["## Final evaluation", "", f"From {final_sources}: each run at its budget, evaluated "
                  "once more with more episodes per policy mode on starts of their own (`run.py --final-episodes`); "
                  "mean +- std over seeds of each seed's mean return.", "", *final_table(final_rows), ""]
    md = out / f"{name}.md"
    tmp_md = out / f".{name}.md.tmp"
    tmp_md.write_text("\n".join(lines))
    os.replace(tmp_md, md)
    return png, md
