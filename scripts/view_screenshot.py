"""The 3-D view's picture in docs/: PATTERN 2's 10-s run exported to one offline HTML file and
photographed by headless Chromium with no network (docs/api.md "The 3-D view").

    python scripts/view_screenshot.py [--out out/pattern2_view.html]
        [--png docs/figures/view_pattern2.png] [--time 3.0]

`screenshot()` is also what tests/test_view.py drives the browser with."""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess


def chromium():
    return shutil.which("chromium") or shutil.which("chromium-browser")


def no_network_prefix():
    """`unshare -n` (a new network namespace: no network at all) where it is allowed."""
    ok = shutil.which("unshare") and subprocess.run(
        ["unshare", "-n", "true"], capture_output=True).returncode == 0
    return ["unshare", "-n"] if ok else []


def screenshot(html, png, frame=None, size=(900, 600), budget_ms=20000):
    """Opens `html` (at `#frame=K` when given) in headless Chromium, offline, and writes the
    page's picture to `png`. Software WebGL (SwiftShader); every request also goes to a dead
    proxy, belt and braces. Returns the command's stderr."""
    exe = chromium()
    if exe is None:
        raise RuntimeError("chromium is not installed (make view-deps: apt-get install chromium)")
    url = f"file://{os.path.abspath(html)}" + ("" if frame is None else f"#frame={frame}")
    cmd = no_network_prefix() + [
        exe, "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader", "--hide-scrollbars", "--no-first-run",
        "--disable-extensions", "--proxy-server=http://127.0.0.1:9",
        "--proxy-bypass-list=<-loopback>", f"--window-size={size[0]},{size[1]}",
        f"--virtual-time-budget={budget_ms}", f"--screenshot={os.path.abspath(png)}", url]
    # the browser is not the code under test: no sanitizer runtime preloaded into it
    # (make sanitize runs the suite with LD_PRELOAD=libasan)
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONMALLOC")}
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=180, env=env)
    if res.returncode != 0 or not os.path.exists(png):
        raise RuntimeError(f"chromium failed ({res.returncode}): {res.stderr[-2000:]}")
    return res.stderr


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/pattern2_view.html")
    ap.add_argument("--png", default="docs/figures/view_pattern2.png")
    ap.add_argument("--time", type=float, default=3.0, help="the moment shown (s)")
    args = ap.parse_args(argv)

    import numpy as np

    import unicycle
    from unicycle import view

    traj = unicycle.simulate(unicycle.Pattern2(), progress=False)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    traj.to_html(args.out)
    k = int(np.argmin(np.abs(view.frame_times([traj]) - args.time)))
    screenshot(args.out, args.png, frame=k)
    print(f"{args.out}: {os.path.getsize(args.out) / 1e6:.1f} MB; {args.png}: frame {k}")


if __name__ == "__main__":
    main()
