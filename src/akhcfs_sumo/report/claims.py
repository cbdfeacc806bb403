"""The report's text checked against its own provenance: what it says about the data, the events and the policy.

:func:`check_claims` compares a report's Markdown, sentence by sentence, with the facts of its sweep
(:class:`~akhcfs_sumo.report.facts.ReportFacts`) and returns one line per contradiction;
:func:`~akhcfs_sumo.report.build.build_report` refuses to write a report with any. The rules (sites, catalogues,
held-back runs, events and scenarios, hand-written notes): docs/sweep.md, section "The report's text checked
(`akhcfs_sumo.report.claims`)".
"""

from __future__ import annotations

import re

from akhcfs_sumo.report.facts import PAPER_SITE, SITES, ReportFacts
from akhcfs_sumo.report.paper import PAPER_EVENTS, PAPER_SCENARIOS, PAPER_TEST_EVENTS, PAPER_TRAIN_EVENTS
from akhcfs_sumo.report.reasons import HAND_NOTES

COUNTED_SECTIONS = ("Summary", "What ran", "Differences from the paper")
"""The sections whose counts of events and scenarios are checked (others count groups and bins of events)."""

_SENTENCE = re.compile(r"(?<=[.!?])\s+(?=[A-Z*])")
_SITE = {s: re.compile(rf"(?<![\w-]){re.escape(s)}(?![\w-])") for s in SITES}
_PAPER = re.compile(r"\bpaper\b|\bpaper's\b")
_TRAINING = re.compile(r"\btrain(?:ed|ing)\b")
_TRAINED_ON = re.compile(r"\btrained on\b")
_DATA_PATH = re.compile(r"`(data/[^`\s]+)`")
_HELD_BACK = re.compile(r"(?<![\w.,])(\d[\d,]*) (?:collisions? )?(?:in|of) (\d[\d,]*) held-back runs")
_EVENTS = re.compile(r"(?<![\w.,])(\d[\d,]*) (?:[a-z-]+ ){0,2}events?\b")
_SCENARIOS = re.compile(r"(?<![\w.,])(\d[\d,]*) scenarios\b")
_HAND = re.compile(r"\*Hand-written \(([^)]*)\):\* (.*?)(?= \*Hand-written \(|$)")


def sentences(markdown: str) -> list[str]:
    """The report's sentences (each line of it split at sentence ends; table rows and headings as they are)."""
    return [s for line in markdown.splitlines() for s in _SENTENCE.split(line.strip()) if s]


def sections(markdown: str) -> dict[str, str]:
    """The text of each ``## `` section by its title (the text before the first one under '')."""
    out: dict[str, str] = {}
    title = ""
    for line in markdown.splitlines():
        if line.startswith("## "):
            title = line[3:].strip()
            continue
        out[title] = out.get(title, "") + line + "\n"
    return out


def _int(s: str) -> int:
    return int(s.replace(",", ""))


def _sites(f: ReportFacts, sentence: str) -> list[str]:
    """The site rules on one sentence."""
    out = []
    train_site = f.training.data.site if f.training is not None and f.training.data is not None else None
    for site, rx in _SITE.items():
        if not rx.search(sentence):
            continue
        if _TRAINED_ON.search(sentence) and site != train_site and not _PAPER.search(sentence):
            out.append(f"names {site} as training data, but the policy was trained on "
                       f"{train_site or 'no shipped catalogue'}: {sentence[:200]}")
        elif not (site == f.site or (site == PAPER_SITE and _PAPER.search(sentence))
                  or (site == train_site and _TRAINING.search(sentence))):
            where = (f"are of {f.site} (`{f.catalogue.path}`)" if f.site and f.catalogue else
                     "are of no recorded site" if f.n_events else "do not exist (stress events only)")
            out.append(f"names {site}, but this sweep's recorded events {where}: {sentence[:200]}")
    return out


def _known_paths(f: ReportFacts) -> set[str]:
    paths = {f.catalogue.path} if f.catalogue else set()
    if f.training is not None and f.training.data is not None:
        paths.add(f.training.data.path)
    return {p.rstrip("/") for p in paths}


def _event_counts(f: ReportFacts) -> set[int]:
    known = {f.n_events, f.n_stress, f.n_events + f.n_stress, PAPER_EVENTS, PAPER_TRAIN_EVENTS, PAPER_TEST_EVENTS}
    if f.catalogue is not None:
        known |= {n for n in (f.catalogue.n_events, f.catalogue.n_train, f.catalogue.n_test) if n is not None}
    if f.training is not None:
        known.add(f.training.eval_events)
    return known


def check_claims(markdown: str, facts: ReportFacts) -> list[str]:
    """Every contradiction between a report's text and its sweep's facts, one line each (empty: none)."""
    problems: list[str] = []
    paths = _known_paths(facts)
    evals = set()
    if facts.training is not None:
        evals = {(e.collisions, e.runs) for e in facts.training.evaluations}
        if facts.training.selected is not None:
            evals.add((facts.training.selected.collisions, facts.training.selected.runs))
    for s in sentences(markdown):
        problems += _sites(facts, s)
        for p in _DATA_PATH.findall(s):
            if p.rstrip("/") not in paths:
                problems.append(f"quotes the catalogue `{p}`, which is neither this sweep's nor the policy's "
                                f"training's: {s[:200]}")
        for c, r in _HELD_BACK.findall(s):
            if (_int(c), _int(r)) not in evals:
                problems.append(f"quotes {c} of {r} held-back runs, which no evaluation of the policy's training "
                                f"record has: {s[:200]}")
    for line in markdown.splitlines():
        for date, text in _HAND.findall(line):
            if not any(n.written == date and n.text == text.strip() for n in HAND_NOTES):
                problems.append(f"holds a hand-written passage that is not a registered note: {text[:200]}")
    events, n_sc = _event_counts(facts), {len(facts.scenarios), PAPER_SCENARIOS}
    for title, text in sections(markdown).items():
        if title not in COUNTED_SECTIONS:
            continue
        for s in sentences(text):
            problems += [f"counts {n} events, which no record of this sweep holds: {s[:200]}"
                         for n in _EVENTS.findall(s) if _int(n) not in events]
            problems += [f"counts {n} scenarios, but this sweep has {len(facts.scenarios)}: {s[:200]}"
                         for n in _SCENARIOS.findall(s) if _int(n) not in n_sc]
    return problems
