"""`hetbo dashboard` in a real browser: headless Chromium loads the page of
runs made by the hetbo binary, one of them still being written by the test,
and reads what the charts and tables hold."""

from __future__ import annotations

import json
import os
import shutil
import time
import urllib.request
from pathlib import Path

import pytest
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait

from conftest import ROOT, dashboard

WAIT = 15  # seconds, for every page wait


def api(url: str, path: str):
    with urllib.request.urlopen(url.rstrip("/") + path, timeout=WAIT) as r:
        return json.loads(r.read())


def wait(driver, what, f, timeout=WAIT):
    try:
        return WebDriverWait(driver, timeout, poll_frequency=0.05).until(lambda d: f(d))
    except Exception as e:  # say what did not show, with the page's errors
        errs = [e.text for e in driver.find_elements(By.CSS_SELECTOR, ".error")]
        raise AssertionError(f"timed out waiting for {what}; errors on the page: {errs}") from e


def points_of(driver, css):
    el = driver.find_elements(By.CSS_SELECTOR, css)
    return int(el[0].get_attribute("data-points") or 0) if el else 0


def journal_lines(run: Path) -> list[bytes]:
    return (run / "journal.jsonl").read_bytes().splitlines(keepends=True)


def episode_lines(lines):
    return [i for i, l in enumerate(lines) if b'"kind":"episode"' in l]


def charts_render(driver):
    wait(driver, "the best-so-far chart", lambda d: points_of(d, "#chart-best") > 0)
    wait(driver, "the points chart", lambda d: points_of(d, "#chart-points") > 0)
    # uPlot drew them: a canvas inside each chart.
    for css in ["#chart-best .uplot canvas", "#chart-points .uplot canvas"]:
        assert driver.find_elements(By.CSS_SELECTOR, css), css


def test_live_run_updates_within_two_seconds(browser, finished_run, tmp_path):
    lines = journal_lines(finished_run)
    eps = episode_lines(lines)
    # The run as it was after 20 episodes; the test writes the rest.
    cut = eps[19] + 1
    live = tmp_path / "live"
    live.mkdir()
    j = live / "journal.jsonl"
    j.write_bytes(b"".join(lines[:cut]))
    with dashboard(live) as url:
        browser.get(url)
        charts_render(browser)
        want = len(api(url, "/api/runs/live/points")["points"])
        # Every evaluated point is in the chart's data (one y per point).
        assert points_of(browser, "#chart-points") == want
        assert browser.find_element(By.ID, "state").text == "running"
        # The line table is drawn while on screen.
        show_lines(browser)
        delays = []
        f = open(j, "ab")
        try:
            for k in range(3):
                line = lines[cut + k]
                n_before = 20 + sum(1 for l in lines[cut:cut + k] if b'"kind":"episode"' in l)
                f.write(line)
                f.flush()
                os.fsync(f.fileno())
                t0 = time.monotonic()
                if b'"kind":"episode"' not in line:
                    continue
                rec = json.loads(line)
                sel = f'#lines tbody tr[data-n="{n_before + 1}"]'
                wait(browser, f"journal episode {n_before + 1} on the page", lambda d: d.find_elements(By.CSS_SELECTOR, sel), timeout=5)
                delays.append(time.monotonic() - t0)
                row = browser.find_element(By.CSS_SELECTOR, sel).text
                assert rec["method"] in row, row
                time.sleep(0.3)
        finally:
            f.close()
        print(f"journal line to page: {[round(d * 1000) for d in delays]} ms")
        assert delays and max(delays) < 2.0, delays
        # The views follow: progress and the points chart.
        total = api(url, "/api/runs/live")["total"]
        done = len(episode_lines(journal_lines(live)))
        wait(browser, "the progress line", lambda d: d.find_element(By.ID, "progress").text.startswith(f"{done} / {total}"))


def show_lines(driver):
    driver.execute_script("document.querySelector('#lines').scrollIntoView()")


def lines_on_screen(driver):
    return driver.execute_script("const r = document.querySelector('#lines').getBoundingClientRect();"
                                 "return r.top < innerHeight && r.bottom > 0")


def table_rows(driver):
    """The line table's rows as (n, method, seed, iter), top to bottom."""
    return driver.execute_script(
        "return [...document.querySelectorAll('#lines tbody tr')].map(r => "
        "[+r.dataset.n, r.cells[1].textContent, +r.cells[2].textContent, +r.cells[3].textContent])")


def test_many_lines_appended_at_once_show_complete_and_in_order(browser, long_run, tmp_path):
    lines = journal_lines(long_run)
    eps = episode_lines(lines)
    recs = [json.loads(lines[i]) for i in eps]
    cut = eps[9] + 1
    live = tmp_path / "fast"
    live.mkdir()
    j = live / "journal.jsonl"
    j.write_bytes(b"".join(lines[:cut]))
    with dashboard(live) as url:
        browser.get(url)
        charts_render(browser)
        assert points_of(browser, "#chart-points") == len(api(url, "/api/runs/fast/points")["points"])
        # All but the last episode in one write: more lines than an event
        # carries (50) and than the table keeps (200); the last line torn.
        last = eps[-1]
        n = len(eps) - 1
        # Scrolled away, the table is left as it is; the progress follows.
        browser.execute_script("window.scrollTo(0, 0)")
        assert not lines_on_screen(browser), "the line table should be below the fold at 1400 x 1000"
        before = table_rows(browser)
        with open(j, "ab") as f:
            f.write(b"".join(lines[cut:last]) + lines[last][:30])
            f.flush()
            os.fsync(f.fileno())
        wait(browser, "the progress line", lambda d: d.find_element(By.ID, "progress").text.startswith(f"{n} / "))
        time.sleep(1.5)
        assert table_rows(browser) == before
        show_lines(browser)
        t0 = time.monotonic()

        def complete(want):
            def f(d):
                rows = table_rows(d)
                return rows if rows and rows[0][0] == want else None
            return f
        rows = wait(browser, f"episode {n} on top of the line table", complete(n), timeout=5)
        delay = time.monotonic() - t0
        # The newest 200, none missing, newest first, each the journal's.
        assert [r[0] for r in rows] == list(range(n, n - 200, -1)), [r[0] for r in rows]
        for k, m, seed, it in rows:
            e = recs[k - 1]
            assert (m, seed, it) == (e["method"], e["seed"], e["iter"]), (k, m, seed, it, e)
        # The points follow, by the incremental path only: no whole-run reload.
        want = len(api(url, "/api/runs/fast/points")["points"])
        wait(browser, "every point in the chart", lambda d: points_of(d, "#chart-points") == want)
        urls = browser.execute_script("return performance.getEntriesByType('resource').map(e => e.name)")
        assert not [u for u in urls if u.endswith("/api/runs/fast/points")], urls
        assert [u for u in urls if "/points/since?episodes=" in u and "episodes=0" not in u], urls
        assert browser.find_element(By.ID, "progress").text.startswith(f"{n} / ")
        # The torn line finished: on the page within 2 s, in its place.
        with open(j, "ab") as f:
            f.write(lines[last][30:])
            f.flush()
            os.fsync(f.fileno())
        t1 = time.monotonic()
        rows = wait(browser, f"episode {n + 1}", complete(n + 1), timeout=5)
        delay2 = time.monotonic() - t1
        assert [r[0] for r in rows[:3]] == [n + 1, n, n - 1]
        assert rows[0][1:] == [recs[-1]["method"], recs[-1]["seed"], recs[-1]["iter"]], rows[0]
        want = len(api(url, "/api/runs/fast/points")["points"])
        wait(browser, "the last point in the chart", lambda d: points_of(d, "#chart-points") == want)
        busy = browser.execute_script("return document.body.dataset.busy")
        print(f"{n - 10} lines at once, table scrolled to: {delay * 1000:.0f} ms; the torn one finished: "
              f"{delay2 * 1000:.0f} ms; page busy {float(busy) * 100:.2f} % of the time")
        assert delay < 2.0 and delay2 < 2.0, (delay, delay2)


def test_finished_run_shows_everything(browser, finished_run):
    with dashboard(finished_run) as url:
        browser.get(url)
        charts_render(browser)
        assert browser.find_element(By.ID, "state").text == "done"
        rows = browser.find_elements(By.CSS_SELECTOR, "#methods-table tbody tr")
        assert [r.text.split()[0] for r in rows] == ["hetero", "homo"]
        o = api(url, "/api/runs/pendulum")
        # The best-so-far chart holds each method's curve and ±2 std band,
        # one value per complete iteration, and no more.
        n = sum(3 * len(m["curve_mean"]) for m in o["summary"]["methods"])
        assert points_of(browser, "#chart-best") == n
        # The GP: 2-D, so heatmaps of the mean and σ_ν on a 31 × 31 grid, and
        # slices along λ and σ_ε.
        wait(browser, "the GP heatmaps", lambda d: len(d.find_elements(By.CSS_SELECTOR, "#heatmaps .heat")) == 2)
        for h in browser.find_elements(By.CSS_SELECTOR, "#heatmaps .heat"):
            assert h.get_attribute("data-cells") == str(31 * 31)
        assert points_of(browser, "#chart-gp-0") > 61 and points_of(browser, "#chart-gp-1") > 61
        wait(browser, "noise vs measured", lambda d: points_of(d, "#chart-noise-measured") > 0)
        assert "refitted from the journal" in browser.find_element(By.ID, "surrogate-model").text
        # Sources and the replicates' spread in the points table.
        text = browser.find_element(By.ID, "points-table").text
        assert "design" in text and "model" in text
        shot = os.environ.get("HETBO_DASHBOARD_SCREENSHOT")
        if shot:
            height = browser.execute_script("return document.body.scrollHeight")
            browser.set_window_size(1400, min(height + 40, 4000))
            time.sleep(0.5)
            browser.save_screenshot(shot)
            browser.set_window_size(1400, 1000)


def test_torn_last_line(browser, finished_run, tmp_path):
    lines = journal_lines(finished_run)
    eps = episode_lines(lines)
    run = tmp_path / "killed"
    run.mkdir()
    j = run / "journal.jsonl"
    j.write_bytes(b"".join(lines[:eps[9] + 1]) + lines[eps[10]][:40])
    old = time.time() - 3600
    os.utime(j, (old, old))
    with dashboard(run) as url:
        browser.get(url)
        charts_render(browser)
        torn = wait(browser, "the torn-line warning", lambda d: d.find_elements(By.ID, "torn"))[0].text
        assert "torn line (40 bytes" in torn, torn
        assert browser.find_element(By.ID, "state").text == "stopped"
        assert browser.find_element(By.ID, "progress").text.startswith("10 / ")


def test_not_a_run_says_so(browser, tmp_path):
    d = tmp_path / "notes"
    d.mkdir()
    (d / "readme.txt").write_text("not a run")
    with dashboard(d) as url:
        browser.get(url)
        msg = wait(browser, "the message", lambda b: b.find_elements(By.ID, "run-message"))[0].text
        assert "is not a hetbo run" in msg and "no journal.jsonl" in msg, msg
        assert api(url, "/api/runs")[0]["state"] == "not_a_run"


def test_two_runs_compared(browser, finished_run, tmp_path):
    other = tmp_path / "again"
    shutil.copytree(finished_run, other)
    with dashboard(finished_run, other) as url:
        browser.get(url)
        charts_render(browser)
        wait(browser, "the comparison", lambda d: d.find_element(By.ID, "compare").is_displayed())
        wait(browser, "the comparison chart", lambda d: points_of(d, "#chart-compare") > 0)
        series = browser.find_element(By.ID, "chart-compare").get_attribute("data-series").split("|")
        for label in ["pendulum/hetero", "pendulum/homo", "again/hetero", "again/homo"]:
            assert label in series, series
        rows = browser.find_elements(By.CSS_SELECTOR, "#compare-table tbody tr")
        assert len(rows) == 4
        # Both runs in the navigation; the second one's page on a click.
        buttons = browser.find_elements(By.CSS_SELECTOR, "nav button")
        assert [b.get_attribute("data-run") for b in buttons] == ["pendulum", "again"]
        buttons[1].click()
        wait(browser, "the second run's page", lambda d: d.find_element(By.ID, "run-title").text == "again")
        charts_render(browser)


def linear_quantile(ys, q):
    """NumPy's default (linear) quantile, written out."""
    s = sorted(ys)
    h = q * (len(s) - 1)
    i = int(h)
    j = min(i + 1, len(s) - 1)
    return s[i] + (h - i) * (s[j] - s[i])


def test_risk_run_shows_objective_failures_and_cost_path(browser, risk_run):
    eps = [json.loads(l) for l in journal_lines(risk_run) if b'"kind":"episode"' in l]
    header = json.loads(journal_lines(risk_run)[0])["spec"]
    methods = header["methods"]
    # Failed tuning episodes per (method, seed), counted here from the journal.
    want = {m: [sum(1 for e in eps if e["method"] == m and e["seed"] == s
                    and e.get("reeval") is None and e["return"] < -5)
                for s in range(header["seeds"])] for m in methods}
    assert sum(map(sum, want.values())) > 0, "the bound should catch some episodes"
    with dashboard(risk_run) as url:
        browser.get(url)
        charts_render(browser)
        objective = browser.find_element(By.ID, "objective").text
        assert "10 % quantile of one episode's return" in objective, objective
        assert "below -5" in browser.find_element(By.ID, "safety").text
        head = browser.find_element(By.CSS_SELECTOR, "#methods-table thead").text
        assert "best quantile(0.1)" in head and "failed tuning episodes" in head, head
        rows = browser.find_elements(By.CSS_SELECTOR, "#methods-table tbody tr")
        assert [r.text.split()[0] for r in rows] == methods
        for r, m in zip(rows, methods):
            cell = r.find_element(By.CSS_SELECTOR, "td.failures")
            assert cell.get_attribute("data-total") == str(sum(want[m])), (m, cell.text)
            assert f"per seed: {', '.join(map(str, want[m]))}" in cell.text, (m, cell.text)
        # The points chart: each point's mean by source, its 10 % quantile
        # and the bound, one value per point each.
        p = api(url, "/api/runs/safe/points")
        n = len(p["points"])
        series = browser.find_element(By.ID, "chart-points").get_attribute("data-series").split("|")
        assert "quantile(0.1) of the episodes" in series and "min_return -5" in series, series
        assert points_of(browser, "#chart-points") == 3 * n
        for q in p["points"]:
            rets = [e["return"] for e in eps if e.get("reeval") is None and (e["method"], e["seed"], e["iter"], e["point"]) == (q["method"], q["seed"], q["iter"], q["point"])]
            assert abs(q["score"] - linear_quantile(rets, 0.1)) < 1e-9, q
        best = browser.find_element(By.ID, "chart-best").get_attribute("data-series").split("|")
        assert f"{methods[0]} best quantile(0.1)" in best and f"{methods[0]} re-evaluated quantile(0.1)" in best, best
        # The cost path as the run's session line has it.
        assert browser.find_element(By.ID, "cost-path-kind").text.startswith("traced")
        text = browser.find_element(By.ID, "cost-path-text").text
        assert "task `cartpole`" in text and "traced into" in text, text


def test_mean_run_has_no_risk_parts(browser, finished_run):
    with dashboard(finished_run) as url:
        browser.get(url)
        charts_render(browser)
        assert not browser.find_elements(By.ID, "objective")
        assert not browser.find_elements(By.ID, "safety")
        assert not browser.find_elements(By.CSS_SELECTOR, "#methods-table td.failures")
        series = browser.find_element(By.ID, "chart-points").get_attribute("data-series").split("|")
        assert all(s in ["start", "design", "model", "fallback", "safe"] for s in series), series
        assert "best y" in browser.find_element(By.CSS_SELECTOR, "#methods-table thead").text
