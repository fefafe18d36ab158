"""What the commands print for people: where the output went and its few headline figures.

Numbers are shown in the units people read (mm, deg, us), missing values as "n/a",
counts as integers. The files a command writes are not touched here.
"""

from __future__ import annotations

import math
from pathlib import Path

__all__ = ["compare_headline", "fmt", "run_summary"]

# Update kinds of latency_us_by_kind, in the order and the words of the summary line.
_KINDS = {"VisionSample": "vision", "GyroSample": "gyro", "EncoderSample": "encoder"}


def fmt(value, digits: int = 3, scale: float = 1.0) -> str:
    """One figure for the console: "n/a" for None/NaN/inf/a missing value, an integral
    number as an integer, else ``value * scale`` with ``digits`` significant digits."""
    if value is None:
        return "n/a"
    if isinstance(value, bool) or not isinstance(value, int | float):
        return str(value)
    if not math.isfinite(value):
        return "n/a"
    v = value * scale
    if isinstance(value, int) or float(v).is_integer():
        return str(int(v))
    if abs(v) >= 10 ** (digits - 1):
        return f"{v:.0f}"
    return f"{v:.{digits}g}"


def _with_unit(value, unit: str, scale: float = 1.0) -> str:
    """``fmt(value)`` and its unit, or just "n/a"."""
    text = fmt(value, scale=scale)
    return text if text == "n/a" else f"{text} {unit}"


def _by_kind_from_file(out_dir: Path) -> dict[str, dict]:
    """latency_us_by_kind computed from OUT/latency.npz (a log without ground truth has
    no such metric); {} without the file."""
    import numpy as np

    from graphnav.runtime.metrics import latency_stats_us

    path = Path(out_dir) / "latency.npz"
    if not path.is_file():
        return {}
    with np.load(path, allow_pickle=False) as data:
        if "kind" not in data.files:
            return {}
        lat, kinds = data["latency_s"], data["kind"]
    return {str(k): latency_stats_us(lat[kinds == k]) for k in sorted(set(kinds.tolist()))}


def _latency_line(result: dict, out_dir: Path) -> str | None:
    """Latency per update kind [µs]: median, p95 and count; the smoother's vision
    updates apart from the samples it only buffers. None when not recorded."""
    by_kind = result.get("latency_us_by_kind") or _by_kind_from_file(out_dir)
    parts = []
    for kind in sorted(by_kind, key=lambda k: (list(_KINDS).index(k) if k in _KINDS else 9, k)):
        s = by_kind[kind]
        parts.append(
            f"{_KINDS.get(kind, kind)} median {fmt(s.get('median'))} p95 {fmt(s.get('p95'))} "
            f"(n {fmt(s.get('n'))})"
        )
    if not parts and result.get("latency_us"):
        s = result["latency_us"]
        parts.append(
            f"all median {fmt(s.get('median'))} p95 {fmt(s.get('p95'))} (n {fmt(s.get('n'))})"
        )
    return "latency per update [µs]: " + "; ".join(parts) if parts else None


def run_summary(result: dict, out_dir: Path) -> list[str]:
    """The console lines of one run or replay: "wrote DIR", then RMS L2 and theta (or,
    without ground truth, the final pose and the distance), then latency per kind."""
    lines = [f"wrote {out_dir}"]
    head = f"{result.get('backend', '?')}, seed {fmt(result.get('seed'))}: "
    head += _with_unit(result.get("duration_s"), "s")
    if result.get("ground_truth") is False:
        head += (
            f", {_with_unit(result.get('estimated_distance_m'), 'm')} estimated distance; "
            f"final pose x {_with_unit(result.get('final_x_m'), 'm')}, y "
            f"{_with_unit(result.get('final_y_m'), 'm')}, theta "
            f"{_with_unit(result.get('final_theta_rad'), 'deg', 180 / math.pi)} "
            "(no ground truth)"
        )
    else:
        head += (
            f", {_with_unit(result.get('distance_m'), 'm')} driven; RMS L2 "
            f"{_with_unit(result.get('rms_l2_m'), 'mm', 1000)}, RMS theta "
            f"{_with_unit(result.get('rms_theta_deg'), 'deg')}; path lateral RMS "
            f"{_with_unit(result.get('path_rms_lateral_m'), 'mm', 1000)}"
        )
    head += f"; d* {_with_unit(result.get('depth_final_m'), 'm')}"
    lines.append(head)
    latency = _latency_line(result, out_dir)
    return lines + ([latency] if latency else [])


def compare_headline(report_text: str, report_path: Path) -> list[str]:
    """The head of a comparison's report.md for the console: its header, the ratio and
    paired lines and the side-by-side table (up to the first section after it), its
    warnings, and the path of the whole report."""
    lines = report_text.splitlines()
    out: list[str] = []
    seen_table = False
    for line in lines:
        if line.startswith("#") and seen_table:
            break
        seen_table = seen_table or line.startswith("|")
        out.append(line)
    while out and not out[-1].strip():
        out.pop()
    out += [line for line in lines if line.startswith("Warning:")]
    return out + ["", f"report: {report_path}"]
