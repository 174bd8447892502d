"""The reader never crashes: regressions for every reported fault and a hypothesis fuzz.

Any string (unicode, control characters, long sentences, nested brackets, markup) gives a
TaskPlan or a ``manualbot.errors`` exception. The fuzz runs ``MANUALBOT_FUZZ_EXAMPLES`` examples
per strategy (default 150, CI-sized); ``MANUALBOT_FUZZ_EXAMPLES=50000`` runs the long version.
"""

from __future__ import annotations

import json
import os
import random
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from manualbot.errors import FileFormatError, InvalidInput, ManualbotError
from manualbot.instructions import Extractor, TaskPlan
from manualbot.instructions.blocks import MAX_BLOCK_CHARS, MAX_WORD_CHARS, _split_blocks
from manualbot.plan import SkillPlan, plan

HERE = Path(__file__).resolve().parent
DEV = HERE / "data" / "instructions_dev.jsonl"
EXAMPLES = int(os.environ.get("MANUALBOT_FUZZ_EXAMPLES", "150"))


@pytest.fixture(scope="module")
def ex() -> Extractor:
    return Extractor()


def _real_sentences() -> list[str]:
    return [json.loads(line)["text"] for line in DEV.read_text(encoding="utf-8").splitlines() if line.strip()]


SENTENCES = _real_sentences()


def _read(ex: Extractor, text: str) -> None:
    """Extract and plan ``text``: a TaskPlan, or a manualbot error and nothing else."""
    try:
        tp = ex.extract(text)
    except ManualbotError:
        return
    assert isinstance(tp, TaskPlan)
    for s in tp.steps:
        assert 0 <= s.span[0] <= s.span[1] <= len(text)
        for c in s.conditions:
            assert 0 <= c.span[0] <= c.span[1] <= len(text)
    for sent in tp.sentences:
        assert 0 <= sent.span[0] <= sent.span[1] <= len(text)
    sp = plan(tp)
    assert isinstance(tp.table(), str) and isinstance(sp.table(), str)
    assert SkillPlan.from_json(sp.to_json()).skills == sp.skills
    assert TaskPlan.from_json(tp.to_json()).steps == tp.steps


# -- the reported faults, one by one ------------------------------------------------------------


def test_merged_labels_do_not_index_past_the_doc(ex: Extractor) -> None:
    # [E040]: the label component marked tokens by their index before the merge
    assert ex.extract("Tap the POWER/STOP key to switch it OFF.").pairs() == [
        ("tap", ["POWER/STOP", "key"], False)]
    for text in ("Press the 'Lock/Unlock' key, then press KEEP WARM/CANCEL.",
                 "Set the 'On/Off' switch to 'Auto-Start' and press START/STOP twice.",
                 "Hold 'K-Cup' and 'Lock/Unlock' and ON/OFF."):
        assert ex.extract(text).steps


def test_pipeline_on_raw_text_with_quoted_labels(ex: Extractor) -> None:
    # [E026]: the component must also work when the pipeline runs on raw text
    docs = list(ex.nlp.pipe(["Press the 'Keep Warm' key.", "Press 'START' and KEEP WARM/CANCEL.",
                             "Select \u201cQuick Wash\u201d and press START/PAUSE."]))
    assert [len(d) > 0 for d in docs] == [True, True, True]
    merged = [t.text for t in docs[1]]
    assert "KEEP WARM/CANCEL" in merged


def test_nested_brackets_and_punctuation_runs_are_bounded(ex: Extractor) -> None:
    # Quadratic in the tokenizer before (> 120 s and 8-13 s): now a few tokens.
    tp = ex.extract("Press " + "(" * 20000 + "the button" + ")" * 20000 + ".")
    assert [s.action for s in tp.steps] == ["press"]
    assert ex.extract("#" * 10000 + " Press the button.").pairs() == [("press", ["button"], False)]
    assert ex.extract("Press the button" + "!?" * 5000).pairs()[0][0] == "press"


def test_long_words_are_cut_and_spans_stay_in_the_source(ex: Extractor) -> None:
    word = "x" * (5 * MAX_WORD_CHARS + 3)
    text = f"Press the {word} button. Open the lid."
    tp = ex.extract(text)
    assert ("open", ["lid"], False) in tp.pairs()
    for s in tp.steps:
        assert text[s.span[0]:s.span[1]].split()[0].lower() in ("press", "open")
    blocks = _split_blocks(text)
    assert all(len(w) <= MAX_WORD_CHARS for b in blocks for w in b.text.split())


def test_one_long_paragraph_is_cut_into_bounded_blocks(ex: Extractor) -> None:
    text = "Press the start button and turn the dial to the left " * 4000  # ~210 000 chars, no period
    blocks = _split_blocks(text)
    assert len(blocks) > 1 and max(len(b.text) for b in blocks) <= MAX_BLOCK_CHARS
    tp = ex.extract(text)
    assert tp.steps and tp.steps[0].action == "press"
    assert all(text[s.span[0]:s.span[1]].lower().startswith(s.action.split()[0]) for s in tp.steps[:50])


def test_lone_surrogate_is_invalid_input(ex: Extractor) -> None:
    with pytest.raises(InvalidInput, match="surrogate"):
        ex.extract("Press the \ud800 button.")


def test_extract_file_reads_a_bounded_amount(ex: Extractor, tmp_path: Path) -> None:
    if Path("/dev/zero").exists():
        with pytest.raises(InvalidInput, match="bytes"):
            ex.extract_file("/dev/zero")
    with pytest.raises(InvalidInput, match="cannot read"):
        ex.extract_file(tmp_path)  # a directory
    with pytest.raises(InvalidInput, match="cannot read"):
        ex.extract_file(tmp_path / "missing.txt")


def test_extract_many_rejects_a_bare_string(ex: Extractor) -> None:
    with pytest.raises(InvalidInput, match="extract\\(\\)"):
        ex.extract_many("Press the button.")  # type: ignore[arg-type]
    with pytest.raises(InvalidInput):
        ex.extract_many(42)  # type: ignore[arg-type]
    assert [p.pairs() for p in ex.extract_many(iter(["Open the door."]))] == [[("open", ["door"], False)]]


@pytest.mark.parametrize("mutate", [
    lambda d: d["steps"][0].__setitem__("object", "water"),
    lambda d: d["steps"][0].__setitem__("span", [3]),
    lambda d: d["steps"][0].__setitem__("span", "ab"),
    lambda d: d["steps"][0].__setitem__("negated", "no"),
    lambda d: d["steps"][0].__setitem__("sentence_index", 1.5),
    lambda d: d["steps"][0].pop("action"),
    lambda d: d["steps"][0].__setitem__("conditions", [{"kind": "if"}]),
    lambda d: d.__setitem__("steps", {"a": 1}),
    lambda d: d.__setitem__("sentences", 5),
    lambda d: d["sentences"].__setitem__(0, "text"),
    lambda d: d.__setitem__("events", [None]),
    lambda d: d.__setitem__("model", 3),
], ids=["object-str", "span-short", "span-str", "negated-str", "index-float", "no-action",
        "condition-partial", "steps-dict", "sentences-int", "sentence-str", "event-null", "model-int"])
def test_mistyped_task_plans_are_file_format_errors(ex: Extractor, mutate) -> None:
    data = json.loads(ex.extract("If the light is off, press the RESET button. The lamp turns on.").to_json())
    mutate(data)
    with pytest.raises(FileFormatError):
        TaskPlan.from_json(json.dumps(data))


@pytest.mark.parametrize("bad", [
    '{"format": "manualbot.skillplan", "version": 1, "skills": [1]}',
    '{"format": "manualbot.skillplan", "version": 1, "skills": [{"name": "PressingButton"}]}',
    '{"format": "manualbot.skillplan", "version": 1, "skills": [], "constraints": ["x"]}',
    '{"format": "manualbot.skillplan", "version": 1, "skills": [], "holding": 3}',
    '{"format": "manualbot.skillplan", "version": 1, "skills": [{"name": "PressingButton", '
    '"target": "key", "step_index": 0, "action": "press", "confidence": 7}]}',
    '{"format": "manualbot.skillplan", "version": 1, "skills": [], "events": [{"text": 1}]}',
    "[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]",
    "[" * 100000 + "]" * 100000,
    '{"a":' * 50000 + "1" + "}" * 50000,
    b"\xff\xfe",
    None,
])
def test_mistyped_skill_plans_are_file_format_errors(bad: str) -> None:
    with pytest.raises(FileFormatError):
        SkillPlan.from_json(bad)  # type: ignore[arg-type]
    if not isinstance(bad, str) or bad.startswith(("[", "{\"a\"")):
        with pytest.raises(FileFormatError):
            TaskPlan.from_json(bad)  # type: ignore[arg-type]


def test_plan_json_with_brackets_in_strings_round_trips(ex: Extractor) -> None:
    tp = ex.extract("Press the " + "[" * 200 + " button.")
    assert TaskPlan.from_json(tp.to_json()).sentences == tp.sentences


# -- fuzz ---------------------------------------------------------------------------------------

_MANUAL_BITS = ["(", ")", "[", "]", "<", ">", "'", '"', "\u201c", "\u201d", "**", "`", "#", "- ",
                "1. ", "Step 2:", "\n", "\n\n", ";", ",", " and ", " then ", " if ", " until ", " not ",
                "ON/OFF", "K-Cup", "\t", "\u00a0", "\u200b", "\ufeff", "\x0b", "\x1f", "\u202e",
                "\U0001F600", "\u0301", "...", "!!", "??", "---", "===", "  ", "°C", "½"]


@st.composite
def _mutated_sentence(draw: st.DrawFn) -> str:
    """A real manual sentence with random edits: inserted bits, deleted and swapped spans,
    case flips, repetition."""
    text = draw(st.sampled_from(SENTENCES))
    for _ in range(draw(st.integers(0, 6))):
        op = draw(st.sampled_from(["insert", "delete", "upper", "repeat", "join", "char"]))
        pos = draw(st.integers(0, len(text)))
        if op == "insert":
            text = text[:pos] + draw(st.sampled_from(_MANUAL_BITS)) + text[pos:]
        elif op == "delete":
            text = text[:pos] + text[pos + draw(st.integers(1, 12)):]
        elif op == "upper":
            text = text[:pos] + text[pos:].upper()
        elif op == "repeat":
            text = text[:pos] + text[pos:pos + 8] * draw(st.integers(2, 60)) + text[pos:]
        elif op == "join":
            text = text + draw(st.sampled_from(["", " ", "\n", "\n\n"])) + draw(st.sampled_from(SENTENCES))
        else:
            text = text[:pos] + draw(st.characters()) + text[pos + 1:]
    return text


_FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=EXAMPLES <= 1000,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@_FUZZ
@given(text=st.text(alphabet=st.characters(blacklist_categories=()), max_size=400))
def test_fuzz_random_unicode_text(ex: Extractor, text: str) -> None:
    _read(ex, text)


@_FUZZ
@given(text=_mutated_sentence())
def test_fuzz_mutated_manual_sentences(ex: Extractor, text: str) -> None:
    _read(ex, text)


@_FUZZ
@given(parts=st.lists(st.one_of(st.sampled_from(_MANUAL_BITS), st.sampled_from(SENTENCES),
                                st.text(max_size=30)), max_size=25))
def test_fuzz_markup_and_structure(ex: Extractor, parts: list[str]) -> None:
    _read(ex, "".join(parts))


def test_fuzz_batches_match_single_reads(ex: Extractor) -> None:
    rnd = random.Random(15)
    texts = [rnd.choice(SENTENCES) + rnd.choice(_MANUAL_BITS) + rnd.choice(SENTENCES) for _ in range(40)]
    many = ex.extract_many(texts)
    assert [p.pairs() for p in many] == [ex.extract(t).pairs() for t in texts]
