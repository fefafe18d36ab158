"""Benchmark (slow): recording cost and file size of a made-up run, printed as a table.

Run: ``.venv/bin/python -m pytest tests/recording/test_recording_bench.py -m slow -s``.
CPU times are process CPU (all threads, including Rerun's encoder/writer threads)
per simulated second; the session itself (image synthesis) stands in for the loop.
Only the file size is asserted (extrapolated to 180 s against the 200 MB budget).
"""

from __future__ import annotations

import time

import pytest
from recording_session import run_session

from graphnav.recording.recorder import NullRecorder, Recorder, RecordingOptions, verify_rrd

DURATION_S = 30.0


@pytest.mark.slow
def test_recording_cost_and_size(tmp_path) -> None:
    c0 = time.process_time()
    run_session(NullRecorder(), DURATION_S)
    cpu_off_s = time.process_time() - c0
    rows = []
    for label, options in (
        ("default", RecordingOptions()),
        ("every frame, no cap", RecordingOptions(image_every=1, image_kbytes_per_s=0.0)),
    ):
        path = tmp_path / f"{label.replace(' ', '_').replace(',', '')}.rrd"
        c0 = time.process_time()
        with Recorder.create(path, options=options) as rec:
            run_session(rec, DURATION_S)
        cpu_on_s = time.process_time() - c0
        verify_rrd(path)
        size_mb = path.stat().st_size / 1e6
        rows.append((label, cpu_off_s, cpu_on_s, size_mb, size_mb * 180.0 / DURATION_S))
    print(f"\n{DURATION_S:.0f} s made-up session (30 Hz 640x480 camera, 2 back-ends)")
    print(f"{'options':22s} {'cpu off':>9s} {'cpu on':>9s} {'+cpu':>7s} {'MB':>7s} {'MB@180s':>8s}")
    for label, off, on, mb, mb180 in rows:
        extra = 100.0 * (on - off) / off
        print(f"{label:22s} {off:8.1f}s {on:8.1f}s {extra:6.0f}% {mb:7.1f} {mb180:8.1f}")
    assert rows[0][4] < 200.0
