"""``python -m research.report RESULTS_DIR --out REPORT_DIR [--videos WORK_DIR]``: one HTML page of an experiments
run (the main table with its +- figures, the misspecified rows, the PR fronts, the ablation, the calibration
tables, the figure-1 plots, the overlays and videos, the command behind each number). Built from
RESULTS_DIR/experiments.json and the markdown files ``python -m research`` wrote; figures are linked relatively,
so the page is deterministic given the results files (``make experiments`` commits it)."""

from __future__ import annotations

import argparse
import html
import os
import re
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from posebop.jsonio import read_json
from posecore.cli import ArgumentParser, add_common_options, check_output_path, run_cli
from posecore.errors import UserError
from research.tables import markdown_table

_CSS = """
body { font-family: system-ui, sans-serif; line-height: 1.45; margin: 0 auto; padding: 0 1rem 3rem;
       max-width: 90rem; color: #1b1b1b; }
p, ul, .note { max-width: 60rem; }
h1, h2, h3 { line-height: 1.2; }
.scroll { overflow-x: auto; -webkit-overflow-scrolling: touch; margin: 0.5rem 0 1rem; }
table { border-collapse: collapse; font-size: 0.9rem; }
/* cells wrap at their spaces when a table is wider than the page (a value "0.514 ± 0.004" stays whole); a
   table scrolls in its box only where even its narrowest layout does not fit (a phone) */
th, td { border: 1px solid #ccc; padding: 0.25rem 0.5rem; text-align: left; vertical-align: top; }
th { background: #f2f2f2; }
pre { background: #f6f6f6; padding: 0.5rem; overflow-x: auto; font-size: 0.85rem; }
code { font-size: 0.9em; overflow-wrap: anywhere; }
figure { margin: 0.5rem 0 1rem; }
img, video { max-width: 100%; height: auto; }
.grid { display: grid; grid-template-columns: repeat(auto-fill, minmax(min(100%, 22rem), 1fr)); gap: 0.5rem; }
nav a { margin-right: 0.75rem; }
"""

# The one unit convention, stated once at the top of the page (README says the same)
UNITS_NOTE = ("Recall (BOP average recall, AR) and precision are fractions between 0 and 1 on this page and in the "
              "results files; the command lines (<code>tracker eval</code>, <code>python -m poseeval eval</code>) "
              "print the same numbers in percent (0.514 here is 51.4 there).")

_INLINE_CODE = re.compile(r"`([^`]+)`")
_BOLD = re.compile(r"\*\*([^*]+)\*\*")


def inline(text: str) -> str:
    """Markdown inline markup the results files use (`code`, **bold**) as HTML, the rest escaped."""
    parts = _INLINE_CODE.split(text)
    out = []
    for i, part in enumerate(parts):
        if i % 2:
            out.append(f"<code>{html.escape(part)}</code>")
        else:
            out.append(_BOLD.sub(r"<strong>\1</strong>", html.escape(part)))
    return "".join(out)


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def table_html(lines: Sequence[str]) -> str:
    """A markdown pipe table (header, separator, rows) as an HTML table in a box that scrolls horizontally where
    the table cannot wrap to the page's width."""
    def cell(text: str) -> str:
        return inline(text).replace(" ± ", "\u00a0±\u00a0").replace(" / ", "\u00a0/ ")

    head = "".join(f"<th>{cell(c)}</th>" for c in _cells(lines[0]))
    rows = "".join("<tr>" + "".join(f"<td>{cell(c)}</td>" for c in _cells(r)) + "</tr>\n" for r in lines[2:])
    return f'<div class="scroll"><table>\n<thead><tr>{head}</tr></thead>\n<tbody>\n{rows}</tbody></table></div>'


def markdown_html(text: str, shift: int = 0) -> str:
    """The small markdown subset of the results files (headings, paragraphs, bullet lists with indented
    continuation lines, fenced code, pipe tables) as HTML; headings moved ``shift`` levels down."""
    lines = text.splitlines()
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        if not line.strip():
            i += 1
        elif line.startswith("```"):
            j = i + 1
            while j < len(lines) and not lines[j].startswith("```"):
                j += 1
            out.append("<pre><code>" + html.escape("\n".join(lines[i + 1:j])) + "</code></pre>")
            i = j + 1
        elif line.startswith("#"):
            level = min(len(line) - len(line.lstrip("#")) + shift, 6)
            out.append(f"<h{level}>{inline(line.lstrip('#').strip())}</h{level}>")
            i += 1
        elif line.startswith("|"):
            j = i
            while j < len(lines) and lines[j].startswith("|"):
                j += 1
            out.append(table_html(lines[i:j]))
            i = j
        elif line.startswith("- "):
            items: list[str] = []
            while i < len(lines) and (lines[i].startswith("- ") or (lines[i].startswith("  ") and items)):
                if lines[i].startswith("- "):
                    items.append(lines[i][2:].strip())
                else:
                    items[-1] += " " + lines[i].strip()
                i += 1
            out.append("<ul>\n" + "".join(f"<li>{inline(t)}</li>\n" for t in items) + "</ul>")
        else:
            para = []
            while i < len(lines) and lines[i].strip() and not lines[i].startswith(("#", "|", "- ", "```")):
                para.append(lines[i].strip())
                i += 1
            out.append(f"<p>{inline(' '.join(para))}</p>")
    return "\n".join(out)


def markdown_sections(text: str) -> dict[str, str]:
    """A markdown file's ``## `` sections by heading (the text before the first one under "")."""
    sections: dict[str, list[str]] = {"": []}
    current = ""
    for line in text.splitlines():
        if line.startswith("## "):
            current = line[3:].strip()
            sections[current] = []
        else:
            sections[current].append(line)
    return {k: "\n".join(v) for k, v in sections.items()}


def _read_results(results_dir: Path) -> tuple[list[dict], dict[str, str]]:
    if not results_dir.is_dir():
        raise UserError(f"{results_dir}: no such results folder")
    results = read_json(results_dir / "experiments.json")
    if not isinstance(results, list) or not all(isinstance(r, dict) and {"dataset", "estimator", "table"} <= r.keys()
                                                for r in results):
        raise UserError(f"{results_dir / 'experiments.json'}: not the output of python -m research (a list of "
                        "results with dataset, estimator and table)")
    md = results_dir / "experiments.md"
    if not md.is_file():
        raise UserError(f"{md}: file is missing")
    return results, markdown_sections(md.read_text(encoding="utf-8"))


_OVERLAY = re.compile(r"_overlay_(\d+)_(\d+)$")


def caption(stem: str, dataset: str) -> str:
    """What a figure of the results folder shows, for a reader (from its file name: ``DATASET[_ESTIMATOR]_pr``,
    ``DATASET_figure1``, ``DATASET_overlay_SCENE_IMAGE``)."""
    rest = stem[len(dataset):]
    if rest.endswith("_pr"):
        estimator = rest[1:-3] or "cosypose"
        return (f"{dataset}, {estimator} estimates: precision against recall (BOP AR) of each motion model's "
                "threshold sweep on the tuning scenes; stars mark the operating points chosen and the per-frame "
                "estimates")
    if rest == "_figure1":
        return (f"{dataset}: the angle between each estimate of one object and its first-frame orientation over "
                "time (the paper's figure 1): the per-frame estimates as dots, the tracker's output as a line")
    m = _OVERLAY.search(stem)
    if m:
        return (f"{dataset}, scene {int(m[1])}, frame {int(m[2])}: outlines of the per-frame estimates (red) and "
                "of the tracker's output (green)")
    return stem.replace("_", " ")


def _figure(src: str, caption: str) -> str:
    return (f'<figure><img src="{html.escape(src)}" alt="{html.escape(caption)}" loading="lazy">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def collect_videos(videos_dir: Path) -> list[tuple[str, Path]]:
    """The MP4s under ``videos_dir`` (the harness's work folder: ESTIMATOR/DATASET/video/SCENE.mp4), each with
    a flat name made of its path (``cosypose_SynthHOPEStatic_000003.mp4``), in name order."""
    if not videos_dir.is_dir():
        raise UserError(f"--videos {videos_dir}: no such folder")
    found = []
    for f in sorted(videos_dir.rglob("*.mp4")):
        parts = [p for p in f.relative_to(videos_dir).parts if p != "video"]
        found.append(("_".join(parts), f))
    return found


def _table_sections(results: list[dict], sections: dict[str, str]) -> list[str]:
    """The main table and the misspecified estimates: the section's prose around its table; the tables
    themselves from the JSON, split by estimator."""
    main = [r for r in results if r["estimator"] == "cosypose"] or results
    others = [r for r in results if r not in main]
    body = ['<section id="main"><h2>Main table</h2>']
    main_lines = sections.get("Main table", "").splitlines()
    before = [ln for k, ln in enumerate(main_lines) if not any(m.startswith("|") for m in main_lines[:k + 1])]
    after = [ln for k, ln in enumerate(main_lines) if any(m.startswith("|") for m in main_lines[:k])
             and not ln.startswith("|")]
    body.append(markdown_html("\n".join(before)))
    body.append(table_html(markdown_table(main).splitlines()))
    body.append("</section>")
    body.append('<section id="misspecified"><h2>Misspecified estimates</h2>')
    body.append(table_html(markdown_table(others).splitlines()) if others else "<p>No other estimator in this run.</p>")
    body.append(markdown_html("\n".join(after)) + "</section>")
    return body


def _figure_sections(results_dir: Path, rel: str, datasets: list[str], sections: dict[str, str],
                     videos: list[tuple[str, Path]], overlays_title: str) -> list[str]:
    """The sections from the PR fronts to the end: figures (linked through ``rel``), videos, the ablation,
    calibration and reproduce text."""
    figures = results_dir / "figures"

    def figs_named(pattern: str) -> list[str]:
        return [_figure(f"{rel}/{f.name}", caption(f.stem, d))
                for d in datasets for f in sorted(figures.glob(f"{d}{pattern}"))]

    body = ['<section id="pr"><h2>PR fronts</h2><p>The tuning scenes\' precision-recall fronts and the '
            'operating points chosen on them.</p><div class="grid">'
            + "".join(figs_named("*_pr.png")) + "</div></section>"]
    oracle = [_figure(f"{rel}/{f.name}", f"{f.stem.removeprefix('authors_oracle_')}: the authors' tracker and this "
                      "one, fronts over their output thresholds on the held-out scenes")
              for f in sorted(figures.glob("authors_oracle_*.png"))]
    averaging = [_figure(f"{rel}/{f.name}", f"{f.stem.removeprefix('error_averaging_')}: independent samples of "
                         "the estimator's errors against the window, as measured and shuffled in time")
                 for f in sorted(figures.glob("error_averaging_*.png"))]
    wrong = [_figure(f"{rel}/{f.name}", f"{f.stem.removeprefix('rivals_')}: per scene and object, the tracker's "
                     "wrong share of its outputs against the per-frame estimator's of its estimates (held-out)")
             for f in sorted(figures.glob("rivals_*.png"))]
    body.append('<section id="oracle"><h2>Authors\' tracker</h2><p>The authors\' tracker and this one on the same '
                'estimates: held-out precision-recall fronts.</p>'
                + ('<p>Tables and commands: authors_oracle.md (<code>python -m research.authors_oracle</code>).</p>'
                   '<div class="grid">' + "".join(oracle) + "</div>" if oracle
                   else "<p>No authors_oracle figures in this results folder.</p>")
                + ('<p>What averaging can buy (authors_oracle_findings.md, <code>python -m research.error_averaging'
                   '</code>): the independent samples the estimator\'s errors hold over a window of frames, as '
                   'measured and shuffled in time.</p><div class="grid">' + "".join(averaging) + "</div>"
                   if averaging else "")
                + ('<p>Where the wrong outputs come from (authors_oracle_findings.md, <code>python -m '
                   'research.front_diagnostics rivals</code>): objects the estimator gets wrong more often than right, '
                   'where the tracker follows its measurements.</p><div class="grid">' + "".join(wrong) + "</div>"
                   if wrong else "") + "</section>")
    body.append('<section id="ablation"><h2>Covariance-model ablation</h2>'
                + markdown_html(sections.get("Covariance-model ablation", "")) + "</section>")
    calibration = results_dir / "calibration.md"
    body.append('<section id="calibration">' + (
        markdown_html(calibration.read_text(encoding="utf-8"), shift=1) if calibration.is_file()
        else "<h2>Calibration</h2><p>No calibration.md in this results folder.</p>") + "</section>")
    body.append('<section id="figure1"><h2>Figure 1</h2><p>The angle of each estimate to the first-frame pose.</p>'
                + "".join(figs_named("_figure1.png")) + "</section>")
    body.append(f'<section id="overlays"><h2>{overlays_title}</h2><p>Per-frame estimates red, the tracker\'s '
                'output (the main model, recall-oriented) green, on the first scored scene.</p>')
    if videos:
        body.append("".join(f'<figure><video controls muted preload="metadata" src="videos/{html.escape(n)}">'
                            f"</video><figcaption>{html.escape(n)}</figcaption></figure>" for n, _ in videos))
    body.append('<div class="grid">' + "".join(figs_named("_overlay_*.png")) + "</div></section>")
    body.append('<section id="reproduce"><h2>Reproduce</h2>'
                + markdown_html(sections.get("Operating points", ""), shift=1)
                + markdown_html(sections.get("Reproduce a row", ""), shift=0) + "</section>")
    return body


def _write_page(out_dir: Path, page: str, videos: list[tuple[str, Path]]) -> Path:
    """The videos copied into ``out_dir/videos``, then ``out_dir/index.html`` renamed into place (no
    half-written page after an error)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    if videos:
        (out_dir / "videos").mkdir(exist_ok=True)
        for name, src in videos:
            shutil.copyfile(src, out_dir / "videos" / name)
    path = out_dir / "index.html"
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(page, encoding="utf-8")
    os.replace(tmp, path)
    return path


def build_report(results_dir: Path, out_dir: Path, videos_dir: Path | None = None) -> Path:
    """Write ``out_dir/index.html`` (and copy the videos into ``out_dir/videos`` when ``videos_dir`` is given);
    the page links ``results_dir/figures`` relatively. Returns the page's path."""
    results_dir, out_dir = Path(results_dir), Path(out_dir)
    results, sections = _read_results(results_dir)
    videos = collect_videos(Path(videos_dir)) if videos_dir is not None else []
    rel = Path(os.path.relpath((results_dir / "figures").resolve(), out_dir.resolve())).as_posix()
    datasets = list(dict.fromkeys(r["dataset"] for r in results))

    overlays_title = "Overlays and videos" if videos else "Overlays"
    # the navigation names each section by its heading
    toc = [("main", "Main table"), ("misspecified", "Misspecified estimates"), ("pr", "PR fronts"),
           ("oracle", "Authors' tracker"),
           ("ablation", "Covariance-model ablation"), ("calibration", "Calibration"), ("figure1", "Figure 1"),
           ("overlays", overlays_title), ("reproduce", "Reproduce")]
    body = ['<h1>Experiments: temporally consistent 6D pose tracking</h1>']
    body.append("<nav>" + "".join(f'<a href="#{a}">{t}</a>' for a, t in toc) + "</nav>")
    body.append(f'<p class="note">{UNITS_NOTE}</p>')
    body.append(markdown_html(sections.get("", "").replace("# Experiments", "", 1)))
    body += _table_sections(results, sections)
    body += _figure_sections(results_dir, rel, datasets, sections, videos, overlays_title)

    page = ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
            f"<title>Experiments: {html.escape(', '.join(datasets))}</title>\n<style>{_CSS}</style>\n</head>\n"
            "<body>\n" + "\n".join(body) + "\n</body>\n</html>\n")
    return _write_page(out_dir, page, videos)


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="python -m research.report",
                            description="An HTML page of an experiments run (RESULTS_DIR written by python -m "
                                        "research): tables, figures, videos, the commands behind the numbers.")
    parser.add_argument("results", type=Path, metavar="RESULTS_DIR", help="the folder python -m research --out wrote")
    parser.add_argument("--out", type=Path, required=True, metavar="REPORT_DIR", help="where index.html goes")
    parser.add_argument("--videos", type=Path, default=None, metavar="WORK_DIR",
                        help="the harness's work folder (--work): its MP4 overlay videos are copied into "
                             "REPORT_DIR/videos and play inline (default: no videos)")
    add_common_options(parser)
    return parser


def _run(args: argparse.Namespace) -> int:
    check_output_path(args.out, "--out", folder=True)
    print(build_report(args.results, args.out, args.videos))
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_cli("research.report", build_parser(), argv, _run)


if __name__ == "__main__":
    sys.exit(main())
