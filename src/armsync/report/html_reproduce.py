"""The HTML report of a reproduction folder (``armsync reproduce paper --out DIR``).

:func:`reproduce_context` reads DIR/reproduce.json (the claims with their verdicts, the
metrics of every run, the figures), the introduction of DIR/reproduce.md and every image
under DIR/figures, for ``templates/reproduce.html.j2``.
"""

from __future__ import annotations

import json
from pathlib import Path

from armsync.errors import ArmsyncError
from armsync.report.html_common import (MAX_WIDTH, MIME, THUMB_WIDTH, figure_entry, file_uri,
                                         number)

VERDICT_CLASSES = {"holds": "holds", "does not hold": "fails", "not tested here": "untested"}


def reproduce_context(folder: Path) -> dict:
    """The template context of a reproduce report: ``title``, ``introduction``, ``claims``
    (each with its verdict's CSS class and its figures), ``verdicts`` (counts), ``stops``,
    ``passages``, ``timings``, ``figures`` (every image, inline) and ``missing`` (figure
    paths named in reproduce.json that are not there)."""
    folder = Path(folder)
    try:
        report = json.loads((folder / "reproduce.json").read_text())
    except json.JSONDecodeError as exc:
        raise ArmsyncError(f"{str(folder / 'reproduce.json')!r} is not valid JSON: {exc}") \
            from None
    title, introduction = _introduction(folder / "reproduce.md")
    gallery, missing = {}, []

    def entry(path_text) -> dict | None:
        if Path(path_text).suffix.lower() not in MIME:
            return None  # a PDF beside its PNG: the PNG is shown
        path = _figure_path(folder, path_text)
        if path is None:
            missing.append(str(path_text))
            return None
        key = str(path.resolve())
        if key not in gallery:
            gallery[key] = figure_entry(_relative(folder, path),
                                        file_uri(path, max_width=MAX_WIDTH))
            gallery[key]["thumb"] = file_uri(path, max_width=THUMB_WIDTH)
        return gallery[key]

    claims = []
    for claim in report.get("claims", []):
        figures = [e for e in (entry(p) for p in claim.get("figures", [])) if e is not None]
        claims.append(dict(claim=claim.get("claim", ""), paper=claim.get("paper", ""),
                           measured=claim.get("measured", ""),
                           verdict=claim.get("verdict", ""),
                           verdict_class=VERDICT_CLASSES.get(claim.get("verdict"), "untested"),
                           note=claim.get("note", ""), figures=figures))
    for path_text in report.get("figures", []):
        entry(path_text)
    for path in sorted((folder / "figures").glob("*")) if (folder / "figures").is_dir() else []:
        entry(path)
    verdicts = {}
    for c in claims:
        verdicts[c["verdict"]] = verdicts.get(c["verdict"], 0) + 1
    runs = report.get("runs", {})
    return dict(kind="reproduce", title=title, introduction=introduction, claims=claims,
                verdicts=verdicts, stops=stop_rows(runs), passages=passage_rows(runs),
                timings=timing_rows(runs), figures=list(gallery.values()), missing=missing,
                versions=_versions(runs))


def _introduction(md: Path) -> tuple[str, list[str]]:
    """(title, paragraphs) of reproduce.md: its first heading and the text before the
    claims table."""
    if not md.is_file():
        return "Reproduction", []
    title, paragraphs, current = "Reproduction", [], []
    for line in md.read_text().splitlines():
        if line.startswith("# "):
            title = line[2:].strip()
            continue
        if line.startswith("|") or line.startswith("#"):
            break
        if line.strip():
            current.append(line.strip())
        elif current:
            paragraphs.append(" ".join(current))
            current = []
    if current:
        paragraphs.append(" ".join(current))
    return title, paragraphs


def _figure_path(folder: Path, path_text) -> Path | None:
    """An image named in reproduce.json: relative to the folder, as written (the path
    when the folder was made), or by its name under folder/figures."""
    path = Path(path_text)
    for candidate in (folder / path, path, folder / "figures" / path.name):
        if candidate.is_file():
            return candidate
    return None


def _relative(folder: Path, path: Path) -> str:
    try:
        return str(path.resolve().relative_to(folder.resolve()))
    except ValueError:
        return path.name


def _runs(runs: dict):
    """(scenario, variant, metrics) of every run in reproduce.json."""
    for name, variants in runs.items():
        for variant, metrics in variants.items():
            yield name, variant, metrics


def stop_rows(runs: dict) -> list[list[str]]:
    """Where each run ended: scenario, variant, status, t, agent, why."""
    rows = []
    for name, variant, m in _runs(runs):
        agent = m.get("status_agent")
        rows.append([name, m.get("label") or variant, m.get("status", "?"),
                     number(m.get("status_t"), 6), "-" if agent is None else str(agent),
                     m.get("status_message", "")])
    return rows


def passage_rows(runs: dict, *, listed: int = 6) -> list[list[str]]:
    """Per run: scenario, variant, number of passages through det J = 0 and the first
    ``listed`` (agent at t, rest or work time, sign of det J before -> after)."""
    rows = []
    for name, variant, m in _runs(runs):
        passages = m.get("singular_passages", [])
        total = (m.get("overall") or {}).get("passages", len(passages))
        first = "; ".join(
            f"{p['agent']} at {p['t']:.4f} s ({'work' if p['work'] else 'rest'}, "
            f"{'+' if p['branch_before'] > 0 else '-'} -> {'+' if p['branch_after'] > 0 else '-'})"
            for p in passages[:listed])
        more = "; ..." if total > min(listed, len(passages)) else ""
        rows.append([name, m.get("label") or variant, str(total), (first or "none") + more])
    return rows


def timing_rows(runs: dict) -> list[list[str]]:
    """Per run: scenario, variant, status, compile and run time [s], steps, rejected."""
    rows = []
    for name, variant, m in _runs(runs):
        t, stats = m.get("timings") or {}, m.get("stats") or {}
        rows.append([name, m.get("label") or variant, m.get("status", "?"),
                     number(t.get("compile_s"), 3), number(t.get("run_s"), 3),
                     str(stats.get("num_steps", "n/a")),
                     str(stats.get("num_rejected_steps", "n/a"))])
    return rows


def _versions(runs: dict) -> dict:
    for _, _, m in _runs(runs):
        if m.get("versions"):
            return m["versions"]
    return {}
