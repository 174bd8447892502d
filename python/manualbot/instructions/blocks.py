"""Manual text -> blocks (paragraphs, list items) with a per-character map back to the source."""

from __future__ import annotations

import re
from array import array
from dataclasses import dataclass, field

MAX_BLOCK_CHARS = 5_000
"""Paragraphs longer than this are cut (after a sentence end where there is one, else at
whitespace) before parsing: the parser's memory and the rules' work grow with a block's length."""

MAX_WORD_CHARS = 64
"""A run of non-space characters longer than this gets a space every ``MAX_WORD_CHARS``
characters: spaCy's tokenizer strips prefixes and suffixes one at a time, quadratic in a word's
length (``'(' * 20000`` took minutes). No real manual word is that long."""

_LONG_WORD = re.compile(r"\S{%d,}" % (MAX_WORD_CHARS + 1))
# A run of more than 8 punctuation / symbol characters ('((((', '#####', '.-.-.-') keeps its first
# four and the rest become spaces (same length, so offsets hold): the tokenizer would make a
# token of every character and the pipeline's cost is per token.
_PUNCT_RUN = re.compile(r"[^\w\s]{9,}")

_MARKER = re.compile(
    r"^(?P<m>(?:step\s+\d{1,3}\s*[:.)-]?|\(?\d{1,3}[.):]|\(?[a-zA-Z]\)|[a-z]\.|[-*+\u2022\u00b7\u2013"
    r"\u2014\u25aa\u25cf\u25cb\u2023\u2043]))\s+",
    re.IGNORECASE,
)
_HEADING = re.compile(r"^(#{1,6})\s+(.*)$")  # closing #s are stripped in code: linear
_RULE = re.compile(r"^\s*(=+|-{3,}|\*{3,}|_{3,})\s*$")
_INLINE_MARKUP = re.compile(r"\*\*|__|`|(?<!\w)\*(?=\S)|(?<=\S)\*(?!\w)")
_QUOTED = re.compile(
    r"(?:(?<=^)|(?<=[\s(\[/]))(?P<q>['\"\u2018\u201c`])(?P<label>[^'\"\u2018\u2019\u201c\u201d`\n]{1,40}?)"
    r"(?P<c>['\"\u2019\u201d])(?=$|[\s.,;:!?)\]/-])"
)
# '[START]', '<Menu>': control labels in brackets, as many manuals print them
_BRACKETED = re.compile(r"(?P<q>[\[<])(?P<label>[A-Za-z0-9][^\[\]<>\n]{0,39}?)(?P<c>[\]>])")
_TERMINAL = (".", "!", "?", ":", ";")


@dataclass
class _Block:
    text: str  # cleaned text handed to the parser
    src: array  # source offset of every character of ``text``
    marker: str
    heading: str
    labels: list[tuple[int, int]]  # quoted-label spans in cleaned coordinates
    closers: dict[int, int] = field(default_factory=dict)  # label end -> source end after its quote

    def to_source(self, i: int) -> int:
        if i < len(self.src):
            return int(self.src[max(i, 0)])
        return int(self.src[-1]) + 1 + (i - len(self.src)) if len(self.src) else i


class _BlockBuilder:
    """Accumulates source runs into a cleaned string with a per-character offset map."""

    def __init__(self, marker: str, heading: str) -> None:
        self.parts: list[str] = []
        self.src = array("q")
        self.marker = marker
        self.heading = heading

    def add(self, text: str, source_start: int) -> None:
        # Drop inline Markdown emphasis and code marks; each kept run keeps its source offset.
        pos = 0
        for m in _INLINE_MARKUP.finditer(text):
            self._add_run(text[pos : m.start()], source_start + pos)
            pos = m.end()
        self._add_run(text[pos:], source_start + pos)

    def _add_run(self, run: str, source_start: int) -> None:
        run = _PUNCT_RUN.sub(lambda m: m.group()[:4] + " " * (len(m.group()) - 4), run)
        pos = 0
        for m in _LONG_WORD.finditer(run):
            for cut in range(m.start() + MAX_WORD_CHARS, m.end(), MAX_WORD_CHARS):
                self._append(run[pos:cut], source_start + pos)
                self._append(" ", source_start + cut)  # inserted: maps onto the next character
                pos = cut
        self._append(run[pos:], source_start + pos)

    def _append(self, run: str, source_start: int) -> None:
        if run:
            self.parts.append(run)
            self.src.extend(range(source_start, source_start + len(run)))

    def add_space(self, source_pos: int) -> None:
        if self.parts:
            self._append(" ", source_pos)

    @property
    def last_text(self) -> str:
        return self.parts[-1] if self.parts else ""

    def build(self) -> _Block | None:
        text = "".join(self.parts)
        if not text.strip():
            return None
        # Quoted labels: drop the quote marks (the parser reads 'Push' key as a possessive
        # otherwise) and remember the label so the label component merges it into one token.
        labels: list[tuple[int, int]] = []
        keep = bytearray(b"\x01") * len(text)
        matches = sorted([*_QUOTED.finditer(text), *_BRACKETED.finditer(text)], key=lambda m: m.start())
        last_end = -1
        closers: dict[int, int] = {}
        for m in matches:
            label = m.group("label")
            if not label.strip() or label != label.strip() or m.start() < last_end:
                continue
            last_end = m.end()
            keep[m.start("q")] = 0
            keep[m.end("label")] = 0
            labels.append((m.start("label"), m.end("label")))
            closers[m.end("label")] = self.src[m.end("label")] + 1
        if not labels:
            return _Block(text, self.src, self.marker, self.heading, [])
        new_index = array("q", [0]) * (len(text) + 1)
        out_chars: list[str] = []
        src = array("q")
        n = 0
        for i, ch in enumerate(text):
            new_index[i] = n
            if keep[i]:
                out_chars.append(ch)
                src.append(self.src[i])
                n += 1
        new_index[len(text)] = n
        labels = [(new_index[a], new_index[b]) for a, b in labels]
        ends = {new_index[a]: e for a, e in closers.items()}
        return _Block("".join(out_chars), src, self.marker, self.heading, labels, ends)


def _split_blocks(text: str) -> list[_Block]:
    """Paragraphs, list items and lines of a plain-text / Markdown manual."""
    blocks: list[_Block] = []
    heading = ""
    current: _BlockBuilder | None = None
    pos = 0
    lines = text.splitlines(keepends=True)
    for raw in lines:
        line_start = pos
        pos += len(raw)
        line = raw.rstrip("\r\n")
        stripped = line.strip()
        lead = len(line) - len(line.lstrip())
        if not stripped or _RULE.match(line):
            if current is not None:
                b = current.build()
                if b is not None:
                    blocks.append(b)
                current = None
            continue
        hm = _HEADING.match(stripped)
        if hm:
            if current is not None:
                b = current.build()
                if b is not None:
                    blocks.append(b)
                current = None
            heading = hm.group(2).rstrip().rstrip("#").rstrip()
            continue
        mm = _MARKER.match(stripped)
        body_off = lead
        marker = ""
        if mm:
            marker = mm.group("m")
            body_off = lead + mm.end()
        body = line[body_off:].rstrip()
        if not body:
            continue
        continues = (
            current is not None
            and not mm
            and not current.last_text.rstrip().endswith(_TERMINAL)
            and body[:1].islower()
        )
        if not continues:
            if current is not None:
                b = current.build()
                if b is not None:
                    blocks.append(b)
            current = _BlockBuilder(marker, heading)
        else:
            assert current is not None
            current.add_space(line_start + body_off - 1)
        current.add(body, line_start + body_off)
    if current is not None:
        b = current.build()
        if b is not None:
            blocks.append(b)
    # Bound the parser's input: cut very long paragraphs at whitespace.
    out: list[_Block] = []
    for b in blocks:
        start = 0
        while start < len(b.text):
            end = min(len(b.text), start + MAX_BLOCK_CHARS)
            if end < len(b.text):
                cut = max(b.text.rfind(". ", start + 1, end), b.text.rfind("; ", start + 1, end))
                cut = cut + 1 if cut > start + MAX_BLOCK_CHARS // 2 else b.text.rfind(" ", start + 1, end)
                end = cut if cut > start else end
            if start == 0 and end == len(b.text):
                out.append(b)
                break
            labels = [(s0 - start, e0 - start) for s0, e0 in b.labels if s0 >= start and e0 <= end]
            closers = {e0 - start: v for e0, v in b.closers.items() if start < e0 <= end}
            out.append(_Block(b.text[start:end], b.src[start:end], b.marker if start == 0 else "",
                              b.heading, labels, closers))
            start = end
    return out

