"""Screenshot of a page in headless Chromium after it has run for a while (DevTools protocol).

    python docs/screenshot.py URL OUT.png [--wait 40] [--size 1600x900]

Used to make docs/rerun_view.png from Rerun's web viewer (README, "Looking at a rollout").
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import shutil
import subprocess
import tempfile
import time
import urllib.request

import websockets


async def _capture(ws_url: str, url: str, wait_s: float, out: str) -> None:
    async with websockets.connect(ws_url, max_size=64 << 20) as ws:
        ids = iter(range(1, 1000))

        async def call(method: str, **params):
            i = next(ids)
            await ws.send(json.dumps({"id": i, "method": method, "params": params}))
            while True:
                msg = json.loads(await ws.recv())
                if msg.get("id") == i:
                    return msg.get("result", {})

        await call("Page.enable")
        await call("Page.navigate", url=url)
        await asyncio.sleep(wait_s)
        shot = await call("Page.captureScreenshot", format="png")
        with open(out, "wb") as f:
            f.write(base64.b64decode(shot["data"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("url")
    ap.add_argument("out")
    ap.add_argument("--wait", type=float, default=40.0)
    ap.add_argument("--size", default="1600x900")
    args = ap.parse_args()
    width, height = args.size.split("x")
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    with tempfile.TemporaryDirectory() as profile:
        proc = subprocess.Popen([
            chromium, "--headless=new", "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
            "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
            "--disable-quic", f"--user-data-dir={profile}", f"--window-size={width},{height}",
            "--remote-debugging-port=9222", "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            for _ in range(50):
                try:
                    pages = json.load(urllib.request.urlopen("http://127.0.0.1:9222/json"))
                    break
                except OSError:
                    time.sleep(0.2)
            ws_url = next(p["webSocketDebuggerUrl"] for p in pages if p["type"] == "page")
            asyncio.run(_capture(ws_url, args.url, args.wait, args.out))
        finally:
            proc.terminate()
            proc.wait()


if __name__ == "__main__":
    main()
