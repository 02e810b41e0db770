"""A screenshot of a web page once it has drawn: headless Chromium keeps the page open and is asked for a capture
every few seconds (its DevTools protocol) until the picture is drawn (enough distinct colours: a splash screen or
a blank canvas has few) and has stopped changing; only then is OUT written. For rerun's web viewer with software
WebGL, which needs minutes to load its WebAssembly and draw on a loaded machine: a fixed wait captures the
splash screen there.

    .venv/bin/python scripts/screenshot.py URL OUT.png [--size 1400,900] [--timeout 900] [--min-colours 1500]

Exit 0 with OUT written; 1 when the page has not settled within --timeout (OUT untouched, the last capture at
OUT.last.png to look at); 2 for bad input.
"""

from __future__ import annotations

import argparse
import base64
import json
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import cv2
import numpy as np

GL_FLAGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"]


def colours(png: bytes) -> tuple[int, np.ndarray]:
    """Distinct colours (at 5 bits a channel) of a PNG, and the image."""
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    q = (img >> 3).astype(np.int32)
    return len(np.unique(q[..., 0] << 10 | q[..., 1] << 5 | q[..., 2])), img


def _devtools_port(profile: Path, proc: subprocess.Popen, timeout: float) -> int:
    marker = profile / "DevToolsActivePort"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"chromium exited with {proc.returncode}")
        if marker.is_file() and marker.read_text().strip():
            return int(marker.read_text().splitlines()[0])
        time.sleep(0.2)
    raise RuntimeError("chromium did not open its DevTools port")


def capture(url: str, out: Path, size: tuple[int, int], timeout: float, every: float, min_colours: int,
            chromium: str) -> bool:
    from websockets.sync.client import connect

    profile = Path(tempfile.mkdtemp(prefix="screenshot-"))
    proc = subprocess.Popen([chromium, "--headless", "--no-sandbox", "--hide-scrollbars", "--mute-audio",
                             *GL_FLAGS, f"--window-size={size[0]},{size[1]}", f"--user-data-dir={profile}",
                             "--remote-debugging-port=0", "--remote-allow-origins=*", url],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    start = time.monotonic()
    try:
        port = _devtools_port(profile, proc, 60)
        pages = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10).read())
        ws_url = next(p["webSocketDebuggerUrl"] for p in pages if p.get("type") == "page")
        with connect(ws_url, max_size=None, open_timeout=30) as ws:
            previous, last, n = None, None, 0
            while time.monotonic() - start < timeout:
                n += 1
                ws.send(json.dumps({"id": n, "method": "Page.captureScreenshot", "params": {"format": "png"}}))
                while True:
                    msg = json.loads(ws.recv(timeout=120))
                    if msg.get("id") == n:
                        break
                last = base64.b64decode(msg["result"]["data"])
                count, img = colours(last)
                settled = previous is not None and np.abs(img.astype(int) - previous.astype(int)).mean() < 0.5
                print(f"{time.monotonic() - start:5.0f} s: {count} colours{', settled' if settled else ''}",
                      file=sys.stderr)
                if count >= min_colours and settled:
                    tmp = out.with_name(out.name + ".tmp")
                    tmp.write_bytes(last)
                    tmp.replace(out)
                    return True
                previous = img
                time.sleep(every)
        if last is not None:
            out.with_name(out.stem + ".last.png").write_bytes(last)
        return False
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        shutil.rmtree(profile, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("url")
    p.add_argument("out", type=Path)
    p.add_argument("--size", default="1400,900", help="window WIDTH,HEIGHT (default 1400,900)")
    p.add_argument("--timeout", type=float, default=900.0, help="give up after this many seconds (default 900)")
    p.add_argument("--every", type=float, default=5.0, help="seconds between captures (default 5)")
    p.add_argument("--min-colours", type=int, default=1500,
                   help="distinct colours a drawn page has at least (default 1500; 0: any page once it is still)")
    args = p.parse_args(argv)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    try:
        size = tuple(int(v) for v in args.size.split(","))
        if len(size) != 2 or min(size) < 1:
            raise ValueError
    except ValueError:
        print(f"screenshot: --size {args.size}: give WIDTH,HEIGHT", file=sys.stderr)
        return 2
    if chromium is None:
        print("screenshot: no chromium on PATH (make install installs Debian's chromium)", file=sys.stderr)
        return 2
    if not args.out.parent.is_dir():
        print(f"screenshot: {args.out.parent}: no such folder", file=sys.stderr)
        return 2
    if capture(args.url, args.out, size, args.timeout, args.every, args.min_colours, chromium):
        print(f"wrote {args.out}")
        return 0
    print(f"screenshot: {args.url} did not settle within {args.timeout:.0f} s; the last capture is "
          f"{args.out.with_name(args.out.stem + '.last.png')}", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
