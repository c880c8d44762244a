"""`botlab report DIR [DIR ...]`: the report of competition batches (`botlab compete`).

For each batch folder (one event each) it writes, into the first folder or `--out`:

  report.html   the leaderboard of the sweep points (success rate with its 95 % Wilson interval,
                score, time and pose error, the event's own columns), success by world, a grid
                of the two swept parameters when there are two, plots of the success rate and of
                the time and pose-error distributions, the failures grouped by reason with each
                episode's picture and the command that replays it, and every episode
  report.md     the same leaderboard and failure groups as Markdown
  plots/*.png   the plots (matplotlib, behaviors/plots.py), axes labelled with their units

Ranking of sweep points: the higher success rate first, then the better mean score (the
event's `score.better`), then more episodes. Statistics only (`wilson`, `leaderboard`) are plain
functions of result dicts, usable without writing anything.
"""

from __future__ import annotations

import html
import json
import math
import os
import statistics
from pathlib import Path

from ..errors import BotlabError
from .table import BATCH, read_results

Z95 = 1.959964          # two-sided 95 % normal quantile
#: Episodes listed per failure group in the report (the rest are counted).
MAX_SHOWN_PER_GROUP = 12
#: Episodes in the full table at the end of the page.
MAX_EPISODE_ROWS = 2000


class ReportError(BotlabError):
    """A folder that is not a batch; exit status 2."""


# --------------------------------------------------------------------------- statistics

def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a success rate [0..1] (95 % by default); (0, 1) for n = 0."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes <= 0 else max(0.0, centre - half)     # exact ends: no 0.9999999999
    hi = 1.0 if successes >= n else min(1.0, centre + half)
    return (lo, hi)


def _quantile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    v = sorted(values)
    pos = (len(v) - 1) * q
    lo, hi = math.floor(pos), math.ceil(pos)
    return v[lo] + (v[hi] - v[lo]) * (pos - lo)


def _metric(result: dict, name: str):
    value = (result.get("metrics") or {}).get(name)
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def leaderboard(results: list[dict], event) -> list[dict]:
    """One row per sweep point, ranked (see the module docstring)."""
    groups: dict[str, list[dict]] = {}
    for r in results:
        groups.setdefault(r.get("point_label") or "default", []).append(r)
    rows = []
    for label, rs in groups.items():
        n = len(rs)
        k = sum(1 for r in rs if r.get("success"))
        scores = [float(r["score"]) for r in rs if r.get("score") is not None]
        times = [v for v in (_metric(r, event.report["time"]) for r in rs) if v is not None]
        errors = [v for v in (_metric(r, event.report["pose_error"]) for r in rs) if v is not None]
        lo, hi = wilson(k, n)
        row = {"point_label": label, "point": rs[0].get("point") or {}, "n": n, "successes": k,
               "success_rate": k / n if n else 0.0, "ci95": [lo, hi],
               "errors": sum(1 for r in rs if r.get("status") == "ERROR"),
               "score_mean": statistics.fmean(scores) if scores else None,
               "score_std": statistics.stdev(scores) if len(scores) > 1 else None,
               "score_median": _quantile(scores, 0.5),
               "time_median": _quantile(times, 0.5), "time_p90": _quantile(times, 0.9),
               "pose_error_median": _quantile(errors, 0.5), "pose_error_max": max(errors) if errors else None,
               "columns": {}, "by_world": {}}
        for column in event.report.get("columns", []):
            values = [v for v in (_metric(r, column) for r in rs) if v is not None]
            row["columns"][column] = statistics.fmean(values) if values else None
        for r in rs:
            w = row["by_world"].setdefault(r.get("world"), {"n": 0, "successes": 0})
            w["n"] += 1
            w["successes"] += 1 if r.get("success") else 0
        rows.append(row)
    sign = 1.0 if event.better == "lower" else -1.0
    rows.sort(key=lambda r: (-r["success_rate"], r["score_mean"] is None,
                             sign * r["score_mean"] if r["score_mean"] is not None else 0.0, -r["n"], r["point_label"]))
    for i, row in enumerate(rows):
        row["rank"] = i + 1
    return rows


def failure_groups(results: list[dict]) -> list[tuple[str, list[dict]]]:
    """Failed episodes grouped by their `failure`, the largest group first."""
    groups: dict[str, list[dict]] = {}
    for r in results:
        if not r.get("success"):
            groups.setdefault(r.get("failure") or "failed", []).append(r)
    return sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0]))


# --------------------------------------------------------------------------- loading

def load_batch(folder: str | Path) -> dict:
    """A batch folder's batch.json, event and results."""
    from .rules import EventError, load_event
    folder = Path(folder)
    if not (folder / BATCH).exists():
        raise ReportError(f"{folder}: not a botlab compete folder (no {BATCH}); run botlab compete --out {folder} first")
    batch = json.loads((folder / BATCH).read_text())
    try:
        event = load_event(batch["event_file"]) if Path(batch.get("event_file", "")).exists() else load_event(batch["event"])
    except EventError as e:
        raise ReportError(f"{folder}: {e}") from None
    return {"folder": folder, "batch": batch, "event": event, "results": read_results(folder)}


# --------------------------------------------------------------------------- formatting

def _fmt(value, digits: int = 3) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}g}" if abs(value) < 1e-3 and value != 0 else f"{value:.{digits}f}".rstrip("0").rstrip(".")
    return str(value)


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def _leaderboard_columns(event) -> list[tuple[str, str]]:
    unit = f" [{event.unit}]" if event.unit else ""
    cols = [("rank", "rank"), ("point", "sweep point"), ("n", "episodes"), ("success", "success"),
            ("ci", "95 % CI (Wilson)"), ("score", f"score{unit}, {event.better} is better"),
            ("time", f"{event.report['time']} median (p90)"),
            ("pose", f"{event.report['pose_error']} median (max)")]
    cols += [(f"col:{c}", f"{c} mean") for c in event.report.get("columns", [])]
    return cols


def _cells(row: dict, event) -> dict:
    score = _fmt(row["score_mean"]) + (f" ± {_fmt(row['score_std'])}" if row["score_std"] is not None else "")
    cells = {"rank": str(row["rank"]), "point": row["point_label"], "n": str(row["n"]),
             "success": f"{row['successes']}/{row['n']} = {_pct(row['success_rate'])}",
             "ci": f"{_pct(row['ci95'][0])} – {_pct(row['ci95'][1])}", "score": score,
             "time": f"{_fmt(row['time_median'])} ({_fmt(row['time_p90'])})",
             "pose": f"{_fmt(row['pose_error_median'], 4)} ({_fmt(row['pose_error_max'], 4)})"}
    for c, v in row["columns"].items():
        cells[f"col:{c}"] = _fmt(v, 4)
    return cells


# --------------------------------------------------------------------------- plots

def _series(rows, results, metric):
    by_label: dict[str, list] = {}
    for r in results:
        v = _metric(r, metric)
        if v is not None:
            by_label.setdefault(r.get("point_label") or "default", []).append((v, bool(r.get("success"))))
    return [(row["point_label"], by_label.get(row["point_label"], [])) for row in rows]


def _jitter(i: int, n: int) -> float:
    """Deterministic spread of n points in [-0.25, 0.25] (no random draws in a report)."""
    return 0.0 if n <= 1 else -0.25 + 0.5 * ((i * 0.618034) % 1.0)


def _unit(metric: str) -> str:
    """A summary figure's name with its unit, from the name's suffix: "time_s [s]"."""
    for suffix, unit in (("_m_s", "m/s"), ("_s", "s"), ("_m", "m"), ("_rad", "rad")):
        if metric.endswith(suffix):
            return f"{metric} [{unit}]"
    return metric


def _plots(folder: Path, stem: str, rows, results, event) -> list[dict]:
    """The event's plots as PNGs in `folder`: the success rate per sweep point with its
    interval, and the time and pose-error distributions (matplotlib, behaviors/plots.py)."""
    from ..plots import figure, plain_formatter, save
    out = []
    labels = [r["point_label"] for r in rows]
    width = max(6.0, 0.9 * len(labels) + 2)
    slanted = len(labels) > 3

    def ticks(ax, names):
        ax.set_xticks(range(len(names)), names, rotation=30 if slanted else 0, ha="right" if slanted else "center")
        ax.set_xlabel("sweep point (by rank)")

    fig = figure(width, 3.8)
    ax = fig.add_subplot()
    rates = [100 * r["success_rate"] for r in rows]
    err = [[100 * (r["success_rate"] - r["ci95"][0]) for r in rows], [100 * (r["ci95"][1] - r["success_rate"]) for r in rows]]
    ax.bar(range(len(rows)), rates, color="#4c9a6a", yerr=err, capsize=4, ecolor="#333")
    ticks(ax, labels)
    ax.set_ylim(0, 105)
    ax.set_ylabel("success [%]")
    ax.set_title("success rate, 95 % Wilson interval", fontsize=10)
    ax.yaxis.set_major_formatter("{x:.0f}")
    out.append({"title": "Success rate", "file": str(save(fig, folder / f"{stem}_success.png"))})
    for key, title in (("time", "Time"), ("pose_error", "Pose error")):
        metric = event.report[key]
        series = _series(rows, results, metric)
        if not any(values for _, values in series):
            continue
        fig = figure(width, 4.0)
        ax = fig.add_subplot()
        data = [[v for v, _ in values] or [float("nan")] for _, values in series]
        ax.boxplot(data, positions=range(len(series)), widths=0.5, showfliers=False)
        for i, (_, values) in enumerate(series):
            for j, (v, ok) in enumerate(values):
                ax.plot(i + _jitter(j, len(values)), v, "o", ms=3.5, color="#2a6fb0" if ok else "#d2492a", alpha=0.75)
        ax.yaxis.set_major_formatter(plain_formatter())
        ticks(ax, [s for s, _ in series])
        ax.set_ylabel(_unit(metric))
        ax.set_title(f"{metric} per sweep point (blue: success, red: failure)", fontsize=10)
        out.append({"title": f"{title} distribution", "file": str(save(fig, folder / f"{stem}_{key}.png"))})
    return out


# --------------------------------------------------------------------------- the page

CSS = """body{font-family:system-ui,sans-serif;margin:24px;max-width:1300px;color:#222}
table{border-collapse:collapse;margin:8px 0 18px}td,th{border:1px solid #ccc;padding:4px 8px;text-align:left;font-size:13px}
th{background:#f2f2f2}tr.top td{background:#eef8ee}code{background:#f4f4f4;padding:1px 4px;font-size:12px}
.ep{display:inline-block;vertical-align:top;width:300px;margin:6px;font-size:12px}
.ep img{width:290px;border:1px solid #ccc}.muted{color:#777}h2{margin-top:32px}"""


def _grid(rows, sweep_keys) -> str:
    """Success rate and mean score over the grid of two swept parameters, as a coloured table."""
    a, b = sweep_keys
    va = sorted({json.dumps(r["point"].get(a)) for r in rows}, key=_sort_json)
    vb = sorted({json.dumps(r["point"].get(b)) for r in rows}, key=_sort_json)
    cell = {(json.dumps(r["point"].get(a)), json.dumps(r["point"].get(b))): r for r in rows}
    out = [f"<table><tr><th>{html.escape(a)} \\ {html.escape(b)}</th>"
           + "".join(f"<th>{html.escape(x)}</th>" for x in vb) + "</tr>"]
    for x in va:
        out.append(f"<tr><th>{html.escape(x)}</th>")
        for y in vb:
            r = cell.get((x, y))
            if r is None:
                out.append("<td class=muted>–</td>")
                continue
            g = int(120 * r["success_rate"])
            out.append(f'<td style="background:hsl({g},60%,85%)">#{r["rank"]}: {_pct(r["success_rate"])}<br>'
                       f'score {_fmt(r["score_mean"])}</td>')
        out.append("</tr>")
    return "".join(out) + "</table>"


def _sort_json(text):
    value = json.loads(text)
    return (0, value) if isinstance(value, (int, float)) else (1, str(value))


def _rel(path: Path, base: Path) -> str:
    return os.path.relpath(path, base).replace(os.sep, "/")


def _section_html(b: dict, rows, plots, out: Path) -> str:
    event, batch, results, folder = b["event"], b["batch"], b["results"], b["folder"]
    e = html.escape
    cols = _leaderboard_columns(event)
    seeds = batch.get("seeds") or []
    parts = [f"<h1>{e(event.title)}</h1>",
             f"<p>{e(event.description)}</p>",
             f"<p>Batch <code>{e(str(folder))}</code>: mission <code>{e(batch.get('mission', ''))}</code>, "
             f"{len(results)} episodes, worlds {', '.join(f'<code>{e(w)}</code>' for w in batch.get('worlds', []))}, "
             f"seeds {e(_seed_text(seeds))}, fixed overrides <code>{e(json.dumps(batch.get('overrides') or {}))}</code>, "
             f"sweep <code>{e(json.dumps(batch.get('sweep') or {}))}</code>.</p>",
             "<p>Success: " + " and ".join(f"<code>{e(c.text)}</code>" for c in event.success)
             + f". Score = {' + '.join(f'{w:g}·{e(k)}' for k, w in event.terms.items())} ({event.better} is better).</p>",
             "<h2>Leaderboard</h2><table><tr>" + "".join(f"<th>{e(t)}</th>" for _, t in cols) + "</tr>"]
    for row in rows:
        cells = _cells(row, event)
        parts.append(f"<tr{' class=top' if row['rank'] == 1 else ''}>"
                     + "".join(f"<td>{e(cells.get(k, ''))}</td>" for k, _ in cols) + "</tr>")
    parts.append("</table>")
    sweep_keys = list((batch.get("sweep") or {}).keys())
    if len(sweep_keys) == 2 and len(rows) > 1:
        parts.append(f"<h3>Sweep grid: {e(sweep_keys[0])} × {e(sweep_keys[1])}</h3>" + _grid(rows, sweep_keys))
    worlds = sorted({w for row in rows for w in row["by_world"]}, key=str)
    if len(worlds) > 1:
        parts.append("<h3>Success by world</h3><table><tr><th>sweep point</th>"
                     + "".join(f"<th>{e(str(w))}</th>" for w in worlds) + "</tr>")
        for row in rows:
            parts.append(f"<tr><td>{e(row['point_label'])}</td>" + "".join(
                f"<td>{row['by_world'][w]['successes']}/{row['by_world'][w]['n']}</td>" if w in row["by_world"]
                else "<td>–</td>" for w in worlds) + "</tr>")
        parts.append("</table>")
    parts.append("<h2>Plots</h2>")
    for p in plots:
        parts.append(f'<div><img src="{e(_rel(Path(p["file"]), out))}" alt="{e(p["title"])}"></div>')
    groups = failure_groups(results)
    parts.append(f"<h2>Failures ({sum(len(g) for _, g in groups)} of {len(results)})</h2>")
    if not groups:
        parts.append("<p>None.</p>")
    for name, items in groups:
        parts.append(f"<h3>{e(name)} — {len(items)}</h3>")
        for r in items[:MAX_SHOWN_PER_GROUP]:
            picture = (r.get("files") or {}).get("topdown.png")
            img = (f'<a href="{e(_rel(folder / picture, out))}"><img src="{e(_rel(folder / picture, out))}" '
                   f'alt="episode {e(r["id"])}"></a><br>' if picture else "")
            trace = (r.get("files") or {}).get("trace.jsonl.gz")
            parts.append(f'<div class=ep>{img}<b>{e(r["id"])}</b> {e(str(r.get("world")))} seed {r.get("seed")} '
                         f'({e(r.get("point_label") or "default")})<br>{e("; ".join(r.get("failures") or []))}'
                         + (f'<br><span class=muted>{e(r.get("reason") or "")}</span>' if r.get("reason") else "")
                         + (f'<br><a href="{e(_rel(folder / trace, out))}">trace</a>' if trace else "")
                         + f'<br>replay: <code>{e(r.get("replay") or "")}</code></div>')
        if len(items) > MAX_SHOWN_PER_GROUP:
            parts.append(f"<p class=muted>… and {len(items) - MAX_SHOWN_PER_GROUP} more (see the table below).</p>")
    parts.append(f"<h2>Episodes</h2><details><summary>all {len(results)} episodes</summary><table><tr><th>id</th>"
                 "<th>world</th><th>seed</th><th>sweep point</th><th>status</th><th>success</th><th>score</th>"
                 f"<th>{e(event.report['time'])}</th><th>{e(event.report['pose_error'])}</th><th>picture</th></tr>")
    for r in results[:MAX_EPISODE_ROWS]:
        picture = (r.get("files") or {}).get("topdown.png")
        parts.append(f"<tr><td>{e(r['id'])}</td><td>{e(str(r.get('world')))}</td><td>{r.get('seed')}</td>"
                     f"<td>{e(r.get('point_label') or '')}</td><td>{e(str(r.get('status')))}</td>"
                     f"<td>{'yes' if r.get('success') else 'no'}</td><td>{_fmt(r.get('score'))}</td>"
                     f"<td>{_fmt(_metric(r, event.report['time']))}</td><td>{_fmt(_metric(r, event.report['pose_error']), 4)}</td>"
                     + (f'<td><a href="{e(_rel(folder / picture, out))}">png</a></td>' if picture else "<td></td>") + "</tr>")
    parts.append("</table></details>")
    return "\n".join(parts)


def _seed_text(seeds: list[int]) -> str:
    if not seeds:
        return "none"
    runs, start, prev = [], seeds[0], seeds[0]
    for s in seeds[1:] + [None]:
        if s is not None and s == prev + 1:
            prev = s
            continue
        runs.append(f"{start}-{prev}" if prev != start else str(start))
        if s is not None:
            start = prev = s
    return ",".join(runs)


def _section_md(b: dict, rows, out: Path) -> str:
    event, batch, results, folder = b["event"], b["batch"], b["results"], b["folder"]
    cols = _leaderboard_columns(event)
    lines = [f"# {event.title}", "",
             f"Batch `{folder}`: mission `{batch.get('mission', '')}`, {len(results)} episodes, worlds "
             + ", ".join(f"`{w}`" for w in batch.get("worlds", [])) + f", seeds {_seed_text(batch.get('seeds') or [])}.",
             "", "## Leaderboard", "", "| " + " | ".join(t for _, t in cols) + " |", "|" + "---|" * len(cols)]
    for row in rows:
        cells = _cells(row, event)
        lines.append("| " + " | ".join(cells.get(k, "").replace("|", "\\|") for k, _ in cols) + " |")
    groups = failure_groups(results)
    lines += ["", f"## Failures ({sum(len(g) for _, g in groups)} of {len(results)})", ""]
    if not groups:
        lines.append("None.")
    for name, items in groups:
        lines.append(f"- **{name}**: {len(items)}")
        for r in items[:MAX_SHOWN_PER_GROUP]:
            lines.append(f"  - `{r['id']}` {r.get('world')} seed {r.get('seed')} ({r.get('point_label')}): "
                         f"{'; '.join(r.get('failures') or [])} — replay: `{r.get('replay', '')}`")
    return "\n".join(lines)


def build_report(folders, out: str | Path | None = None) -> dict:
    """Write report.html, report.md and the plots (see the module docstring); return
    {"html", "markdown", "plots", "events": [{"event", "folder", "episodes", "leaderboard"}]}."""
    batches = [load_batch(f) for f in folders]
    if not batches:
        raise ReportError("give at least one batch folder")
    out = Path(out) if out else batches[0]["folder"]
    out.mkdir(parents=True, exist_ok=True)
    html_parts, md_parts, events, written = [], [], [], []
    for i, b in enumerate(batches):
        rows = leaderboard(b["results"], b["event"])
        (out / "plots").mkdir(exist_ok=True)
        figures = _plots(out / "plots", f"{i}_{b['event'].name}", rows, b["results"], b["event"])
        written += [p["file"] for p in figures]
        html_parts.append(_section_html(b, rows, figures, out))
        md_parts.append(_section_md(b, rows, out))
        events.append({"event": b["event"].name, "folder": str(b["folder"]), "episodes": len(b["results"]),
                       "leaderboard": rows})
    page = (f"<!doctype html><html><head><meta charset=utf-8><title>botlab compete report</title>"
            f"<style>{CSS}</style></head><body>\n" + "\n<hr>\n".join(html_parts) + "\n</body></html>\n")
    (out / "report.html").write_text(page)
    (out / "report.md").write_text("\n\n".join(md_parts) + "\n\nPlots and pictures: report.html\n")
    return {"html": str(out / "report.html"), "markdown": str(out / "report.md"), "plots": written,
            "events": events}
