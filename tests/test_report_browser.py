"""The HTML report in a real browser: headless Chromium loads it offline, decodes every image,
logs no console error (the report's Content-Security-Policy turns any external resource into
one), and a screenshot is saved to ``tests/artifacts/report.png`` for a human to look at.

No Python browser library is needed: Chromium's ``--dump-dom`` and ``--screenshot`` modes are
driven as a subprocess. The check runs on a copy of the report with a probe ``<script>``
appended (the report itself has none) that writes the image status into ``document.title``.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from hystnarx import plotting
from hystnarx.report import Report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
ARTIFACTS = Path(__file__).resolve().parent / "artifacts"
TIMEOUT = 60  # seconds; Chromium's first start on a loaded CI machine can be slow

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed"),
]

PROBE = """
<script>
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images);
  var bad = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); });
  document.title = (bad.length ? "IMAGES_BAD " + bad.length + "/" : "IMAGES_OK ") + imgs.length;
});
</script>
"""


def _chromium(args: list[str], profile: Path) -> subprocess.CompletedProcess:
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        f"--user-data-dir={profile}",
        "--enable-logging=stderr",
        "--v=0",
        *args,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT, check=False)


def _console_errors(stderr: str) -> list[str]:
    """Lines of Chromium's log that come from the page (console messages, uncaught errors)."""
    return [ln for ln in stderr.splitlines() if ":CONSOLE" in ln or "Uncaught" in ln]


def _probe(html_path: Path, tmp_path: Path) -> tuple[str, list[str]]:
    """Load a probe copy of ``html_path``; return (document title, console error lines)."""
    text = html_path.read_text(encoding="utf-8")
    # Allow the probe's inline script and nothing else: the rest of the policy stays in force.
    assert "default-src 'none';" in text
    text = text.replace("default-src 'none';", "default-src 'none'; script-src 'unsafe-inline';")
    probe = html_path.with_name(html_path.stem + ".probe.html")
    probe.write_text(text.replace("</body>", PROBE + "</body>"), encoding="utf-8")
    proc = _chromium(
        ["--virtual-time-budget=10000", "--dump-dom", probe.resolve().as_uri()],
        tmp_path / "profile-dom",
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    match = re.search(r"<title>([^<]*)</title>", proc.stdout)
    assert match, f"no <title> in the dumped DOM:\n{proc.stdout[:500]}\n{proc.stderr[-1500:]}"
    return match.group(1), _console_errors(proc.stderr)


def _small_report(folder: Path) -> Path:
    t = np.arange(800) / 800.0
    u = 3.0 * np.sin(2 * np.pi * 2.0 * t)
    y = np.tanh(u + 0.8 * np.sign(np.gradient(u)))
    png, _ = plotting.save_figure(
        plotting.time_series(
            t, {"circuit": y, "model": 0.97 * y}, ylabel="output y (V)", title="Free-run simulation"
        ),
        folder / "fig6a",
    )
    ref = np.where(t > 0.1, 2.0, 0.0)
    step = ref * (1 - np.exp(-np.clip(t - 0.1, 0, None) * 40))
    rep = Report("hystnarx reproduce — browser check", subtitle="A small generated report")
    rep.section("Model").paragraph("Free-run validation of the identified model (`eq. 13`).")
    rep.equation("y_k = 0.3790 y_{k−1} + 0.2721 x1_{k−1} + 0.2166 x2_{k−1}", number=13)
    rep.figure(png, "Free-run simulation on validation data.")
    rep.figure(plotting.xy_loops({"circuit": (u, y), "model": (u, 0.97 * y)}), "Loops.")
    rep.section("Control").note("Reconstructed circuit: absolute times differ from the paper.")
    rep.table(
        [
            {"tuning": "software", "rise (paper)": 0.030, "rise (ours)": 0.031},
            {"tuning": "heuristic", "rise (paper)": 0.330, "rise (ours)": 0.301},
        ],
        caption="Rise time of the 2 V step.",
        number_format="{:.3f}",
        groups=[("", 1), ("rise time (s)", 2)],
    )
    rep.figure(plotting.step_responses(t, ref, {"compensated": step}), "Step response.")
    return rep.write(folder / "report.html")


def test_report_loads_in_chromium(tmp_path):
    report = _small_report(tmp_path)
    title, errors = _probe(report, tmp_path)
    assert title == "IMAGES_OK 3"
    assert errors == []

    ARTIFACTS.mkdir(exist_ok=True)
    shot = ARTIFACTS / "report.png"
    shot.unlink(missing_ok=True)
    proc = _chromium(
        [
            f"--screenshot={shot}",
            "--window-size=1200,3000",
            "--virtual-time-budget=5000",
            report.resolve().as_uri(),
        ],
        tmp_path / "profile-shot",
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert _console_errors(proc.stderr) == []
    img = matplotlib.image.imread(shot)
    assert img.shape[:2] == (3000, 1200)
    assert float(img[..., :3].std()) > 0.05  # not a blank page


def test_probe_detects_broken_images_and_console_errors(tmp_path):
    # The check must be able to fail: an undecodable image, an external one (blocked by the
    # report's Content-Security-Policy) and a script error.
    report = Report("broken").paragraph("x").write(tmp_path / "broken.html")
    text = report.read_text(encoding="utf-8").replace(
        "</main>",
        '<img src="data:image/png;base64,AAAA" alt="bad">'
        '<img src="https://example.invalid/x.png" alt="external"></main>',
    )
    report.write_text(
        text.replace("</body>", "<script>undefinedFunction();</script></body>"), encoding="utf-8"
    )
    title, errors = _probe(report, tmp_path)
    assert title == "IMAGES_BAD 2/2"
    joined = "\n".join(errors)
    assert "Content Security Policy" in joined
    assert "undefinedFunction" in joined


@pytest.mark.slow  # a reproduce run (~15 s); test_report_loads_in_chromium covers the page
def test_reproduce_report_loads_in_chromium(tmp_path):
    """The report written by ``hystnarx reproduce`` (short configuration) in the browser."""
    from hystnarx.experiments import ReproduceConfig, reproduce

    out = tmp_path / "reproduce"
    reproduce(out, config=ReproduceConfig.quick(), progress=False)
    report = out / "report.html"
    n_figures = report.read_text(encoding="utf-8").count("<img")
    assert n_figures >= 10
    title, errors = _probe(report, tmp_path)
    assert title == f"IMAGES_OK {n_figures}"
    assert errors == []
    ARTIFACTS.mkdir(exist_ok=True)
    shot = ARTIFACTS / "reproduce_report.png"
    shot.unlink(missing_ok=True)
    proc = _chromium(
        [f"--screenshot={shot}", "--window-size=1200,4000", "--virtual-time-budget=5000",
         report.resolve().as_uri()],
        tmp_path / "profile-shot",
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert shot.stat().st_size > 10_000
