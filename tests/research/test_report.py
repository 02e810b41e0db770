"""The HTML report of an experiments run (python -m research.report), built from the committed results/ and loaded
in headless Chromium (Debian's `chromium`, installed by make install; skipped with a message where it is missing):
the tables render, no image is broken, an included H.264 video has a duration."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from poseview.video import write_mp4
from research.report import build_report, main, markdown_html

RESULTS = Path(__file__).resolve().parents[2] / "results"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="no chromium on PATH (make install: apt chromium)")

# Written into a copy of the page: after load (and the videos' metadata), what the browser made of the page goes
# into the DOM, which --dump-dom prints.
_PROBE = """<script>
window.addEventListener("load", async () => {
  const videos = [...document.querySelectorAll("video")];
  await Promise.all(videos.map(v => v.readyState >= 1 ? null : new Promise(ok => {
    v.addEventListener("loadedmetadata", ok); v.addEventListener("error", ok); })));
  const imgs = [...document.querySelectorAll("img")];
  const out = {images: imgs.length, broken: imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src),
               tables: document.querySelectorAll("table").length,
               rows: document.querySelectorAll("tbody tr").length,
               table_width: Math.max(...[...document.querySelectorAll("table")].map(t => t.offsetWidth)),
               clipped: [...document.querySelectorAll("table")].filter(t => t.offsetWidth > t.parentElement.clientWidth)
                 .map(t => t.querySelector("tr").textContent.slice(0, 40)),
               durations: videos.map(v => v.duration), errors: videos.map(v => v.error && v.error.code),
               page_width: document.documentElement.scrollWidth, window_width: window.innerWidth};
  const pre = document.createElement("pre"); pre.id = "probe"; pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>"""


def _chromium(url: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                           "--mute-audio", "--autoplay-policy=no-user-gesture-required", *args, url],
                          capture_output=True, text=True, timeout=120)


def _probe(page: Path, width: int) -> dict:
    probed = page.with_name("probe.html")  # same folder: the relative links resolve the same
    probed.write_text(page.read_text().replace("</body>", _PROBE + "\n</body>"))
    run = _chromium(probed.as_uri(), f"--window-size={width},900", "--virtual-time-budget=10000", "--dump-dom")
    match = re.search(r'<pre id="probe">(.*?)</pre>', run.stdout)
    assert match, f"the probe did not run: {run.stderr[-2000:]}"
    return json.loads(match.group(1).replace("&quot;", '"').replace("&amp;", "&"))


@needs_chromium
@pytest.mark.parametrize("width", [1400, 1280, 390])  # a desktop, a laptop and a phone
def test_report_renders_in_chromium(tmp_path: Path, width: int) -> None:
    page = build_report(RESULTS, tmp_path / "report")
    seen = _probe(page, width)
    figures = sorted(p.name for p in (RESULTS / "figures").glob("*.png"))
    assert seen["images"] == len(figures) > 0 and seen["broken"] == []
    # main, misspecified, 2 ablation tables and calibration's tables; every result row of the JSON is a row
    n_calibration = sum(1 for ln in (RESULTS / "calibration.md").read_text().splitlines() if ln.startswith("|---"))
    assert seen["tables"] == 4 + n_calibration
    assert seen["rows"] > 40
    # wide tables scroll inside their box: the page itself is never wider than the window (headless Chromium
    # keeps a window at least 500 px wide, so "phone" is its narrowest)
    assert seen["page_width"] <= seen["window_width"]
    if width < 1000:
        assert seen["table_width"] > seen["window_width"]
    else:  # every table fits its box, wrapping its cells where needed: no column hidden behind a scroll bar
        assert seen["clipped"] == []
    shot = tmp_path / "shot.png"
    _chromium(page.as_uri(), f"--window-size={width},1600", f"--screenshot={shot}")
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@needs_chromium
def test_report_video_has_a_duration(tmp_path: Path) -> None:
    work = tmp_path / "work" / "cosypose" / "SynthHOPEStatic" / "video"
    work.mkdir(parents=True)
    frames = [np.full((48, 64, 3), 10 * k, np.uint8) for k in range(20)]
    write_mp4(work / "000003.mp4", frames, fps=10.0)
    page = build_report(RESULTS, tmp_path / "report", videos_dir=tmp_path / "work")
    assert (tmp_path / "report" / "videos" / "cosypose_SynthHOPEStatic_000003.mp4").is_file()
    seen = _probe(page, 1280)
    assert seen["errors"] == [None]
    assert seen["durations"] == [pytest.approx(2.0, abs=0.15)]


def test_report_is_deterministic_and_links_relatively(tmp_path: Path) -> None:
    first = build_report(RESULTS, tmp_path / "a").read_text()
    assert build_report(RESULTS, tmp_path / "a").read_text() == first
    srcs = re.findall(r'<img src="([^"]+)"', first)
    assert srcs and all(not s.startswith("/") and (tmp_path / "a" / s).resolve().is_file() for s in srcs)
    # every number of the main table, with its +- figure, and the command of each row
    results = json.loads((RESULTS / "experiments.json").read_text())
    cell = results[0]["table"]["per-frame"]
    assert f"{cell['recall']:.3f}\u00a0\u00b1\u00a0{cell['recall_std']:.3f}" in first  # kept on one line
    assert "<code>tracker run data/SynthHOPEStatic --detections" in first
    assert '<meta name="viewport"' in first


def test_markdown_subset() -> None:
    out = markdown_html("# T\n\na `x<y` **b**\nc\n\n- one\n  more\n- two\n\n| h | i |\n|---|---|\n| 1 | 2 |\n")
    assert out == ("<h1>T</h1>\n<p>a <code>x&lt;y</code> <strong>b</strong> c</p>\n"
                   "<ul>\n<li>one more</li>\n<li>two</li>\n</ul>\n"
                   '<div class="scroll"><table>\n<thead><tr><th>h</th><th>i</th></tr></thead>\n<tbody>\n'
                   "<tr><td>1</td><td>2</td></tr>\n</tbody></table></div>")


def test_bad_input_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main([str(tmp_path / "nope"), "--out", str(tmp_path / "r")]) == 2
    assert "no such results folder" in capsys.readouterr().err
    (tmp_path / "res").mkdir()
    (tmp_path / "res" / "experiments.json").write_text("{not json")
    assert main([str(tmp_path / "res"), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "experiments.json: line 1" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()


def test_navigation_captions_and_units_read_for_people(tmp_path: Path) -> None:
    from research.report import UNITS_NOTE

    page = build_report(RESULTS, tmp_path / "r").read_text()
    nav = re.search(r"<nav>(.*?)</nav>", page).group(1)
    links = re.findall(r'<a href="#([^"]+)">([^<]+)</a>', nav)
    assert len(links) == 9
    for anchor, text in links:  # each link's section exists and its heading begins with the link's words
        heading = re.search(rf'<section id="{anchor}">\s*<h2>([^<]*)', page)
        assert heading, anchor
        assert heading.group(1).startswith(text), (anchor, text, heading.group(1))
    assert "Overlays and videos" not in page  # no videos given: the section says what it has
    captions = re.findall(r"<figcaption>([^<]+)</figcaption>", page)
    assert captions and all("_" not in c and len(c.split()) >= 8 for c in captions), captions
    assert page.count(UNITS_NOTE) == 1
    with_videos = tmp_path / "w" / "cosypose" / "SynthHOPEStatic" / "video"
    with_videos.mkdir(parents=True)
    write_mp4(with_videos / "000003.mp4", [np.zeros((16, 16, 3), np.uint8)] * 3, fps=10.0)
    page = build_report(RESULTS, tmp_path / "v", videos_dir=tmp_path / "w").read_text()
    assert '<a href="#overlays">Overlays and videos</a>' in page and "<h2>Overlays and videos</h2>" in page
