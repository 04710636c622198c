"""The documentation site in a real browser: headless Chromium loads the built site's index
and one gallery page from disk (no network), every image decodes, the equations are typeset
by the bundled MathJax, no console message or uncaught error is logged, and screenshots are
saved to ``tests/artifacts/docs_*.png`` for a human to look at.

The site is built by ``sphinx-build -W --keep-going -b html docs docs/_build/html`` (CI does
it before the tests); this test reads ``$HYSTNARX_DOCS_HTML`` or ``docs/_build/html``. It is
skipped when no site is built, unless ``HYSTNARX_DOCS_HTML`` is set (then it must exist).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import matplotlib.image
import pytest

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
ARTIFACTS = Path(__file__).resolve().parent / "artifacts"
TIMEOUT = 90  # seconds; Chromium's first start on a loaded machine can be slow
SITE = Path(os.environ.get("HYSTNARX_DOCS_HTML", REPO / "docs" / "_build" / "html"))
GALLERY_PAGE = "auto_examples/plot_1_paper_in_ten_lines.html"

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed"),
]

PROBE = """
<script>
window.addEventListener("load", function () {
  setTimeout(function () {
    var imgs = Array.prototype.slice.call(document.images);
    var bad = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); });
    var math = document.querySelectorAll("mjx-container svg").length;
    document.title = (bad.length ? "IMAGES_BAD " + bad.length + "/" : "IMAGES_OK ")
      + imgs.length + " MATH " + math;
  }, 3000);
});
</script>
"""


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    if not (SITE / "index.html").is_file():
        if "HYSTNARX_DOCS_HTML" in os.environ:
            pytest.fail(f"HYSTNARX_DOCS_HTML={SITE} holds no built site")
        pytest.skip("the documentation is not built (sphinx-build … docs docs/_build/html)")
    copy = tmp_path_factory.mktemp("site") / "html"
    shutil.copytree(SITE, copy)
    return copy


def _chromium(args: list[str], profile: Path) -> subprocess.CompletedProcess:
    cmd = [
        CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
        "--no-first-run", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--hide-scrollbars", f"--user-data-dir={profile}",
        "--enable-logging=stderr", "--v=0", *args,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT, check=False)


def _console_errors(stderr: str) -> list[str]:
    """Lines of Chromium's log that report a problem of the page: console errors and
    warnings, uncaught exceptions, resources that failed to load. (The theme's informative
    ``console.log`` lines, logged as ``INFO:CONSOLE``, are not problems.)"""
    return [ln for ln in stderr.splitlines()
            if "ERROR:CONSOLE" in ln or "WARNING:CONSOLE" in ln or "Uncaught" in ln
            or "net::ERR_" in ln]


def _probe(page: Path, tmp_path: Path) -> tuple[str, list[str]]:
    probe = page.with_name(page.stem + ".probe.html")
    probe.write_text(page.read_text(encoding="utf-8").replace("</body>", PROBE + "</body>"),
                     encoding="utf-8")
    proc = _chromium(["--virtual-time-budget=15000", "--dump-dom", probe.as_uri()],
                     tmp_path / f"profile-dom-{page.stem}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    match = re.search(r"<title>([^<]*)</title>", proc.stdout)
    assert match, f"no <title> in the dumped DOM:\n{proc.stdout[:500]}\n{proc.stderr[-1500:]}"
    return match.group(1), _console_errors(proc.stderr)


def _screenshot(page: Path, name: str, tmp_path: Path, height: int) -> None:
    ARTIFACTS.mkdir(exist_ok=True)
    shot = ARTIFACTS / f"docs_{name}.png"
    shot.unlink(missing_ok=True)
    proc = _chromium([f"--screenshot={shot}", f"--window-size=1200,{height}",
                      "--virtual-time-budget=10000", page.as_uri()],
                     tmp_path / f"profile-shot-{name}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert _console_errors(proc.stderr) == []
    img = matplotlib.image.imread(shot)
    assert img.shape[:2] == (height, 1200)
    assert float(img[..., :3].std()) > 0.05  # not a blank page


def test_index_renders(site, tmp_path):
    title, errors = _probe(site / "index.html", tmp_path)
    assert errors == []
    match = re.fullmatch(r"IMAGES_OK (\d+) MATH (\d+)", title)
    assert match, title
    assert int(match.group(2)) >= 4  # the index's equations and inline symbols, typeset
    _screenshot(site / "index.html", "index", tmp_path, 1600)


def test_gallery_page_renders(site, tmp_path):
    page = site / GALLERY_PAGE
    html = page.read_text(encoding="utf-8")
    n_figures = len(re.findall(r'<img[^>]*src="[^"]*sphx_glr_plot_\w+?_\d+\.png"', html))
    assert n_figures >= 1
    title, errors = _probe(page, tmp_path)
    assert errors == []
    match = re.fullmatch(r"IMAGES_OK (\d+) MATH (\d+)", title)
    assert match, title
    assert int(match.group(1)) >= n_figures
    _screenshot(page, "gallery", tmp_path, 2400)


def test_probe_detects_broken_images_and_errors(site, tmp_path):
    # The check must be able to fail: an undecodable image, a missing one and a script error.
    page = site / "broken.html"
    text = (site / "index.html").read_text(encoding="utf-8").replace(
        "</article>",
        '<img src="data:image/png;base64,AAAA" alt="bad"><img src="missing.png" alt="gone">'
        "<script>undefinedFunction();</script></article>", 1)
    page.write_text(text, encoding="utf-8")
    title, errors = _probe(page, tmp_path)
    assert title.startswith("IMAGES_BAD 2/"), title
    assert any("undefinedFunction" in e for e in errors), errors
