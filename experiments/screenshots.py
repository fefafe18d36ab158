"""Screenshots of the Rerun web viewer, without its chrome, for the docs (docs/images/).

Runs a short closed loop with the smoother (``--rerun``: camera, factor graph) and
replays its log through the EKF and the smoother into one recording (world view and
time series of both back-ends); then, per view, writes a one-view blueprint with the
viewer's panels hidden, serves the recording and the blueprint with ``rerun
--serve-web``, opens the web viewer in headless Chromium driven by Playwright and saves
a PNG, cropped by ``--crop`` px at the top and bottom (any notice the viewer draws
there).

Needs the ``docs`` extra (``pip install -e '.[docs]'``: playwright) and Debian's
chromium (``apt-get install chromium``); Playwright's own browsers are not used.
Never spawns a desktop viewer.

    python experiments/screenshots.py [--out docs/images] [--duration 8] [--wait 45]
    python experiments/screenshots.py --out docs/images --mcap run.mcap --wait 60
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from graphnav.config.packaged import CONFIG_DIR  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
VIEWS = ("world", "camera", "graph", "series")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync",
                 # WebGL 2 in software (the viewer needs it; no GPU here)
                 "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]  # fmt: skip


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rerun_cli() -> str:
    exe = Path(sys.executable).parent / "rerun"
    return str(exe) if exe.exists() else (shutil.which("rerun") or "rerun")


def record_run(out_dir: Path, duration_s: float) -> tuple[Path, str]:
    """A short closed-loop smoother run with a recording; (rrd path, application id).
    Its run log is ``out_dir/run``."""
    from graphnav import config as config_mod
    from graphnav.runtime.closed_loop import run_closed_loop

    cfg = config_mod.load(CONFIG_DIR / "default.toml")
    cfg = config_mod.apply_overrides(
        cfg, [f"run.closed_loop_max_s={duration_s}", 'estimator.backend="smoother"']
    )
    rrd = out_dir / "run.rrd"
    run_closed_loop(cfg, out_dir / "run", rerun_path=rrd, progress=False)
    return rrd, f"graphnav-smoother-{cfg.run.seed}"


def record_replay(out_dir: Path, backends: tuple[str, ...] = ("ekf", "smoother")):
    """The run log ``out_dir/run`` replayed through ``backends`` into one recording
    (``graphnav replay --backend ekf,smoother``); (rrd path, application id)."""
    from graphnav.runtime.replay import replay_many

    rrd = out_dir / "both.rrd"
    replay_many(out_dir / "run", backends, out_dir / "replay", rerun_path=rrd, progress=False)
    return rrd, f"graphnav-replay-{'-'.join(backends)}"


def crop(png: Path, top_px: int, bottom_px: int) -> None:
    """Cut ``top_px`` and ``bottom_px`` rows off a PNG, in place."""
    import cv2

    img = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(png), img[top_px : img.shape[0] - bottom_px])


@contextlib.contextmanager
def serve(rrd: Path, rbl: Path | None = None):
    """``rerun --serve-web`` of a recording (.rrd, or an .mcap: Rerun's own MCAP
    importer) and a blueprint; yields the viewer URL."""
    web, grpc = _free_port(), _free_port()
    env = dict(os.environ, RERUN_TELEMETRY_ENABLED="false")
    cmd = [_rerun_cli(), "--serve-web", "--web-viewer-port", str(web), "--port", str(grpc),
           str(rrd)] + ([str(rbl)] if rbl else [])  # fmt: skip
    # Own process group: the `rerun` entry point starts the viewer binary as a child,
    # and both must end with the screenshot.
    proc = subprocess.Popen(
        cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        deadline = time.time() + 30
        while time.time() < deadline:
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", web), 1):
                break
            if proc.poll() is not None:
                raise RuntimeError(f"rerun --serve-web exited: {proc.stderr.read().decode()}")
            time.sleep(0.3)
        yield f"http://127.0.0.1:{web}/?url=rerun%2Bhttp://127.0.0.1:{grpc}/proxy"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(10)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)


def screenshot(url: str, png: Path, wait_s: float, size: tuple[int, int]) -> None:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": size[0], "height": size[1]})
        page.goto(url)
        page.wait_for_timeout(wait_s * 1000)
        # The software rasterizer is slow: give the capture itself time as well.
        page.screenshot(path=str(png), timeout=180_000)
        browser.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/images", help="folder for the PNGs")
    ap.add_argument("--duration", type=float, default=8.0, help="simulated seconds")
    ap.add_argument("--wait", type=float, default=45.0, help="seconds to let the viewer load")
    ap.add_argument("--views", default=",".join(VIEWS))
    ap.add_argument("--size", default="1200x760", help="viewport WxH in px")
    ap.add_argument("--crop", default="0,0", help="px cut off at the top,bottom of each PNG")
    ap.add_argument(
        "--mcap",
        default=None,
        help="instead: a `graphnav export` MCAP, opened with Rerun's MCAP importer "
        "(writes OUT/rerun_mcap.png)",
    )
    args = ap.parse_args(argv)
    from graphnav.recording.recorder import save_blueprint, single_view_blueprint

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    size = tuple(int(v) for v in args.size.split("x"))
    if args.mcap:
        with serve(Path(args.mcap)) as url:
            png = out / "rerun_mcap.png"
            screenshot(url, png, args.wait, size)
            print(f"{png}: {png.stat().st_size // 1024} KB")
        return 0
    top, bottom = (int(v) for v in args.crop.split(","))
    with tempfile.TemporaryDirectory(prefix="graphnav-shots-") as tmp:
        closed_loop = record_run(Path(tmp), args.duration)
        both = record_replay(Path(tmp))
        for view in args.views.split(","):
            rrd, app_id = both if view in ("world", "series") else closed_loop
            rbl = save_blueprint(single_view_blueprint(view), app_id, Path(tmp) / f"{view}.rbl")
            with serve(rrd, rbl) as url:
                png = out / f"rerun_{view}.png"
                screenshot(url, png, args.wait, size)
                crop(png, top, bottom)
                print(f"{png}: {png.stat().st_size // 1024} KB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
