"""The fleet's pictures and words: ``trend/<axle>.png`` and ``summary.md`` from the table."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from .table import axle_slug, sort_key

__all__ = ["write_summary", "write_trends"]

FLAGS = ("WARN", "ERROR")
STATUS_STYLE = {
    "OK": ("tab:green", "o"),
    "WARN": ("tab:orange", "^"),
    "ERROR": ("tab:red", "X"),
}


def _by_axle(rows: Sequence[Mapping[str, Any]]) -> dict[str, list[Mapping[str, Any]]]:
    out: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    for r in sorted(rows, key=sort_key):
        if r.get("error") is None and r.get("mode") is not None:
            out[str(r["axle"])].append(r)
    return dict(out)


def _when(t: float | None) -> datetime | None:
    return None if t is None else datetime.fromtimestamp(t, tz=timezone.utc)


def _fit_time_axis(ax: Any, starts: Sequence[float | None]) -> None:
    """Calendar limits that fit the runs: their span plus 5 % each side, at least a minute
    (matplotlib widens a single time, or a few seconds, to years: 1968-1972 for runs at 100 s
    after the epoch)."""
    ts = [float(t) for t in starts if t is not None and math.isfinite(t)]
    if not ts:
        return
    lo, hi = min(ts), max(ts)
    pad = max(0.05 * (hi - lo), 60.0)
    ax.set_xlim(_when(lo - pad), _when(hi + pad))


def write_trends(folder: Path, rows: Sequence[Mapping[str, Any]]) -> list[Path]:
    """One PNG per axle: each mode's frequency over calendar time with its sigma (error bars,
    1 sigma), the baseline and its band (+- 2 sigma of the baseline), the flags (colour and
    marker by status; hollow: commissioning runs; grey lines: runs without an estimate)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for axle, arows in _by_axle(rows).items():
        modes = sorted({str(r["mode"]) for r in arows})
        fig, axes = plt.subplots(len(modes), 1, figsize=(9, 2.6 * len(modes) + 0.8), sharex=True)
        axes = [axes] if len(modes) == 1 else list(axes)
        wid = arows[0].get("wheelset_id")
        for ax, mode in zip(axes, modes, strict=True):
            mr = [r for r in arows if r["mode"] == mode and r.get("start_time_s") is not None]
            t = [_when(r["start_time_s"]) for r in mr]
            base = [r.get("baseline_hz") for r in mr]
            bsig = [r.get("baseline_sigma_hz") or 0.0 for r in mr]
            if any(b is not None for b in base):
                bt = [ti for ti, b in zip(t, base, strict=True) if b is not None]
                bv = [b for b in base if b is not None]
                bs = [s for s, b in zip(bsig, base, strict=True) if b is not None]
                ax.step(bt, bv, where="post", color="0.3", lw=1, label="baseline")
                ax.fill_between(
                    bt,
                    [b - 2 * s for b, s in zip(bv, bs, strict=True)],
                    [b + 2 * s for b, s in zip(bv, bs, strict=True)],
                    step="post",
                    color="0.6",
                    alpha=0.3,
                    lw=0,
                    label="baseline +- 2 sigma",
                )
            for status, (colour, marker) in STATUS_STYLE.items():
                for comm in (False, True):
                    sel = [
                        r
                        for r in mr
                        if r.get("status") == status
                        and r.get("frequency_hz") is not None
                        and bool(r.get("commissioning")) == comm
                    ]
                    if not sel:
                        continue
                    ax.errorbar(
                        [_when(r["start_time_s"]) for r in sel],
                        [r["frequency_hz"] for r in sel],
                        yerr=[r.get("sigma_hz") or 0.0 for r in sel],
                        fmt=marker,
                        color=colour,
                        mfc="none" if comm else colour,
                        ms=6,
                        capsize=2,
                        label=f"{status}{' (commissioning)' if comm else ''}",
                    )
            for r in mr:
                if r.get("frequency_hz") is None:
                    ax.axvline(_when(r["start_time_s"]), color="0.7", lw=0.8, ls=":")
            methods = sorted({str(r.get("method")) for r in mr})
            ax.ticklabel_format(axis="y", useOffset=False)
            ax.set_ylabel(f"{mode} [Hz]")
            ax.set_title(f"{mode} ({', '.join(methods)})", fontsize=9, loc="left")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="best")
        _fit_time_axis(axes[-1], [r.get("start_time_s") for r in arows])
        axes[-1].set_xlabel("data start (UTC)")
        fig.suptitle(f"axle {axle} (wheelset {wid}): {len({r['bag'] for r in arows})} runs")
        fig.autofmt_xdate()
        fig.tight_layout()
        p = folder / f"{axle_slug(axle)}.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    return paths


def _f(x: Any, fmt: str) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def _bag_name(row: Mapping[str, Any]) -> str:
    """The bag of a row as the table shows it: its name, with its parent (``later/later.mcap``
    and ``run7`` are told apart), ``|`` escaped for Markdown."""
    bag = row.get("bag")
    if not bag:
        return "-"
    p = Path(str(bag))
    return str(Path(p.parent.name) / p.name).replace("|", "\\|")


def _latest_table(axles: Mapping[str, list[Mapping[str, Any]]]) -> list[str]:
    lines = [
        "| axle | wheelset id | bag | latest run (UTC) | mode | method | frequency [Hz] "
        "| sigma [Hz] | baseline [Hz] | shift [%] | z | status | runs flagged |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for axle, rows in axles.items():
        last_t = max(r.get("start_time_s") or -math.inf for r in rows)
        latest = [r for r in rows if (r.get("start_time_s") or -math.inf) == last_t]
        for r in latest:
            mode_rows = [q for q in rows if q["mode"] == r["mode"]]
            flagged = sum(q.get("status") in FLAGS for q in mode_rows)
            when = _when(r.get("start_time_s"))
            lines.append(
                f"| {axle} | {r.get('wheelset_id')} | {_bag_name(r)} | "
                f"{when.strftime('%Y-%m-%d %H:%M:%S') if when else '-'} | {r['mode']} | "
                f"{r.get('method')} | {_f(r.get('frequency_hz'), '{:.4f}')} | "
                f"{_f(r.get('sigma_hz'), '{:.4f}')} | {_f(r.get('baseline_hz'), '{:.4f}')} | "
                f"{_f(r.get('shift_percent'), '{:+.3f}')} | {_f(r.get('z'), '{:.1f}')} | "
                f"{r.get('status')}{' (' + str(r['reason']) + ')' if r.get('reason') else ''}"
                f" | {flagged} of {len(mode_rows)} |"
            )
    return lines


def write_summary(
    path: Path, rows: Sequence[Mapping[str, Any]], result: Any, notes: Sequence[str]
) -> None:
    """``summary.md``: the axles whose latest run is flagged, every axle's latest numbers,
    the failed inputs, notes (baselines missing, duplicate bags)."""
    axles = _by_axle(rows)

    def latest_flagged(rs: list[Mapping[str, Any]]) -> bool:
        last_t = max(r.get("start_time_s") or -math.inf for r in rs)
        return any(
            r.get("status") in FLAGS for r in rs if (r.get("start_time_s") or -math.inf) == last_t
        )

    flagged = {a: rs for a, rs in axles.items() if latest_flagged(rs)}
    failed = [r for r in rows if r.get("error")]
    n_runs = len({(r.get("bag_hash"), r.get("axle")) for r in rows if r.get("error") is None})
    lines = [
        "# Fleet summary",
        "",
        f"{len(axles)} axles, {n_runs} bag x axle runs, {len(failed)} failed inputs.",
        "",
        f"## Axles flagged ({len(flagged)}): latest run WARN or ERROR",
        "",
    ]
    lines += _latest_table(flagged) if flagged else ["None."]
    lines += ["", "## All axles: latest run", ""]
    lines += _latest_table(axles) if axles else ["None."]
    if failed:
        lines += ["", f"## Failed inputs ({len(failed)})", ""]
        lines += [f"- {r['error']}" for r in sorted(failed, key=lambda r: str(r.get("bag")))]
    extra = list(notes) + [
        f"{dup}: same content as {orig} (processed once)" for dup, orig in result.duplicates
    ]
    if extra:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in extra]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
