"""The review as a reviewer sees it: the fixture's recording in Rerun's own web viewer.

Writes the shipped fixture's recording (`hgobs identify --rrd`), serves it with Rerun's
web viewer on 127.0.0.1, loads it in headless Chromium (software rasterizer), takes a
screenshot of each joint's tab through the DevTools protocol, and fails (exit 1) when a
panel of the default blueprint is blank. The first tab's screenshot is docs/review.png.

    pip install . && apt-get install chromium   (Debian; any Chromium or Chrome will do)
    python docs/render_review.py [--out docs/review.png] [--wait 25]

A panel's rectangle follows from the blueprint's shares (side panels collapsed); a
panel is blank when its inner part (a margin of 12% kept clear of titles and axes)
holds too little of what its kind draws: a time series, coloured lines; the summary,
dark text; the robot, light pixels on its dark background.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parents[1]
LOG = ROOT / "fixtures" / "planar2" / "log.mcap"
SIZE = (1800, 1100)  # window [px]
TOP_PX, BOTTOM_PX = 36, 30  # Rerun's top bar and collapsed time panel at this size
MARGIN = 0.12  # of each panel, left out on every side
MIN_INK = {"TimeSeries": 0.004, "TextDocument": 0.01, "3D": 0.005}  # fraction of the inner part


@dataclass(frozen=True)
class Panel:
    name: str
    kind: str  # TimeSeries, TextDocument, 3D
    box: tuple[float, float, float, float]  # left, top, right, bottom, fractions of the viewport


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _panels(joints: int, robot: bool) -> list[Panel]:
    """Where each panel of the default blueprint lies (hgcli.review.recording._blueprint):
    the joint tabs on the left 3/5 (a tab bar, then three rows: torque, deflection, and
    the stiffness beside the spring curve, 3 : 2), the summary and the robot (3 : 1.5) on
    the right 2/5; the fixture has no events panel. The spring curve's lines are coloured
    on a white background, as a time series' are."""
    left = 3 / 5
    tab_bar = 0.03
    plots = [(tab_bar + k * (1 - tab_bar) / 3, tab_bar + (k + 1) * (1 - tab_bar) / 3)
             for k in range(3)]  # fmt: skip
    out = [Panel(n, "TimeSeries", (0.0, a, left, b))
           for n, (a, b) in zip(("torque", "deflection"), plots, strict=False)]  # fmt: skip
    a, b = plots[2]
    out.append(Panel("stiffness", "TimeSeries", (0.0, a, left * 3 / 5, b)))
    out.append(Panel("spring curve", "TimeSeries", (left * 3 / 5, a, left, b)))
    split = 3 / 4.5 if robot else 1.0
    out.append(Panel("summary", "TextDocument", (left, 0.0, 1.0, split)))
    if robot:
        out.append(Panel("robot", "3D", (left, split, 1.0, 1.0)))
    return out


def _ink(pixels: np.ndarray, kind: str) -> float:
    """The fraction of pixels that show something of this kind of panel."""
    rgb = pixels[..., :3].astype(np.int32)
    if kind == "TimeSeries":
        drawn = (rgb.max(axis=-1) - rgb.min(axis=-1)) > 60  # coloured: the series, not the grid
    elif kind == "TextDocument":
        drawn = rgb.mean(axis=-1) < 110  # dark text on the light theme
    else:
        drawn = rgb.mean(axis=-1) > 150  # the robot, lit, on the view's dark background
    return float(drawn.mean())


def blank_panels(png: bytes, panels: list[Panel]) -> list[str]:
    """Panels of the screenshot ``png`` that show too little (``MIN_INK``), with their ink."""
    from PIL import Image

    image = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    height, width = image.shape[:2]
    top, bottom = TOP_PX, height - BOTTOM_PX
    out = []
    for panel in panels:
        left, upper, right, lower = panel.box
        x0, x1 = left * width, right * width
        y0, y1 = top + upper * (bottom - top), top + lower * (bottom - top)
        dx, dy = MARGIN * (x1 - x0), MARGIN * (y1 - y0)
        inner = image[int(y0 + dy) : int(y1 - dy), int(x0 + dx) : int(x1 - dx)]
        ink = _ink(inner, panel.kind)
        if ink < MIN_INK[panel.kind]:
            out.append(f"{panel.name} ({ink:.2%} drawn, at least {MIN_INK[panel.kind]:.1%})")
    return out


async def _screenshots(
    page_ws: str, url: str, tabs: list[str], wait_s: float, tries: int
) -> list[tuple[bytes, list[str]]]:
    """Per tab (clicked by its place in the tab bar) of the viewer at ``url``: a screenshot
    and its blank panels; a tab with a blank panel is taken again, 10 s later, up to
    ``tries`` times (a slow machine may still be drawing)."""
    from tornado.websocket import websocket_connect

    ws = await websocket_connect(page_ws, max_message_size=1 << 28)
    counter = iter(range(1, 1 << 30))

    async def call(method: str, **params: object) -> dict[str, object]:
        ident = next(counter)
        await ws.write_message(json.dumps({"id": ident, "method": method, "params": params}))
        while True:
            message = json.loads(await ws.read_message())  # type: ignore[arg-type]
            if message.get("id") == ident:
                return message  # type: ignore[no-any-return]

    width, height = SIZE
    await call("Emulation.setDeviceMetricsOverride", width=width, height=height,
               deviceScaleFactor=1, mobile=False)  # fmt: skip
    await call("Page.navigate", url=url)
    await asyncio.sleep(wait_s)  # the viewer's wasm, then the recording, then a frame
    panels = _panels(len(tabs), robot=True)
    out = []
    for k, _tab in enumerate(tabs):
        if k:  # the tab bar: tabs side by side from the left, about 70 px each
            x, y = 28 + 72 * k, TOP_PX + 12
            for kind in ("mousePressed", "mouseReleased"):
                await call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left",
                           clickCount=1)  # fmt: skip
            await asyncio.sleep(3.0)
        for attempt in range(tries):
            shot = await call("Page.captureScreenshot", format="png")
            png = base64.b64decode(shot["result"]["data"])  # type: ignore[index]
            blank = blank_panels(png, panels)
            if not blank or attempt == tries - 1:
                break
            await asyncio.sleep(10.0)
        out.append((png, blank))
    ws.close()
    return out


def _stop(process: subprocess.Popen[bytes]) -> None:
    """End ``process`` and everything it started (its session's process group)."""
    try:
        os.killpg(process.pid, signal.SIGTERM)
        process.wait(10)
    except ProcessLookupError:
        return
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(10)


def _wait_for(url: str, timeout_s: float) -> bytes:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with urllib.request.urlopen(url, timeout=2) as response:
                return bytes(response.read())
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "review.png")
    parser.add_argument("--wait", type=float, default=25.0, help="seconds for the viewer to load")
    parser.add_argument("--tries", type=int, default=3, help="screenshots of a blank tab")
    parser.add_argument("--tabs", type=Path, help="also write each tab's screenshot in this folder")
    args = parser.parse_args()
    browser = (
        shutil.which("chromium")
        or shutil.which("chromium-browser")
        or shutil.which("google-chrome")
    )
    rerun = shutil.which("rerun")
    if browser is None or rerun is None:
        print(f"render_review: needs Chromium and the rerun CLI (found {browser}, {rerun})",
              file=sys.stderr)  # fmt: skip
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "fit.rrd"
        subprocess.run([sys.executable, "-m", "hgcli", "identify", str(LOG.relative_to(ROOT)),
                        "--rrd", str(rrd), "-q"], check=True, cwd=ROOT)  # fmt: skip
        web, grpc, debug = _free_port(), _free_port(), _free_port()
        # Each in a session of its own: the rerun entry point and Chromium start children,
        # which must go with them.
        server = subprocess.Popen([rerun, str(rrd), "--serve-web", "--bind", "127.0.0.1",
                                   "--web-viewer-port", str(web), "--port", str(grpc)],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  start_new_session=True)  # fmt: skip
        chrome = subprocess.Popen([browser, "--headless=new", "--no-sandbox",
                                   "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                                   "--ignore-gpu-blocklist", f"--remote-debugging-port={debug}",
                                   f"--window-size={SIZE[0]},{SIZE[1]}", "--hide-scrollbars",
                                   f"--user-data-dir={tmp}/chrome", "about:blank"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  start_new_session=True)  # fmt: skip
        try:
            _wait_for(f"http://127.0.0.1:{web}/", 30)
            targets = json.loads(_wait_for(f"http://127.0.0.1:{debug}/json/list", 30))
            page = next(t for t in targets if t["type"] == "page")
            source = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc}/proxy", safe="")
            url = f"http://127.0.0.1:{web}/?url={source}"
            tabs = ["joint1", "joint2"]
            shots = asyncio.run(
                _screenshots(page["webSocketDebuggerUrl"], url, tabs, args.wait, args.tries)
            )
        finally:
            for process in (chrome, server):
                _stop(process)
    failed = False
    for tab, (png, blank) in zip(tabs, shots, strict=True):
        print(f"{tab} tab: " + ("every panel shows data" if not blank else
                                f"blank: {', '.join(blank)}"))  # fmt: skip
        failed |= bool(blank)
        if args.tabs is not None:
            args.tabs.mkdir(parents=True, exist_ok=True)
            (args.tabs / f"{tab}.png").write_bytes(png)
    partial = args.out.with_name(f".{args.out.name}.partial")
    partial.write_bytes(shots[0][0])
    partial.replace(args.out)  # atomically
    print(f"wrote {args.out}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
