"""``report.html``: one self-contained page (inline CSS and SVG; no script, no request to any
network) for a maintenance engineer: the axles sorted by advisory and health, and each axle's
trend chart per mode (the compensated shift of every run, its baseline band, the smoothed level,
the WARN and ERROR floors and the forecast to the floor with its 90 % interval)."""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from datetime import datetime, timezone
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .engine import Assessment

__all__ = ["render_html"]

COLOURS = {"NONE": "#2e7d32", "WATCH": "#b08400", "INSPECT": "#e65100", "URGENT": "#c62828"}
DAY_S = 86400.0
W, H = 880, 230
ML, MR, MT, MB = 58, 14, 14, 30

CSS = """
body{font:14px/1.4 system-ui,-apple-system,'Segoe UI',Roboto,'DejaVu Sans',sans-serif;
margin:0;color:#1d2329;background:#f5f6f8}
header{background:#263238;color:#fff;padding:14px 24px}
header h1{margin:0;font-size:22px}header p{margin:4px 0 0;color:#cfd8dc}
main{padding:12px 24px 40px;max-width:1280px}
.counts span{display:inline-block;margin:8px 8px 0 0;padding:4px 10px;border-radius:4px;
color:#fff;font-weight:600}
table{border-collapse:collapse;width:100%;background:#fff;margin-top:14px;
box-shadow:0 1px 2px rgba(0,0,0,.15)}
th,td{padding:6px 8px;border-bottom:1px solid #e3e6ea;text-align:left;vertical-align:top}
th{background:#eceff1;font-size:12px;text-transform:uppercase;letter-spacing:.03em}
td.num{text-align:right;white-space:nowrap;font-variant-numeric:tabular-nums}
.badge{display:inline-block;min-width:64px;text-align:center;padding:2px 6px;border-radius:3px;
color:#fff;font-weight:700;font-size:12px}
.bar{display:inline-block;width:70px;height:9px;background:#e0e0e0;border-radius:2px;
margin-right:6px;vertical-align:middle}
.bar i{display:block;height:100%;border-radius:2px}
section.axle{background:#fff;margin-top:18px;padding:10px 16px 6px;
box-shadow:0 1px 2px rgba(0,0,0,.15)}
section.axle h2{font-size:17px;margin:4px 0}
section.axle p.ev{margin:4px 0 6px}
.meta{color:#546e7a;font-size:12px}
svg{display:block;margin:4px 0 10px}
svg text{font:11px system-ui,'DejaVu Sans',sans-serif;fill:#37474f}
a{color:#1565c0;text-decoration:none}
.legend{font-size:12px;color:#455a64;margin:2px 0 8px}
"""


def _day(t: float | None) -> str:
    if t is None or not math.isfinite(t):
        return ""
    return datetime.fromtimestamp(t, tz=timezone.utc).strftime("%Y-%m-%d")


def _iso_to_s(s: str | None) -> float | None:
    if not s:
        return None
    return datetime.fromisoformat(s.replace("Z", "+00:00")).timestamp()


def _badge(level: str) -> str:
    return f'<span class="badge" style="background:{COLOURS[level]}">{level}</span>'


def _fmt(x: float | None, fmt: str, none: str = "&ndash;") -> str:
    return none if x is None or not math.isfinite(x) else fmt.format(x)


def _dte(m: Mapping[str, Any]) -> str:
    d = m.get("days_to_error")
    lo, hi = m.get("days_to_error_interval") or [None, None]
    if d is None and lo is None:
        return "&ndash;"
    his = (
        "&infin;" if hi is None or not math.isfinite(hi)
        else "&gt;365" if hi > 365 else f"{hi:.0f}"
    )  # fmt: skip
    los = "?" if lo is None else f"{lo:.0f}"
    ds = "&ndash;" if d is None else f"{d:.0f}"
    return f"{ds} <span class='meta'>({los}&ndash;{his})</span>"


def _anchor(axle: str) -> str:
    return "ax-" + "".join(c if c.isalnum() else "-" for c in axle).strip("-")


def _thin(idx: NDArray[np.int64], most: int) -> NDArray[np.int64]:
    if idx.size <= most:
        return idx
    return idx[np.linspace(0, idx.size - 1, most).astype(np.int64)]


def _horizon(t_last: float, mode: Mapping[str, Any], t_end: float) -> float:
    """The chart's right end: the data, or the forecast (at most 120 days on) when ahead."""
    dte = mode.get("days_to_error")
    lo, hi = mode.get("days_to_error_interval") or [None, None]
    vals = [float(v) for v in (dte, lo, hi) if v is not None and math.isfinite(v) and v > 0]
    if not vals or dte is None or float(dte) <= 0:
        return t_end
    return max(t_end, t_last + (min(max(vals), 120.0) + 5.0) * DAY_S)


def _chart(rows: Mapping[str, NDArray[Any]], sel: NDArray[np.int64], mode: Mapping[str, Any],
           floor: float, t_end: float) -> str:  # fmt: skip
    """One mode's SVG: x calendar time, y the compensated shift [%]."""
    t = rows["start_time_s"][sel].astype(float)
    exp = rows["expected_hz"][sel].astype(float)
    shift = rows["shift_percent"][sel].astype(float)
    flag = rows["flag"][sel]
    level = 100.0 * rows["level_hz"][sel].astype(float) / exp
    band = 200.0 * rows["baseline_sigma_hz"][sel].astype(float) / exp
    t0 = float(np.min(t))
    last = int(sel.size - 1)
    dte = mode.get("days_to_error")
    lo, hi = mode.get("days_to_error_interval") or [None, None]
    t1 = max(t_end, t0 + DAY_S)
    finite = shift[np.isfinite(shift)]
    core = finite[(flag[np.isfinite(shift)] != "outlier")] if finite.size else finite
    ymin = min(-floor * 1.25, float(np.percentile(core, 0.5)) if core.size else 0.0)
    ymax = max(0.25, float(np.percentile(core, 99.5)) if core.size else 0.0)
    ymin, ymax = max(ymin, -3.0), min(ymax, 3.0)
    pw, ph = W - ML - MR, H - MT - MB

    def xpos(v: NDArray[np.float64] | float) -> NDArray[np.float64]:
        return np.asarray(ML + (np.asarray(v) - t0) / (t1 - t0) * pw, dtype=float)

    def ypos(v: NDArray[np.float64] | float) -> NDArray[np.float64]:
        vv = np.clip(np.asarray(v, dtype=float), ymin, ymax)
        return np.asarray(MT + (ymax - vv) / (ymax - ymin) * ph, dtype=float)

    out = [f'<svg width="{W}" height="{H}" viewBox="0 0 {W} {H}" role="img" '
           f'aria-label="{html.escape(str(mode["mode"]))} trend">',
           f'<rect x="{ML}" y="{MT}" width="{pw}" height="{ph}" fill="#fafbfc" '
           'stroke="#cfd8dc"/>']  # fmt: skip
    # y grid and labels
    step = 0.1 if ymax - ymin <= 1.2 else (0.2 if ymax - ymin <= 2.5 else 0.5)
    g = math.ceil(ymin / step) * step
    while g <= ymax + 1e-9:
        y = float(ypos(g))
        out.append(f'<line x1="{ML}" x2="{ML + pw}" y1="{y:.1f}" y2="{y:.1f}" '
                   f'stroke="{"#90a4ae" if abs(g) < 1e-9 else "#eceff1"}"/>')  # fmt: skip
        label = round(g, 6) + 0.0
        out.append(f'<text x="{ML - 6}" y="{y + 4:.1f}" text-anchor="end">{label:+.1f} %</text>')
        g += step
    # x grid: months
    d = datetime.fromtimestamp(t0, tz=timezone.utc).replace(day=1, hour=0, minute=0, second=0)
    months = []
    while d.timestamp() <= t1:
        if d.timestamp() >= t0:
            months.append(d)
        d = d.replace(year=d.year + (d.month == 12), month=d.month % 12 + 1)
    every = max(1, math.ceil(len(months) / 12))
    for i, m in enumerate(months):
        x = float(xpos(m.timestamp()))
        out.append(f'<line x1="{x:.1f}" x2="{x:.1f}" y1="{MT}" y2="{MT + ph}" stroke="#eceff1"/>')
        if i % every == 0:
            out.append(f'<text x="{x + 2:.1f}" y="{H - 10}">{m.strftime("%b %Y")}</text>')
    # baseline band (+- 2 baseline sigma), thinned
    bi = _thin(np.flatnonzero(np.isfinite(band)), 300)
    if bi.size > 1:
        xs, up, dn = xpos(t[bi]), ypos(band[bi]), ypos(-band[bi])
        pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(xs, up, strict=True))
        pts += " " + " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(xs[::-1], dn[::-1], strict=True))
        out.append(f'<polygon points="{pts}" fill="#90caf9" fill-opacity="0.45" stroke="none">'
                   "<title>baseline band: +-2 sigma of the compensated baseline</title>"
                   "</polygon>")  # fmt: skip
    # WARN and ERROR floors
    for v, colour, text in ((-floor / 2, "#f9a825", "WARN"), (-floor, "#c62828", "ERROR floor")):
        if ymin <= v <= ymax:
            y = float(ypos(v))
            out.append(f'<line x1="{ML}" x2="{ML + pw}" y1="{y:.1f}" y2="{y:.1f}" '
                       f'stroke="{colour}" stroke-width="1.5" stroke-dasharray="6 4"/>'
                       f'<text x="{ML + pw - 4}" y="{y - 4:.1f}" text-anchor="end" '
                       f'style="fill:{colour}">{text} {v:+.1f} %</text>')  # fmt: skip
    # runs: one path of dots per kind
    kinds = (("used", "#37474f", 3.2, "runs"), ("commissioning", "#1e88e5", 3.6, "commissioning"),
             ("outlier", "#d32f2f", 3.6, "outliers (not used)"))  # fmt: skip
    for kind, colour, width, what in kinds:
        k = np.flatnonzero((flag == kind) & np.isfinite(shift))
        if k.size == 0:
            continue
        xs, ys = xpos(t[k]), ypos(shift[k])
        dpath = "".join(f"M{a:.1f} {b:.1f}h0" for a, b in zip(xs, ys, strict=True))
        out.append(f'<path d="{dpath}" stroke="{colour}" stroke-width="{width}" '
                   f'stroke-linecap="round" fill="none" opacity="0.8"><title>{what}: '
                   f'{k.size}</title></path>')  # fmt: skip
    # runs without an estimate: ticks at the bottom
    k = np.flatnonzero(np.isin(flag, ["stale", "missing", "rejected"]))
    if k.size:
        xs = xpos(t[k])
        dpath = "".join(f"M{a:.1f} {MT + ph}v-5" for a in xs)
        out.append(f'<path d="{dpath}" stroke="#9e9e9e" stroke-width="1" fill="none">'
                   f'<title>runs without an estimate: {k.size}</title></path>')  # fmt: skip
    # smoothed level (the trend fit's level at each run)
    li = _thin(np.flatnonzero(np.isfinite(level)), 400)
    if li.size > 1:
        gap = np.r_[True, np.diff(t[li]) > 3 * DAY_S]  # no line across gaps
        xy = zip(gap, xpos(t[li]), ypos(level[li]), strict=True)
        dpath = "".join(f"{'M' if g else 'L'}{a:.1f} {b:.1f}" for g, a, b in xy)
        out.append(
            f'<path d="{dpath}" fill="none" stroke="#6a1b9a" stroke-width="2">'
            "<title>level: the trend fit at each run</title></path>"
        )
    # forecast to the floor, and its 90 % interval on the floor line
    lv = float(level[last]) if math.isfinite(float(level[last])) else None
    if dte is not None and lv is not None and dte > 0:
        xa, ya = float(xpos(t[last])), float(ypos(lv))
        xb, yb = float(xpos(t[last] + dte * DAY_S)), float(ypos(-floor))
        out.append(f'<line x1="{xa:.1f}" y1="{ya:.1f}" x2="{xb:.1f}" y2="{yb:.1f}" '
                   'stroke="#6a1b9a" stroke-width="2" stroke-dasharray="4 3"><title>forecast: '
                   f'the floor in {dte:.0f} days</title></line>')  # fmt: skip
    if lo is not None:
        hi_t = t1 if hi is None or not math.isfinite(hi) else t[last] + hi * DAY_S
        xa, xb = float(xpos(t[last] + lo * DAY_S)), float(xpos(min(hi_t, t1)))
        y = float(ypos(-floor))
        his = "open" if hi is None or not math.isfinite(hi) else f"{hi:.0f}"
        out.append(f'<rect x="{xa:.1f}" y="{y - 5:.1f}" width="{max(xb - xa, 2):.1f}" height="10" '
                   f'fill="#c62828" fill-opacity="0.35"><title>90 % interval of the day the '
                   f'floor is reached: {lo:.0f} to {his} days</title></rect>')  # fmt: skip
    out.append(f'<line x1="{float(xpos(t[last])):.1f}" x2="{float(xpos(t[last])):.1f}" y1="{MT}" '
               f'y2="{MT + ph}" stroke="#78909c" stroke-dasharray="2 3"/>')  # fmt: skip
    out.append(f'<text x="{ML + 6}" y="{MT + 14}" style="font-weight:700">'
               f'{html.escape(str(mode["mode"]))}</text>')  # fmt: skip
    out.append(f'<text x="{ML - 50}" y="{MT + ph / 2:.0f}" transform="rotate(-90 {ML - 46} '
               f'{MT + ph / 2:.0f})" text-anchor="middle">shift [%]</text>')  # fmt: skip
    out.append("</svg>")
    return "".join(out)


def render_html(a: Assessment, sources: Sequence[str] = ()) -> str:
    """The page (module docstring)."""
    rows = a.rows
    floor = a.config.floor_percent
    axle = rows["axle"].astype(str)
    mode = rows["mode"].astype(str)
    key = np.char.add(np.char.add(axle, "|"), mode)
    bounds: dict[str, NDArray[np.int64]] = {}
    if key.size:
        change = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        ends = np.r_[change[1:], key.size]
        for s0, s1 in zip(change, ends, strict=True):
            bounds[str(key[s0])] = np.arange(s0, s1)
    t_end = float(np.max(rows["start_time_s"])) if key.size else 0.0
    counts = {lv: sum(1 for x in a.axles if x["advisory"] == lv) for lv in COLOURS}
    gen = datetime.now(tz=timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    src = ", ".join(html.escape(s) for s in sources)
    parts = ['<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">',
             '<meta name="viewport" content="width=device-width, initial-scale=1">',
             "<title>Wheelset health</title><style>", CSS, "</style></head><body>",
             "<header><h1>Wheelset health</h1>",
             f"<p>{len(a.axles)} axles, {a.counts.get('rows', 0)} rows"
             f"{' from ' + src if src else ''}; last run {_day(t_end)}; generated {gen}</p>"
             "</header><main>"]  # fmt: skip
    parts.append('<div class="counts">')
    for lv, n in counts.items():
        parts.append(f'<span style="background:{COLOURS[lv]}">{lv} {n}</span>')
    parts.append("</div>")
    parts.append(
        "<p class='meta'>Each mode's frequency is compared with the value its own "
        "commissioning predicts at the run's temperature and speed; a robust CUSUM accumulates "
        f"the fall. ERROR floor {floor:g} %. Days to the floor: forecast from the last "
        f"{a.config.window_days:g} days, with the 90 % interval in brackets.</p>"
    )
    parts.append(
        '<table id="axles"><thead><tr><th>Axle</th><th>Advisory</th><th>Since</th>'
        "<th>Health</th><th>Shift [%]<br>mode_1 / mode_2</th><th>Days to floor</th>"
        "<th>Evidence</th></tr></thead>"
        "<tbody>"
    )
    for ax in a.axles:
        hi = ax["health_index"]
        colour = COLOURS[ax["advisory"]]
        bar = (f'<span class="bar"><i style="width:{100 * hi:.0f}%;background:{colour}"></i>'
               f"</span>{hi:.2f}") if hi is not None else "not judged"  # fmt: skip
        shifts = " / ".join(_fmt(m["shift_percent"], "{:+.2f}") for m in ax["modes"])
        worst = min(
            ax["modes"],
            key=lambda m: m["days_to_error"] if m["days_to_error"] is not None else math.inf,
        )
        parts.append(
            f'<tr class="axle-row" data-advisory="{ax["advisory"]}">'
            f'<td><a href="#{_anchor(ax["axle"])}">{html.escape(ax["axle"])}</a></td>'
            f"<td>{_badge(ax['advisory'])}</td>"
            f"<td class='num'>{_day(_iso_to_s(ax['since'])) if ax['advisory'] != 'NONE' else ''}"
            f"</td><td class='num'>{bar}</td><td class='num'>{shifts}</td>"
            f"<td class='num'>{_dte(worst) if ax['advisory'] != 'NONE' else '&ndash;'}</td>"
            f"<td>{html.escape(ax['evidence'])}</td></tr>"
        )
    parts.append("</tbody></table>")
    parts.append(
        '<p class="legend">Charts: <b style="color:#37474f">&#9679;</b> runs (compensated '
        'shift), <b style="color:#1e88e5">&#9679;</b> commissioning, '
        '<b style="color:#d32f2f">&#9679;</b> outliers (not used), blue band: &plusmn;2 sigma '
        'of the compensated baseline, <b style="color:#6a1b9a">&#9473;</b> level (trend fit) '
        "and its forecast (dashed), red bar: 90 % interval of the day the ERROR floor is "
        "reached, grey ticks: runs without an estimate.</p>"
    )
    for ax in a.axles:
        parts.append(
            f'<section class="axle" id="{_anchor(ax["axle"])}"><h2>{html.escape(ax["axle"])} '
            f"{_badge(ax['advisory'])}</h2><p class='ev'>{html.escape(ax['evidence'])}</p>"
        )
        horizon = t_end
        for m in ax["modes"]:
            sel = bounds.get(f"{ax['axle']}|{m['mode']}")
            if sel is not None and sel.size:
                horizon = max(horizon, _horizon(float(rows["start_time_s"][sel[-1]]), m, t_end))
        for m in ax["modes"]:
            sel = bounds.get(f"{ax['axle']}|{m['mode']}")
            if sel is None or sel.size == 0:
                continue
            comp = m.get("compensation") or {}
            parts.append(
                f"<div class='meta'>{html.escape(m['mode'])}: baseline "
                f"{_fmt(m['baseline_hz'], '{:.3f}')} Hz, trend "
                f"{_fmt(m['trend_hz_per_day'], '{:+.4f}')} Hz/day, CUSUM "
                f"{_fmt(m['cusum'], '{:.1f}')} (WATCH {_fmt(m['watch_threshold'], '{:.1f}')}, "
                f"INSPECT {_fmt(m['inspect_threshold'], '{:.1f}')}), {m['runs_used']} runs used, "
                f"{m['outliers']} outliers, {m['no_estimate']} without an estimate, "
                f"temperature-compensated: {'yes' if comp.get('temperature') else 'no'}</div>"
            )
            parts.append(_chart(rows, sel, m, floor, horizon))
        parts.append("</section>")
    parts.append("</main></body></html>\n")
    return "".join(parts)
