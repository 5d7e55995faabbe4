"""The report in a real browser: Debian's chromium, headless, driven by playwright.

Opens the generated report from file://, as a reader would: no console error,
every image decodes, the A/B toggle changes what is shown, the exposure slider
changes the canvas's pixels, a description holding <script> is text. A screenshot
of each page is kept in out/test-artifacts/.
"""

import shutil
from pathlib import Path

import pytest

from reports.cli import main

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]
ARTIFACTS = Path(__file__).resolve().parents[1] / "out" / "test-artifacts"

SCENES = Path(__file__).parent / "scenes"  # the test scenes (conftest: scene_text, tiny)
SCENE = (SCENES / "script-scene.toml").read_text()

# `make test` installs Debian's chromium first (make browser): a missing browser is a
# failure of the set-up, never a reason to skip.


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("browser")
    scene = d / "script-scene.toml"
    scene.write_text(SCENE)
    out = d / "report"
    assert main(["report", str(scene), "-o", str(out), "--quick"]) == 0
    return out


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    assert Path(CHROMIUM).exists(), f"{CHROMIUM} is missing: `make browser` installs Debian's chromium"
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        yield b
        b.close()


def _open(browser, url):
    page = browser.new_page(viewport={"width": 1360, "height": 900})
    errors = []
    page.on("console", lambda m: errors.append(f"{m.type}: {m.text}") if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(f"pageerror: {e}"))
    page.on("requestfailed", lambda r: errors.append(f"requestfailed: {r.url}"))
    page.goto(url)
    page.wait_for_load_state("load")
    return page, errors


def _images_decode(page):
    bad = page.evaluate("""() => Array.from(document.images)
        .filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.getAttribute('src'))""")
    count = page.evaluate("() => document.images.length")
    return count, bad


def _canvas_hash(page):
    return page.evaluate("""() => { const c = document.getElementById('view');
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let h = 0; for (let i = 0; i < d.length; i++) h = (h * 31 + d[i]) >>> 0; return h; }""")


def test_index_page(report, browser):
    page, errors = _open(browser, (report / "index.html").as_uri())
    count, bad = _images_decode(page)
    assert count >= 2 and bad == []
    assert page.locator("table#scenes tbody tr").count() == 1
    page.locator("table#scenes thead th", has_text="FLIP").click()  # sorting runs without error
    assert "asc" in page.locator("table#scenes thead th", has_text="FLIP").get_attribute("class")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "report-index.png"), full_page=True)
    assert errors == []


def test_scene_page(report, browser):
    page, errors = _open(browser, (report / "script-scene" / "index.html").as_uri())
    count, bad = _images_decode(page)
    assert count >= 10 and bad == [], bad

    # the description is text: the script did not run, the markup shows literally
    assert page.evaluate("() => window.__pwned") is None
    desc = page.locator("p.desc").inner_text()
    assert "<script>window.__pwned = 1</script>" in desc and "<b>not bold</b>" in desc
    assert page.locator("p.desc b").count() == 0

    # A/B: click swaps what the canvas shows, and its pixels
    canvas = page.locator("#view")
    a_hash = _canvas_hash(page)
    assert canvas.get_attribute("data-showing") == "local"
    canvas.click()
    assert canvas.get_attribute("data-showing") == "reference"
    assert _canvas_hash(page) != a_hash
    page.keyboard.press("Space")
    assert canvas.get_attribute("data-showing") == "local" and _canvas_hash(page) == a_hash

    # exposure: the slider changes the pixels themselves
    page.locator("#exposure").fill("2")
    assert page.locator("#exposure-value").inner_text().startswith("+2.00")
    assert _canvas_hash(page) != a_hash
    page.locator("#exposure").fill("0")
    assert _canvas_hash(page) == a_hash

    # the difference displays
    hashes = set()
    for mode in ("abs", "rel", "flip"):
        page.locator("#diffmode").select_option(mode)
        assert canvas.get_attribute("data-showing") == "diff"
        hashes.add(_canvas_hash(page))
    assert len(hashes) == 3

    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.locator("#show button[data-show=local]").click()
    page.screenshot(path=str(ARTIFACTS / "report-scene.png"), full_page=True)
    assert errors == []


def test_chain_images_open_in_the_ab_viewer(report, browser):
    page, errors = _open(browser, (report / "script-scene" / "index.html").as_uri())
    canvas = page.locator("#view")
    local_hash = _canvas_hash(page)
    options = page.locator("#pickA option").all_inner_texts()
    assert options[:2] == ["local", "reference"] and any(o.startswith("chain 0 ·") for o in options)
    assert any(o == "real OpenGL" for o in options) or "no real-OpenGL image" in page.content()
    # a chain image's link puts it in A, the next image in B
    page.locator("a.open-ab[data-a=chain_2]").click()
    assert page.locator("#pickA").input_value() == "chain_2" and page.locator("#pickB").input_value() == "chain_3"
    assert canvas.get_attribute("data-showing") == "local" and "chain 2" in page.locator("#showing").inner_text()
    assert _canvas_hash(page) != local_hash
    # the chain's step 0 is the local image itself: the same pixels
    page.locator("#pickA").select_option("chain_0")
    assert _canvas_hash(page) == local_hash
    assert errors == []


def test_report_is_self_contained(report, tmp_path):
    moved = tmp_path / "elsewhere"
    shutil.copytree(report, moved)
    for html in moved.rglob("*.html"):
        text = html.read_text()
        assert "http://" not in text and "https://" not in text, html
        assert 'src="/' not in text and 'href="/' not in text, html
