"""The design explorer in a real browser (issue 26): Playwright drives Debian's chromium
against ``hst explore`` started here on a free port, on the champion the main job
trained. What the page shows is checked against the command line (``hst query``,
``hst ctq --design``), not against numbers typed here."""
import json
import os
import shutil
import statistics
import subprocess
import sys
import time

import pytest

from helpers import free_port, stop, venv_env, wait_http

BROWSER_MISSING = ("no chromium on this machine: the page tests drive Debian's chromium "
                   "(Playwright cannot download a browser here). `make test` installs it "
                   "when it is missing (apt-get install chromium); install it by hand where "
                   "that could not run (no apt-get, or no root and no sudo).")
TOLERANCES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                          "pipelines", "example_tolerances.toml")
LATENCY_TARGET_S = 0.200
"""Issue 26's target for a slider move to show the CTQs and curves."""
QUERY_S_AT_TARGET = 2.4
"""``hst query``'s own time for one design, process start included, on the machine the
target was met on (2.39 s in the session-12 run of this test, the move 0.12 s). The test
checks the move as a share of the query measured beside it, at most 0.2 / 2.4 = 0.083:
on a machine twice as slow both double (the issue allows a ratio to ``hst query``)."""


def chromium() -> str | None:
    """The browser, looked up when a test runs (not at import)."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


def test_the_browser_the_page_tests_drive_is_installed():
    """One failure, with what is missing and how to get it, where there is no browser; the
    page tests then skip instead of each reporting the same error."""
    assert chromium() is not None, BROWSER_MISSING


@pytest.fixture(scope="module")
def explorer(job, tmp_path_factory):
    browser_path = chromium()
    if browser_path is None:
        pytest.skip("no chromium: see test_the_browser_the_page_tests_drive_is_installed")
    base = tmp_path_factory.mktemp("explorer")
    port = free_port()
    model = str(job["models"] / "champion")
    log = open(base / "server.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "pipelines.cli", "explore", "--model", model,
                             "--tolerances", TOLERANCES, "--port", str(port)],
                            stdout=log, stderr=subprocess.STDOUT,
                            env=venv_env(), start_new_session=True, cwd=base)
    log.close()
    try:
        wait_http(f"http://127.0.0.1:{port}/", proc)
        from playwright.sync_api import sync_playwright
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=browser_path, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1500, "height": 1300},
                                    accept_downloads=True)
            page.goto(f"http://127.0.0.1:{port}/")
            page.wait_for_selector("#ctqs[data-ctqs]", timeout=60_000)
            yield {"page": page, "model": model, "base": base, "port": port}
            browser.close()
    finally:
        workers = _children(proc.pid)       # the full-model worker the tests started
        stop(proc)
    deadline = time.time() + 10              # a stopped explorer leaves no worker running
    while any(_alive(p) for p in workers) and time.time() < deadline:
        time.sleep(0.2)
    assert not [p for p in workers if _alive(p)], workers


def _children(pid: int) -> list[int]:
    r = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True)
    return [int(p) for p in r.stdout.split()]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return open(f"/proc/{pid}/stat").read().split()[2] != "Z"


def _ctqs(page) -> dict:
    return json.loads(page.get_attribute("#ctqs", "data-ctqs"))


def _design(page) -> dict:
    return json.loads(page.get_attribute("#ctqs", "data-design"))


def _changed(page, before: str, timeout: float = 30_000) -> None:
    page.wait_for_function(
        "b => document.querySelector('#ctqs').getAttribute('data-ctqs') !== b",
        arg=before, timeout=timeout)


def _hst_json(*argv) -> dict:
    r = subprocess.run([sys.executable, "-m", "pipelines.cli", *argv], capture_output=True,
                       text=True, env=venv_env(), timeout=600)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_a_slider_move_shows_the_ctqs_hst_query_gives(explorer):
    page = explorer["page"]
    thumb = page.locator("[role=slider]").nth(0)          # pump_speed_rpm
    times = []
    for _ in range(5):
        before = page.get_attribute("#ctqs", "data-ctqs")
        thumb.focus()
        t0 = time.perf_counter()
        page.keyboard.press("ArrowLeft")
        _changed(page, before)
        times.append(time.perf_counter() - t0)
    design = _design(page)
    assert design["pump_speed_rpm"] < 1525.0                # it moved, and the page says where
    shown = _ctqs(page)
    sets = [f"--set={k}={v!r}" for k, v in design.items()]
    t0 = time.perf_counter()
    q = _hst_json("query", "--model", explorer["model"], *sets, "--json")
    query_s = time.perf_counter() - t0
    for c, v in shown.items():
        assert v == pytest.approx(q["ctqs"][c]["value"], rel=1e-12, abs=1e-12), c
    move = statistics.median(times)
    print(f"slider move -> CTQs and curves in the browser: median {1000 * move:.0f} ms of "
          f"{[round(1000 * t) for t in times]} (target {1000 * LATENCY_TARGET_S:.0f} ms); "
          f"hst query of the design {query_s:.2f} s (ratio {move / query_s:.3f})")
    assert move / query_s < LATENCY_TARGET_S / QUERY_S_AT_TARGET, (move, query_s)


def test_an_out_of_range_value_is_refused_with_the_range_and_not_sent(explorer):
    page = explorer["page"]
    before, design = page.get_attribute("#ctqs", "data-ctqs"), _design(page)
    box = page.locator("input[name=pump_speed_rpm]")
    box.fill("5000")
    box.press("Enter")
    page.wait_for_function("() => document.querySelector('#refused').innerText.length > 0")
    msg = page.inner_text("#refused")
    assert "pump_speed_rpm = 5000" in msg and "[700, 1800] rpm" in msg
    time.sleep(0.5)
    assert page.get_attribute("#ctqs", "data-ctqs") == before and _design(page) == design
    assert float(box.input_value()) == pytest.approx(design["pump_speed_rpm"], rel=1e-6)


def test_a_saved_design_is_read_by_hst_ctq_and_the_full_model_check_agrees(explorer):
    page, base = explorer["page"], explorer["base"]
    with page.expect_download() as dl:
        page.click("#save")
    path = base / "saved.toml"
    dl.value.save_as(path)
    design = _design(page)
    page.click("#check")
    page.wait_for_selector("#check-progress:has-text('running')", timeout=10_000)
    # the page stays live while the full model runs: a move is answered
    before = page.get_attribute("#ctqs", "data-ctqs")
    page.locator("[role=slider]").nth(1).focus()
    page.keyboard.press("ArrowRight")
    _changed(page, before, timeout=10_000)
    page.wait_for_selector("td.check-starting_torque_nm[data-full]", timeout=300_000)
    full = {c: float(page.get_attribute(f"td.check-{c}[data-full]", "data-full"))
            for c in json.loads(before)}
    ctq = _hst_json("ctq", "--design", str(path), "--json")
    for c, v in full.items():              # the same design, the same full model
        assert v == pytest.approx(ctq[c], rel=1e-9), c
    # and the file is that design: its parameters read back unchanged
    from highfid import Params
    prm = Params.from_toml(path, Params.nominal())
    for k, v in design.items():
        assert getattr(prm, k) == pytest.approx(v, rel=1e-12), k


def test_the_page_renders_its_curves_and_map(explorer):
    """The figures are drawn: a curve per parameter (and the band, the design's markers,
    the spec line), the map titled by its CTQ."""
    page = explorer["page"]
    page.wait_for_selector("#map .main-svg", timeout=30_000)
    n = page.locator("#curves .scatterlayer .trace").count()
    assert n >= page.locator("[role=slider]").count() + 2
    assert "neutral pressure over" in page.inner_text("#map")
    page.screenshot(path=os.path.join(explorer["base"], "explorer.png"), full_page=True)


@pytest.mark.slow     # two 100 000-unit analyses (about 2.5 min on two busy cores): it made
# make test 9:11 instead of 6:38; the rest of this file covers the page itself
def test_the_tolerance_view_is_hst_tolerance_of_the_design(explorer):
    """The share of built units above 30 psi and the tolerance to tighten first, for the
    page's design: the same lines ``hst tolerance`` prints for it."""
    page, base = explorer["page"], explorer["base"]
    design = _design(page)
    page.click("#tolerance")
    page.wait_for_selector("#tolerance-result", timeout=300_000)
    shown = json.loads(page.get_attribute("#tolerance-result", "data-headline"))
    sets = [f"--set={k}={v!r}" for k, v in design.items()]
    tol = _hst_json("tolerance", "--model", explorer["model"], "--tolerances", TOLERANCES,
                    *sets, "--out", str(base / "tolerance"), "--no-tracking", "--json")
    assert shown == tol["headline"] and any("30 psi" in line for line in shown)


@pytest.mark.slow     # two robust searches on the surrogate (about 1.5 min on two cores)
def test_make_it_robust_is_hst_robust_of_the_design_and_loads_it(explorer):
    """The production panel (issue 36): "make it robust" from the page's design gives what
    ``hst robust --nearest --target 0.01`` gives for it (what moved, from and to; the
    share before and after), and "load the found design" moves the page there: the
    design it then shows is the found one, and its neutral pressure is the found one's."""
    page, base = explorer["page"], explorer["base"]
    design = _design(page)
    page.fill("#robust-target", "1")
    page.click("#robust")
    page.wait_for_selector("#robust-result", timeout=300_000)
    moved = json.loads(page.get_attribute("#robust-result", "data-moved"))
    share = json.loads(page.get_attribute("#robust-result", "data-share"))
    sets = [f"--set={k}={v!r}" for k, v in design.items()]
    cli = _hst_json("robust", "--model", explorer["model"], "--tolerances", TOLERANCES,
                    *sets, "--nearest", "--target", "0.01", "--verify", "0",
                    "--out", str(base / "robust"), "--no-tracking", "--json")
    assert moved == cli["moved"] and moved
    assert share["hi"] == pytest.approx(cli["share"]["hi"]) and share["hi"] <= 0.01
    before = page.get_attribute("#ctqs", "data-ctqs")
    page.click("#robust-load")
    _changed(page, before)
    now = _design(page)
    for k, v in moved.items():
        assert now[k] == pytest.approx(v["to"], rel=1e-9)
    assert _ctqs(page)["neutral_pressure_fn_psi"] == pytest.approx(
        cli["ctqs"]["neutral_pressure_fn_psi"], rel=1e-9)
