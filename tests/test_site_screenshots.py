"""The docs site as a reader sees it: headless Chromium screenshots of the main pages.

Slow (a site build and a browser per page) and skipped where Chromium is absent
(``apt install chromium``). A page fails on a blank screenshot or an image that does not load.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlparse

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = ("index", "quickstart", "results", "viewing", "cli")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(CHROMIUM is None, reason="Chromium is absent (apt install chromium)"),
]


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    pytest.importorskip("mkdocs")
    out = tmp_path_factory.mktemp("site")
    cmd = [sys.executable, "-m", "mkdocs", "build", "--site-dir", str(out)]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, timeout=600)
    return out


class _Images(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.srcs: list[str] = []

    def handle_starttag(self, tag, attrs) -> None:
        if tag == "img":
            self.srcs.extend(v for k, v in attrs if k == "src" and v)


def _page(site: Path, name: str) -> Path:
    return site / "index.html" if name == "index" else site / name / "index.html"


def _shot(url: str, png: Path) -> np.ndarray:
    import matplotlib.image as mpimg

    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--window-size=1200,900",
        "--virtual-time-budget=3000",
        f"--screenshot={png}",
        url,
    ]
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    return (np.asarray(mpimg.imread(png))[..., :3] * 255).astype(np.uint8)


@pytest.mark.parametrize("name", PAGES)
def test_a_main_page_renders_with_its_images(site: Path, name: str, tmp_path: Path) -> None:
    page = _page(site, name)
    assert page.exists(), f"{name}: not built"
    parser = _Images()
    parser.feed(page.read_text(encoding="utf-8"))
    from PIL import Image

    for src in parser.srcs:
        if urlparse(src).scheme in ("http", "https", "data"):
            continue
        img = (page.parent / unquote(urlparse(src).path)).resolve()
        assert img.exists(), f"{name}: broken image {src}"
        with Image.open(img) as im:  # decodes: not an empty or damaged file
            im.load()
            assert im.size[0] > 16 and im.size[1] > 16, f"{name}: {src} is {im.size}"
    shot = _shot(page.as_uri(), tmp_path / f"{name}.png")
    ink = (shot.astype(int).sum(axis=2) < 600).mean()  # anything darker than near-white
    assert shot.std() > 10 and ink > 0.02, f"{name}: the page looks blank (ink {ink:.3f})"
    title = re.search(r"<title>(.*?)</title>", page.read_text(encoding="utf-8"))
    assert title and "hoapcom" in title.group(1).lower() or name == "index"
