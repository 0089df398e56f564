"""The report of a study folder: ``report.html`` (self-contained) and ``report.md`` (its twin).

Sections: what was varied (grid, distributions, draws, repeats, fixed overrides, base problem,
pipeline); a summary (cases ok / failed / pending, wall time); capture-envelope heat maps over
the first two grid parameters (``metrics.heatmap``: success rate, capture time, tension margin,
penetration; each cell the mean over draws, repeats and any further grid parameter);
metric-versus-parameter curves (``metrics.plot``) with the Monte-Carlo spread (10-90 %
band over draws and repeats; drawn parameters as scatter plus binned median); snapshots of the
kept cases with links to their interactive 3-D views; the table; the failed cases with their errors.

The HTML embeds its plots as base64 PNG and has no script and no external reference (it opens
offline); its only links are to the kept cases' 3-D pages beside it (``kept/<key>.html``).
``report.md`` shows the same PNGs from ``figures/``.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .runner import collect  # noqa: E402
from .table import StudyTable, atomic_write_bytes  # noqa: E402

MAX_TABLE_ROWS = 2000
_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:2em auto;max-width:1200px;
color:#1d2733;padding:0 1em;line-height:1.4}
h1{font-size:1.6em;margin-bottom:.2em} h2{border-bottom:1px solid #cfd8e3;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;font-size:.82em;margin:.5em 0} th,td{border:1px solid #d5dde6;padding:2px 6px;
text-align:right} th{background:#eef2f6;position:sticky;top:0} td.l,th.l{text-align:left}
tr.failed td{background:#fdecea} tr.pending td{color:#889}
.scroll{max-height:36em;overflow:auto;border:1px solid #d5dde6} figure{margin:1em 0} img{max-width:100%}
figcaption{font-size:.88em;color:#445} code{background:#f2f4f7;padding:0 3px} .muted{color:#667}
"""


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate ``successes / n`` (n > 0): unlike the normal
    approximation it stays inside [0, 1] and is honest at 0 or n successes."""
    p = successes / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return "–"
        if math.isinf(v):
            return "∞" if v > 0 else "-∞"
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)) and v and all(isinstance(t, dict) and "name" in t for t in v):
        return "+".join(str(t["name"]) for t in v)  # a list of named tables (stations) by its names
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _num(v) -> float:
    if isinstance(v, (bool, np.bool_)):
        return float(v)
    if isinstance(v, (int, float, np.integer, np.floating)):
        return float(v)
    return math.nan


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _is_numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _axis_keys(desc: dict, axis: str) -> list[str]:
    return desc.get("grid_keys", {}).get(axis, [axis])


def _axis_label(desc: dict, axis: str) -> str:
    """A grid axis (or drawn key) as an axis label; a zipped axis by its first key."""
    labels = desc.get("labels", {})
    keys = _axis_keys(desc, axis)
    first = labels.get(axis) or labels.get(keys[0]) or keys[0]
    return first + (f" (with {', '.join(keys[1:])})" if len(keys) > 1 else "")


def _axis_values(desc: dict, axis: str) -> list:
    vals = desc["grid"][axis]
    return [v[0] for v in vals] if len(_axis_keys(desc, axis)) > 1 else vals


# --- figures -------------------------------------------------------------------------------------
def heatmaps(desc: dict, table: StudyTable) -> list[tuple[str, bytes, str]]:
    """One heat map a ``metrics.heatmap`` metric over the first two grid parameters."""
    grid = desc["grid"]
    keys = list(grid)
    if len(keys) < 2:
        return []
    kx, ky = keys[0], keys[1]
    xs, ys = _axis_values(desc, kx), _axis_values(desc, ky)
    success = desc["metrics"]["success"]
    out = []
    for m in desc["metrics"]["heatmap"]:
        acc = [[[] for _ in xs] for _ in ys]
        for c, r in zip(desc["case_list"], table.rows):
            if r.get("status") != "ok":
                continue
            v = _num(r.get(m))
            if m == success and r.get(m) is None:
                v = 0.0
            gi = c["grid_index"]
            acc[gi[1]][gi[0]].append(v)
        Z = np.array([[np.nanmean(a) if a and np.any(~np.isnan(a)) else np.nan for a in row] for row in acc])
        if np.all(np.isnan(Z)):
            continue
        fig, ax = plt.subplots(figsize=(1.2 + 0.9 * len(xs), 1.0 + 0.6 * len(ys)))
        finite = Z[np.isfinite(Z)]
        vmin, vmax = (0.0, 1.0) if m == success else (float(finite.min()), float(finite.max()))
        cmap = plt.get_cmap("RdYlGn" if m in (success, "tension_margin", "enclosure") else "viridis_r")
        cmap = cmap.with_extremes(bad="#d9d9d9")
        if m == "tension_margin" and vmin < 1.0 < vmax:  # red below 1: the tether breaks
            norm = matplotlib.colors.TwoSlopeNorm(vmin=vmin, vcenter=1.0, vmax=vmax)
        else:
            norm = matplotlib.colors.Normalize(vmin=vmin, vmax=vmax if vmax > vmin else vmin + 1e-12)
        im = ax.imshow(np.ma.masked_invalid(np.where(np.isinf(Z), np.nan, Z)), origin="lower", aspect="auto",
                       cmap=cmap, norm=norm)
        for i in range(len(ys)):
            for j in range(len(xs)):
                z = float(Z[i, j])
                r, g, b, _ = cmap(norm(z)) if np.isfinite(z) else (0.85, 0.85, 0.85, 1.0)
                ink = "#111" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "#fff"
                ax.text(j, i, _fmt(z) if not np.isnan(z) else "–", ha="center", va="center", fontsize=7, color=ink)
        ax.set_xticks(range(len(xs)), [_fmt(v) for v in xs], fontsize=8)
        ax.set_yticks(range(len(ys)), [_fmt(v) for v in ys], fontsize=8)
        ax.set_xlabel(_axis_label(desc, kx))
        ax.set_ylabel(_axis_label(desc, ky))
        title = "success rate" + f" ({success})" if m == success else m
        ax.set_title(title, fontsize=10)
        fig.colorbar(im, ax=ax, shrink=0.85)
        extra = [k for k in keys[2:]]
        spread = desc["draws"] > 0 or desc["repeats"] > 1 or extra
        cap = f"{m} over {_axis_label(desc, kx)} × {_axis_label(desc, ky)}"
        if spread:
            cap += " (each cell: mean over " + ", ".join(
                (["draws"] if desc["draws"] else []) + (["repeats"] if desc["repeats"] > 1 else []) + extra) + ")"
        cap += "; grey: no value (failed, or no capture for capture time)"
        out.append((f"heatmap_{_safe(m)}", _png(fig), cap))
    return out


def curves(desc: dict, table: StudyTable) -> list[tuple[str, bytes, str]]:
    """Metric versus each varied parameter, with the Monte-Carlo spread."""
    params = (list(desc["grid"]) + list(desc["distributions"]))[:6]
    if not params:
        return []
    grid = desc["grid"]
    success = desc["metrics"]["success"]
    metrics = list(dict.fromkeys([success] + list(desc["metrics"]["plot"])))
    ok_rows = [(c, r) for c, r in zip(desc["case_list"], table.rows) if r.get("status") == "ok"]
    out = []
    for m in metrics:
        vals = [_num(r.get(m)) if not (m == success and r.get(m) is None) else 0.0 for _, r in ok_rows]
        if not vals or np.all(np.isnan(vals)):
            continue
        ncol = min(3, len(params))
        nrow = -(-len(params) // ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.1 * nrow), squeeze=False)
        for ax in axes.flat[len(params):]:
            ax.set_visible(False)
        for ax, p in zip(axes.flat, params):
            if p in grid:
                _grid_curve(ax, p, grid, desc, ok_rows, vals)
            else:
                _draw_scatter(ax, p, ok_rows, vals)
                if desc["distributions"][p].get("dist") == "log-uniform":
                    ax.set_xscale("log")
            ax.set_xlabel(_axis_label(desc, p), fontsize=8)
            ax.set_ylabel(("success rate" if m == success else m), fontsize=8)
            ax.tick_params(which="both", labelsize=7)
            ax.grid(alpha=0.3)
        fig.tight_layout()
        spread = desc["draws"] > 0 or desc["repeats"] > 1
        cap = f"{m} versus each varied parameter" + (
            ": line = mean, band = 10-90 % over Monte-Carlo draws / repeats; drawn parameters: points and binned median"
            if spread else "")
        out.append((f"curve_{_safe(m)}", _png(fig), cap))
    return out


def _grid_curve(ax, p, grid, desc, ok_rows, vals) -> None:
    keys = list(grid)
    pi = keys.index(p)
    xs = _axis_values(desc, p)
    numeric = _is_numeric(xs)
    xpos = np.asarray(xs, float) if numeric else np.arange(len(xs))
    others = [k for k in keys if k != p]
    group_key = others[0] if len(others) == 1 and len(grid[others[0]]) <= 8 else None
    groups = range(len(grid[group_key])) if group_key else [None]
    for g in groups:
        per_x = [[] for _ in xs]
        for (c, _), v in zip(ok_rows, vals):
            gi = c["grid_index"]
            if g is not None and gi[keys.index(group_key)] != g:
                continue
            per_x[gi[pi]].append(v)
        mean = np.array([np.nanmean(a) if a and np.any(~np.isnan(a)) else np.nan for a in per_x])
        label = (f"{_axis_label(desc, group_key)} = {_fmt(_axis_values(desc, group_key)[g])}"
                 if g is not None else None)
        line, = ax.plot(xpos, mean, marker="o", ms=3, lw=1.4, label=label)
        if any(len(a) > 1 for a in per_x):
            lo = [np.nanpercentile(a, 10) if a and np.any(~np.isnan(a)) else np.nan for a in per_x]
            hi = [np.nanpercentile(a, 90) if a and np.any(~np.isnan(a)) else np.nan for a in per_x]
            ax.fill_between(xpos, lo, hi, color=line.get_color(), alpha=0.18, lw=0)
    if not numeric:
        ax.set_xticks(xpos, [_fmt(v) for v in xs])
    if group_key:
        ax.legend(fontsize=6)


def _draw_scatter(ax, p, ok_rows, vals) -> None:
    x = np.array([_num(r.get(p)) for _, r in ok_rows])
    y = np.asarray(vals, float)
    good = np.isfinite(x) & np.isfinite(y)
    ax.scatter(x[good], y[good], s=10, alpha=0.6, color="#3b6ea8")
    if good.sum() >= 6:
        edges = np.quantile(x[good], np.linspace(0, 1, min(8, int(good.sum()) // 3) + 1))
        centres, med, lo, hi = [], [], [], []
        for a, b in zip(edges[:-1], edges[1:]):
            sel = good & (x >= a) & (x <= b)
            if sel.sum():
                centres.append(0.5 * (a + b))
                med.append(np.median(y[sel]))
                lo.append(np.percentile(y[sel], 10))
                hi.append(np.percentile(y[sel], 90))
        ax.plot(centres, med, color="#b3541e", lw=1.5)
        ax.fill_between(centres, lo, hi, color="#b3541e", alpha=0.15, lw=0)


def success_contrast(desc: dict, table: StudyTable) -> list[tuple[str, str, str]]:
    """What the successes and the failures (``metrics.success``) differ in: for each varied
    parameter and numeric table metric, its median and 10-90 % range over the successful cases
    and over the failed ones, as ``(name, successes, failures)``. Empty unless the finished cases
    hold both."""
    success = desc["metrics"]["success"]
    ok = [r for r in table.rows if r["status"] == "ok"]
    groups = ([r for r in ok if r.get(success)], [r for r in ok if not r.get(success)])
    if not all(groups):
        return []
    rows = []
    for key in dict.fromkeys(list(desc["parameters"]) + [m for m in desc["metrics"]["table"] if m != success]):
        cells = []
        for group in groups:
            v = np.array([_num(r.get(key)) for r in group], float)
            v = v[np.isfinite(v)]
            lo, mid, hi = np.percentile(v, [10, 50, 90]) if v.size else (math.nan,) * 3
            cells.append(f"{_fmt(float(mid))} ({_fmt(float(lo))} to {_fmt(float(hi))})" if v.size else "–")
        if cells != ["–", "–"]:
            rows.append((key, cells[0], cells[1]))
    return rows


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name)


# --- the page ------------------------------------------------------------------------------------
def _varied(desc: dict) -> list[tuple[str, str]]:
    labels = desc.get("labels", {})
    rows = []
    for k, v in desc["grid"].items():
        lab = labels.get(k) or labels.get(_axis_keys(desc, k)[0])
        rows.append((k + (f" ({lab})" if lab else ""), f"grid, {len(v)} values: {_fmt(v)}"))
    for k, d in desc["distributions"].items():
        args = ", ".join(f"{a} = {_fmt(b)}" for a, b in d.items() if a != "dist" and b is not None)
        rows.append((k + (f" ({labels[k]})" if k in labels else ""), f"{d['dist']} ({args}), {desc['draws']} draws"))
    if desc["repeats"] > 1:
        rows.append(("repeats", f"{desc['repeats']} (each with a new {desc['repeat_seed_key']})"))
    return rows


def _table_columns(desc: dict, table: StudyTable) -> list[str]:
    metrics = [m for m in desc["metrics"]["table"] if m in table.columns]
    return ["case"] + list(desc["parameters"]) + metrics + ["status", "wall_s"]


def write_report(study_dir) -> tuple[Path, Path]:
    """Write ``report.html`` and ``report.md`` (and ``figures/*.png``) into ``study_dir``."""
    out = Path(study_dir)
    desc = json.loads((out / "study.json").read_text())
    table = collect(out, desc)
    kept_path = out / "kept.json"
    kept = {int(k): v for k, v in json.loads(kept_path.read_text()).items()} if kept_path.exists() else {}
    figs = heatmaps(desc, table) + curves(desc, table)
    fdir = out / "figures"
    fdir.mkdir(exist_ok=True)
    for name, png, _ in figs:
        atomic_write_bytes(fdir / f"{name}.png", png)

    status = [r["status"] for r in table.rows]
    n_ok, n_failed, n_pending = status.count("ok"), status.count("failed"), status.count("pending")
    wall = np.nansum([r.get("wall_s", math.nan) for r in table.rows])
    success = desc["metrics"]["success"]
    n_succ = sum(bool(r.get(success)) for r in table.rows if r["status"] == "ok")
    title = f"Study {desc['name']}" + (f" (scale {desc['scale']})" if desc.get("scale") else "")
    rate = ""
    if n_ok:
        lo, hi = wilson_interval(n_succ, n_ok)
        rate = f" = {n_succ / n_ok:.0%} (95 % Wilson interval {lo:.0%}-{hi:.0%})"
    summary = (f"{len(table)} cases ({desc['unique_cases']} distinct): {n_ok} ok, {n_failed} failed,"
               f" {n_pending} not run; {success}: {n_succ} of {n_ok}{rate}; case wall time {wall:.1f} s in total")
    base = desc["base_problem"]
    setup = [("pipeline", desc["pipeline"]), ("base problem", f"{base.get('name', '')} — {base.get('description', '')}"),
             ("study file", desc["source"]), ("seed", str(desc["seed"]))]
    fixed = [(k, _fmt(v)) for k, v in desc.get("set", {}).items()]
    fixed += [(k, "(unset: the default)") for k in desc.get("unset", [])]
    cols = _table_columns(desc, table)
    by_case = {int(r["case"]): r for r in table.rows}
    case_keys = {c["case"]: c["key"] for c in desc["case_list"]}
    kept_items = []
    for idx, reasons in kept.items():
        png = out / "kept" / f"{case_keys[idx]}.png"
        if png.exists():
            kept_items.append((idx, reasons, png))
    failed = [r for r in table.rows if r["status"] == "failed"]
    contrast = success_contrast(desc, table)
    n_fail = n_ok - n_succ
    contrast_head = f"The {n_succ} cases with {success} against the {n_fail} without: median (10 % to 90 %)"

    # ---- HTML
    h = html.escape
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{h(title)}</title>",
             "<link rel='icon' href='data:,'>",
             "<meta name='viewport' content='width=device-width, initial-scale=1'>",
             f"<style>{_CSS}</style></head><body>", f"<h1>{h(title)}</h1>"]
    if desc.get("description"):
        parts.append(f"<p>{h(desc['description'])}</p>")
    parts.append(f"<p><b>{h(summary)}</b></p>")
    parts.append("<h2>What was varied</h2><table>")
    for k, v in _varied(desc):
        parts.append(f"<tr><td class='l'><code>{h(k)}</code></td><td class='l'>{h(v)}</td></tr>")
    parts.append("</table><h3>Setup</h3><table>")
    for k, v in setup + [(f"fixed: {k}", v) for k, v in fixed]:
        parts.append(f"<tr><td class='l'>{h(k)}</td><td class='l'>{h(v)}</td></tr>")
    parts.append("</table>")
    hm = [f for f in figs if f[0].startswith("heatmap_")]
    cv = [f for f in figs if f[0].startswith("curve_")]
    wanted = (desc["metrics"]["heatmap"] if len(desc["grid"]) >= 2 else []) + desc["metrics"]["plot"]
    drawn = {name.split("_", 1)[1] for name, _, _ in figs}
    empty = [m for m in dict.fromkeys(wanted) if _safe(m) not in drawn]
    note = f"Not drawn, no case has a value: {', '.join(empty)}." if empty else ""
    if note:
        parts.append(f"<p class='muted'>{h(note)}</p>")
    for head, group in (("Capture envelope", hm), ("Metrics versus parameters", cv)):
        if group:
            parts.append(f"<h2>{head}</h2>")
            for name, png, cap in group:
                b64 = base64.b64encode(png).decode()
                parts.append(f"<figure><img alt='{h(name)}' src='data:image/png;base64,{b64}'>"
                             f"<figcaption>{h(cap)}</figcaption></figure>")
    if contrast:
        parts.append(f"<h2>Successes against failures</h2><p class='muted'>{h(contrast_head)}</p><table>"
                     f"<tr><th class='l'></th><th>{h(success)}</th><th>not {h(success)}</th></tr>")
        for k, a, b in contrast:
            parts.append(f"<tr><td class='l'><code>{h(k)}</code></td><td>{h(a)}</td><td>{h(b)}</td></tr>")
        parts.append("</table>")
    if kept_items:
        parts.append("<h2>Kept cases</h2>")
        for idx, reasons, png in kept_items:
            r = by_case[idx]
            cap = f"case {idx} ({'; '.join(reasons)}): " + ", ".join(
                f"{k} = {_fmt(r.get(k))}" for k in list(desc["parameters"]) + desc["metrics"]["table"] if k in r)
            b64 = base64.b64encode(png.read_bytes()).decode()
            view = (f"; <a href='kept/{h(png.stem)}.html'>interactive 3-D view</a>"
                    if png.with_suffix(".html").exists() else "")
            parts.append(f"<figure><img alt='case {idx}' src='data:image/png;base64,{b64}'>"
                         f"<figcaption>{h(cap)}; trajectory: <code>kept/{h(png.stem)}.h5</code>{view}"
                         f"</figcaption></figure>")
    parts.append(f"<h2>Table</h2><p class='muted'>All columns (every metric): <code>results.csv</code>,"
                 f" <code>results.h5</code>.</p><div class='scroll'><table><tr>")
    parts.extend(f"<th class='{'l' if c == 'status' else ''}'>{h(c)}</th>" for c in cols)
    parts.append("</tr>")
    for r in table.rows[:MAX_TABLE_ROWS]:
        parts.append(f"<tr class='{h(r['status'])}'>" + "".join(
            f"<td class='{'l' if c == 'status' else ''}'>{h(_fmt(r.get(c)))}</td>" for c in cols) + "</tr>")
    parts.append("</table></div>")
    if len(table) > MAX_TABLE_ROWS:
        parts.append(f"<p class='muted'>First {MAX_TABLE_ROWS} of {len(table)} rows.</p>")
    if failed:
        parts.append("<h2>Failed cases</h2><table><tr><th>case</th><th class='l'>error</th></tr>")
        for r in failed:
            parts.append(f"<tr><td>{r['case']}</td><td class='l'>{h(r['error'])}</td></tr>")
        parts.append("</table>")
    parts.append("</body></html>")
    page = "\n".join(parts)
    atomic_write_bytes(out / "report.html", page.encode())

    # ---- Markdown
    md = [f"# {title}", ""]
    if desc.get("description"):
        md += [desc["description"], ""]
    md += [f"**{summary}**", "", "## What was varied", "", "| key | how |", "| --- | --- |"]
    md += [f"| `{k}` | {_md(v)} |" for k, v in _varied(desc)]
    md += ["", "### Setup", "", "| | |", "| --- | --- |"]
    md += [f"| {_md(k)} | {_md(v)} |" for k, v in setup + [(f"fixed: {k}", v) for k, v in fixed]]
    if note:
        md += ["", f"*{_md(note)}*"]
    for head, group in (("Capture envelope", hm), ("Metrics versus parameters", cv)):
        if group:
            md += ["", f"## {head}", ""]
            for name, _, cap in group:
                md += [f"![{name}](figures/{name}.png)", "", f"*{_md(cap)}*", ""]
    if contrast:
        md += ["", "## Successes against failures", "", f"*{_md(contrast_head)}*", "",
               f"| | {_md(success)} | not {_md(success)} |", "| --- | --- | --- |"]
        md += [f"| `{k}` | {_md(a)} | {_md(b)} |" for k, a, b in contrast]
    if kept_items:
        md += ["", "## Kept cases", ""]
        for idx, reasons, png in kept_items:
            view = f"; [interactive 3-D view](kept/{png.stem}.html)" if png.with_suffix(".html").exists() else ""
            md += [f"![case {idx}](kept/{png.name})", "", f"*case {idx} ({'; '.join(reasons)}); trajectory"
                                                          f" `kept/{png.stem}.h5`{view}*", ""]
    md += ["", "## Table", "", "All columns: `results.csv`, `results.h5`.", "",
           "| " + " | ".join(_md(c) for c in cols) + " |", "|" + " --- |" * len(cols)]
    md += ["| " + " | ".join(_md(_fmt(r.get(c))) for c in cols) + " |" for r in table.rows[:MAX_TABLE_ROWS]]
    if failed:
        md += ["", "## Failed cases", "", "| case | error |", "| --- | --- |"]
        md += [f"| {r['case']} | {_md(r['error'])} |" for r in failed]
    atomic_write_bytes(out / "report.md", ("\n".join(md) + "\n").encode())
    return out / "report.html", out / "report.md"


def _md(s) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")
