"""How long a slider move of the design explorer takes to show the CTQs and the curves in
the browser, as a ratio to ``hst query``'s own time for one design, both in this run.

    .venv/bin/python benchmarks/explorer_latency.py [--model runs/default/models/champion]
        [--moves 20]

Starts ``hst explore`` on a free port, drives Debian's chromium with Playwright (a key
press on the first slider, then the wait until the page shows the new CTQs), and times
``pipelines.design.queries.point`` of the same design in this process (what ``hst
query`` computes, without its start-up). Prints the median and 90 % of the moves, the
query's time and their ratio, and the move's share of the 200 ms target of issue 26.
"""
from __future__ import annotations

import argparse
import shutil
import socket
import statistics
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 0.200


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=str(ROOT / "runs/default/models/champion"))
    ap.add_argument("--moves", type=int, default=20)
    args = ap.parse_args(argv)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        print("no chromium: apt-get install chromium", file=sys.stderr)
        return 2
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "pipelines.cli", "explore", "--model",
                             args.model, "--port", str(port)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        t0 = time.time()
        while True:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2)
                break
            except OSError as exc:
                if time.time() - t0 > 120 or proc.poll() is not None:
                    raise RuntimeError("hst explore did not start") from exc
                time.sleep(0.5)
        from playwright.sync_api import sync_playwright
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1500, "height": 1300})
            page.goto(f"http://127.0.0.1:{port}/")
            page.wait_for_selector("#ctqs[data-ctqs]", timeout=60_000)
            thumb = page.locator("[role=slider]").nth(0)
            moves = []
            for k in range(args.moves):
                before = page.get_attribute("#ctqs", "data-ctqs")
                thumb.focus()
                t1 = time.perf_counter()
                page.keyboard.press("ArrowLeft" if k % 2 else "ArrowRight")
                page.wait_for_function("b => document.querySelector('#ctqs')"
                                       ".getAttribute('data-ctqs') !== b", arg=before)
                moves.append(time.perf_counter() - t1)
            browser.close()
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    sys.path.insert(0, str(ROOT))
    from pipelines.design import queries as Q
    lm = Q.load(args.model)
    Q.point(lm)
    q = []
    for _ in range(args.moves):
        t1 = time.perf_counter()
        Q.point(lm)
        q.append(time.perf_counter() - t1)
    med, p90, qm = statistics.median(moves), sorted(moves)[int(0.9 * len(moves))], \
        statistics.median(q)
    print(f"slider move to CTQs and curves in the browser: median {1000 * med:.0f} ms, "
          f"90 % {1000 * p90:.0f} ms over {len(moves)} moves ({med / TARGET_S:.2f} of the "
          f"{1000 * TARGET_S:.0f} ms target)")
    print(f"hst query's own time for one design (queries.point): {1000 * qm:.1f} ms; "
          f"a move costs {med / qm:.1f} of them (the curves are {12 * 11} designs more)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
