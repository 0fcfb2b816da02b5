"""leaderboard.html in a real headless browser (Debian's chromium, driven by Playwright): it
loads with no console error and no network, a column header sorts the rows, a row opens its
controller's picture."""

import shutil
from dataclasses import replace
from pathlib import Path

import pytest

from baselines.benchmark import run_benchmark
from baselines.benchmark.protocol import PROTOCOL_V2_QUICK

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
TINY_V2 = replace(
    PROTOCOL_V2_QUICK,
    tracks=tuple(replace(t, episode_steps=150) for t in PROTOCOL_V2_QUICK.tracks),
    episodes_per_scene=2,
)


@pytest.fixture(scope="module")
def page_file(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("html") / "out"
    run_benchmark(["scripted", "random"], TINY_V2, out, workers=2, progress=False)
    return out / "leaderboard.html"


def test_the_page_is_self_contained(page_file):
    text = page_file.read_text()
    assert "http://" not in text and "https://" not in text  # no CDN, no network
    assert text.count("data:image/png;base64,") == 2  # each picture inside, once
    assert "<table" in text and "Columns" in text


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (apt-get install chromium)")
def test_the_page_sorts_and_opens_pictures_in_a_real_browser(page_file):
    sync_api = pytest.importorskip("playwright.sync_api", reason="needs playwright (test extra)")
    errors, requests = [], []
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=CHROMIUM,
            args=["--no-sandbox", "--disable-gpu", "--disable-background-networking"],
        )
        page = browser.new_page()
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("request", lambda r: requests.append(r.url))
        page.goto(page_file.as_uri())
        page.wait_for_load_state("load")
        assert errors == []
        assert all(url.startswith(("file:", "data:")) for url in requests), requests

        table = page.locator("table[id='roam/default']")
        names = table.locator("tr.row td:nth-child(2)")
        before = names.all_inner_texts()
        assert sorted(before) == ["random", "scripted"]
        header = table.locator("th", has_text="score").first
        header.click()  # ascending score: the lower-scoring controller first
        ascending = names.all_inner_texts()
        header.click()
        descending = names.all_inner_texts()
        assert ascending == descending[::-1] and ascending[0] == "random"

        detail = table.locator("tr.detail").first
        assert detail.is_hidden()
        table.locator("tr.row").first.click()
        picture = table.locator("tr.detail:not([hidden]) img")
        assert picture.count() == 1
        assert picture.evaluate("img => img.complete && img.naturalWidth > 100")
        assert errors == []
        browser.close()
