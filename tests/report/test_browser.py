"""``report.html`` in a real browser: headless Chromium driven by selenium through the
system's chromedriver (Debian's ``chromium`` and ``chromium-driver``).

The page is the one :func:`mesg.report.write_report` writes from the session's Table 1
reproduction (``table1_reproduction``), opened through ``file://``. Checked: no console
message at level SEVERE; no request for anything but the file itself and ``data:``
URIs (the page works offline); every plot div has drawn its SVG (``.main-svg``) with
the traces of its spec, and its PNG fallback has folded away; a click on a header sorts
the claims table (numbers numerically, '—' last either way; a third click restores the
table's order); every claim's link has a target, and following one brings its figure
up.

Screenshots (the top of the page and each figure section, PNG) are saved under the
test's tmp path, ``<pytest basetemp>/screenshots0/``, and copied into
``$MESG_ARTIFACTS/report_html/`` if the environment variable ``MESG_ARTIFACTS`` names a
folder (created if missing; e.g. ``MESG_ARTIFACTS=tests/artifacts``): that is where CI
or a reviewer looks at them. Unset, nothing is written outside the tmp path.

Without chromium, chromedriver or selenium the tests skip, except in CI (``CI=true``),
where they fail: ``.ci/run`` installs chromium and chromium-driver.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import pytest

from mesg.claims import FLOOR_DB
from mesg.report import interactive, page

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
WIDTH = 1280


def _missing(reason: str):
    message = (f"{reason}: the browser tests need Debian's chromium and chromium-driver "
               "(apt-get install chromium chromium-driver) and selenium (the test extra)")
    if os.environ.get("CI", "").lower() in ("true", "1", "yes"):
        pytest.fail(message)
    pytest.skip(message)


@pytest.fixture(scope="module")
def driver():
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        _missing("selenium is not installed")
    browser = next(filter(None, map(shutil.which, ("chromium", "chromium-browser",
                                                   "google-chrome"))), None)
    chromedriver = shutil.which("chromedriver") or (
        "/usr/bin/chromedriver" if Path("/usr/bin/chromedriver").exists() else None)
    if browser is None or chromedriver is None:
        _missing(f"no {'chromium' if browser is None else 'chromedriver'} on PATH")
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu",
                     "--disable-dev-shm-usage", f"--window-size={WIDTH},1000",
                     "--hide-scrollbars"):
        options.add_argument(argument)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    chrome = webdriver.Chrome(service=Service(chromedriver), options=options)
    yield chrome
    chrome.quit()


@pytest.fixture(scope="module")
def report(tmp_path_factory, table1_reproduction):
    from mesg.report import write_report

    folder = tmp_path_factory.mktemp("browser") / "rep"
    write_report(table1_reproduction, folder)
    specs = interactive.plot_specs(table1_reproduction)
    return {"html": folder / "report.html", "plots": [p for f in specs.values() for p in f],
            "rep": table1_reproduction}


@pytest.fixture(scope="module")
def loaded(driver, report):
    """The page, opened and drawn; its console messages (read once: reading drains them)."""
    from selenium.webdriver.support.ui import WebDriverWait

    start = time.perf_counter()
    driver.get(report["html"].as_uri())
    WebDriverWait(driver, 120).until(lambda d: d.execute_script(
        "return document.readyState === 'complete' && Array.from("
        "document.querySelectorAll('.plot')).every(p => p.querySelector('.main-svg'))"))
    return {"seconds": time.perf_counter() - start, "log": driver.get_log("browser")}


def _column(driver, index: int, attribute: str | None = None) -> list[str]:
    cell = f"r.cells[{index}]"
    read = f"{cell}.getAttribute('{attribute}')" if attribute else f"{cell}.textContent"
    return driver.execute_script(
        f"return Array.from(document.getElementById('claims').tBodies[0].rows, r => {read})")


def _click_header(driver, name: str) -> None:
    from selenium.webdriver.common.by import By

    buttons = driver.find_elements(By.CSS_SELECTOR, "#claims thead th button")
    (button,) = [b for b in buttons if b.text.strip() == name]
    button.click()


def test_no_console_errors(loaded):
    severe = [entry for entry in loaded["log"] if entry["level"] == "SEVERE"]
    assert not severe, severe
    assert loaded["seconds"] < 60


def test_nothing_is_fetched_from_outside_the_file(driver, loaded):
    resources = driver.execute_script(
        "return performance.getEntriesByType('resource').map(e => e.name)")
    assert all(name.startswith(("file:", "data:")) for name in resources), resources
    external = driver.execute_script(
        "return Array.from(document.querySelectorAll('[src],[href]'), e => "
        "e.getAttribute('src') || e.getAttribute('href'))"
        ".filter(u => !u.startsWith('data:') && !u.startsWith('#'))")
    assert external == []


def test_every_plot_is_drawn_with_its_traces(driver, loaded, report):
    drawn = driver.execute_script(
        "return Array.from(document.querySelectorAll('.plot'), p => [p.id, "
        "p.querySelectorAll('.main-svg').length, (p.data || []).length, "
        "p.querySelectorAll('.scatterlayer .trace').length, "
        "p.parentNode.querySelector('details.static').open])")
    assert [d[0] for d in drawn] == [p.div for p in report["plots"]]
    for (div, svgs, traces, groups, fallback_open), plot in zip(drawn, report["plots"],
                                                                 strict=True):
        assert svgs >= 1, div
        assert traces == groups == len(plot.data), (div, traces, groups, len(plot.data))
        assert not fallback_open, div  # the PNG is folded away once the plot is drawn


def test_a_plot_shows_values_on_hover_and_zooms(driver, loaded):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    div = "plot-fig6_position_coupling-0"
    drag = driver.find_element(By.CSS_SELECTOR, f"#{div} .nsewdrag")
    driver.execute_script("arguments[0].scrollIntoView({block: 'center'})", drag)
    from selenium.webdriver.support.ui import WebDriverWait

    ActionChains(driver).move_to_element(drag).perform()
    hover = WebDriverWait(driver, 10).until(lambda d: d.execute_script(
        f"return document.querySelector('#{div} .hoverlayer').textContent"))
    assert " Hz" in hover and "I1: without D(s)" in hover and " dB" in hover, hover
    before = driver.execute_script(f"return document.getElementById('{div}').layout"
                                   ".xaxis.range.slice()")
    ActionChains(driver).move_to_element_with_offset(drag, -300, 0).click_and_hold() \
        .move_by_offset(150, 0).release().perform()
    after = driver.execute_script(f"return document.getElementById('{div}').layout"
                                  ".xaxis.range.slice()")
    assert before[0] < after[0] < after[1] < before[1], (before, after)  # zoomed in
    driver.execute_script(f"Plotly.relayout('{div}', {{'xaxis.autorange': true}})")


def test_a_header_click_sorts_the_table(driver, loaded, report):
    ids = [c.id for c in report["rep"].claims]
    assert _column(driver, 0) == ids
    _click_header(driver, "mesg")  # ascending
    keys = _column(driver, 2, "data-v")
    numbers = [float(k) for k in keys if k]
    assert numbers == sorted(numbers)
    assert keys[len(numbers):] == [""] * (len(keys) - len(numbers))  # blanks last
    below = keys.count("-Infinity")
    assert below >= 2 and all(t == f"≤ −{FLOOR_DB:.0f} (floor)"  # the floor below all
                              for t in _column(driver, 2)[:below])
    _click_header(driver, "mesg")  # descending
    keys = _column(driver, 2, "data-v")
    numbers = [float(k) for k in keys if k]
    assert numbers == sorted(numbers, reverse=True) and numbers[0] == float("inf")
    assert keys[len(numbers):] == [""] * (len(keys) - len(numbers))  # blanks last again
    _click_header(driver, "mesg")
    assert _column(driver, 0) == ids  # the third click: the table's order
    _click_header(driver, "model")
    models = _column(driver, 4)
    assert models == sorted(models) != [c.model for c in report["rep"].claims]
    sort = driver.execute_script(
        "return Array.from(document.querySelectorAll('#claims th'), h => "
        "h.getAttribute('aria-sort'))")
    assert sort == ["none"] * 4 + ["ascending"] + ["none"] * 4
    for _ in range(2):
        _click_header(driver, "model")
    assert _column(driver, 0) == ids


def test_claim_links_reach_their_figures(driver, loaded, report):
    from selenium.webdriver.common.by import By

    targets = driver.execute_script(
        "return Array.from(document.querySelectorAll('#claims a[href^=\"#\"]'), a => "
        "[a.getAttribute('href').slice(1), !!document.getElementById("
        "a.getAttribute('href').slice(1))])")
    assert len(targets) == sum(page.figure_of(c) is not None for c in report["rep"].claims)
    assert all(exists for _, exists in targets), targets
    link = driver.find_element(By.CSS_SELECTOR, "#claims a[href='#digital_floor']")
    # in mid-view: at the top the table's sticky header row would take the click
    driver.execute_script("arguments[0].scrollIntoView({block: 'center'})", link)
    link.click()
    assert driver.execute_script("return location.hash") == "#digital_floor"
    top = driver.execute_script(
        "return document.getElementById('digital_floor').getBoundingClientRect().top")
    assert abs(top) < 5, top
    driver.execute_script("window.scrollTo(0, 0)")


def _save(driver, path: Path) -> None:
    driver.save_screenshot(str(path))
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE and len(data) > 10_000, path


def test_screenshots(driver, loaded, tmp_path_factory):
    """The top of the page and each figure, as they look (see the module docstring)."""
    import matplotlib.image

    folder = tmp_path_factory.mktemp("screenshots")
    driver.set_window_size(WIDTH, 1000)
    driver.execute_script("window.scrollTo(0, 0)")
    _save(driver, folder / "report_top.png")
    sections = driver.execute_script(
        "return Array.from(document.querySelectorAll('section'), s => [s.id, "
        "s.getBoundingClientRect().top + window.scrollY, s.getBoundingClientRect().height])")
    assert len(sections) == len(page.FIGURE_NAMES)
    for name, top, height in sections:
        driver.set_window_size(WIDTH, int(min(height, 3000)) + 140)
        driver.execute_script(f"window.scrollTo(0, {top})")
        _save(driver, folder / f"{name}.png")
        image = matplotlib.image.imread(folder / f"{name}.png")
        assert image.std() > 0.05, name  # something is drawn, not a blank page
    driver.set_window_size(WIDTH, 1000)
    target = os.environ.get("MESG_ARTIFACTS")
    if target:
        out = Path(target) / "report_html"  # beside other tests' artefacts
        out.mkdir(parents=True, exist_ok=True)
        for png in sorted(folder.glob("*.png")):
            shutil.copyfile(png, out / png.name)
