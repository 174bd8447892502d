"""Extraction rules on a spaCy parse: imperative verbs, particles, objects, negation."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from manualbot.instructions.blocks import _Block
from manualbot.instructions.model import Step

if TYPE_CHECKING:
    from spacy.tokens import Span, Token

_NOUN_TAGS = frozenset({"NN", "NNS", "NNP", "NNPS"})
_SUBJ = frozenset({"nsubj", "nsubjpass", "csubj", "expl"})
_NEG_WORDS = frozenset({"not", "n't", "never"})
_PARTICLE_WORDS = frozenset({"on", "off", "out", "up", "down", "over", "in", "away", "around",
                             "apart", "aside", "through"})
_PARTITIVE = frozenset({
    "amount", "amounts", "quantity", "quantities", "bit", "drop", "drops", "pinch", "dash",
    "splash", "piece", "pieces", "cup", "cups", "cupful", "scoop", "scoops", "spoon", "spoons",
    "spoonful", "tablespoon", "tablespoons", "teaspoon", "teaspoons", "tbsp", "tsp", "ml", "litre",
    "litres", "liter", "liters", "gram", "grams", "packet", "packets", "sachet", "sachets",
    "handful", "lot", "lots", "couple", "part", "parts", "measure", "measures", "glass", "glasses",
    "dose", "doses", "capful", "capfuls", "kind", "type", "ladle", "ladles", "ladleful", "layer",
    "layers",
})
_TIME_WORDS = frozenset({
    "second", "seconds", "sec", "secs", "minute", "minutes", "min", "mins", "hour", "hours", "hr",
    "hrs", "day", "days", "week", "weeks", "month", "months", "year", "years", "moment",
    "moments", "while", "period", "night", "times",
})
_UNIT_WORDS = frozenset({"oz", "ml", "cm", "mm", "v", "w", "g", "kg", "l", "°c", "°f", "degrees"})
_SUBORDINATORS = frozenset({"until", "unless", "while", "because", "if", "when", "whenever",
                            "once", "as", "that", "so", "whether", "since", "till", "like"})
_SPATIAL_PREPS = frozenset({"in", "into", "on", "onto", "under", "beneath", "below", "underneath",
                            "over", "above", "inside", "to", "at", "beside", "behind", "near",
                            "against", "between", "through"})
_INSTRUCTING_MODALS = frozenset({"should", "must", "shall"})
_CLAUSE_OPENERS = frozenset({"please", "then", "first", "next", "finally", "now", "always",
                             "carefully", "gently", "firmly", "slowly", "also", "lastly",
                             "afterwards", "immediately", "simply", "just", "thoroughly",
                             "regularly", "again", "second", "third", "completely", "quickly"})
_COMMON_ADJECTIVES = frozenset({
    "hot", "cold", "warm", "cool", "fresh", "clean", "dry", "wet", "new", "old", "small", "large",
    "big", "little", "flat", "soft", "hard", "full", "empty", "inner", "outer", "upper", "lower",
    "rear", "left", "right", "main", "high", "low", "long", "short", "thin", "thick", "red",
    "green", "blue", "white", "black", "brown", "grey", "gray", "yellow", "dark", "deep",
    "shallow", "wide", "narrow", "heavy", "sharp", "smooth", "rough", "safe", "damp", "mild",
    "strong", "weak", "fine", "coarse", "whole", "half", "extra", "same", "other", "each",
    "every", "any", "all", "some", "few", "many", "much", "more", "most", "such", "own", "only",
    "first", "second", "third", "last", "next", "proper", "correct", "wrong", "free", "plain",
    "raw", "ripe", "sure", "ready", "open", "closed", "tight", "loose", "firm", "gentle", "brief",
    "quick", "slow", "entire", "separate", "desired", "required", "suitable", "clear", "bright",
    "pure", "sweet", "sour", "bitter", "frozen", "boiling", "running", "remaining", "equal",
    "single", "double", "maximum", "minimum", "approximately", "above", "below", "outside",
    "inside", "pale", "flexible", "electric", "wooden", "metallic", "solid", "liquid", "fresh",
    "lukewarm", "unattended", "upright", "halfway", "ajar", "ground", "sparkling", "foreign",
    "enough", "moving", "flowing", "matching", "following", "glowing", "excess", "permanent",
    "waterproof", "protective", "telescopic", "ultrasonic", "essential", "rear", "natural",
})
# Words that follow an object noun as a predicate or manner word, never as its head
# ('hold the hose upright', 'use the barbecue indoors', 'turn the handles inwards').
_PREDICATE_WORDS = frozenset({
    "upright", "indoors", "outdoors", "inwards", "outwards", "upwards", "downwards", "backwards",
    "forwards", "sideways", "vertically", "horizontally", "ajar", "apart", "together", "clean",
    "dry", "open", "closed", "shut", "flat", "tight", "loose", "free", "clear", "empty",
    "full", "straight", "unattended", "overnight", "halfway",
})
# Appliance part nouns the small tagger often reads as verbs inside a noun phrase ('the feed
# screw into', 'the bun rack on', 'the steam release handle to', 'the wine cooler stand').
_PART_NOUNS = frozenset("""
screw screws bit bits handle handles rack racks oven ovens cooler coolers cooker cookers maker
makers cover covers plug plugs switch switches flap flaps lock locks mop mops
brush brushes roll rolls seal seals guard guards filter filters tray trays lid lids
clamp clamps tank tanks spout spouts dial dials knob knobs lever levers nozzle nozzles nozzles
hose hoses cap caps holder holders container containers base bases plate plates blade blades
""".split())
_ADJ_SUFFIXES = ("able", "ible", "al", "ful", "ous", "ive", "less", "ic", "ish", "ary", "ory", "proof",
                 "ed", "est", "y", "ant", "ent", "ile")

# Common imperative verbs of appliance manuals. Used only to repair a parse: a word from this
# list opening a clause but tagged as a noun/adjective ('Empty the tray', 'press START') is
# read as the verb. Nouns that are also verbs but rarely start an instruction ('filter',
# 'cover' as a noun after 'and') are left to the parser unless they open a sentence.
IMPERATIVE_VERBS = frozenset("""
add adjust align allow apply arrange assemble attach avoid boil brew brush bring carry charge
check choose clean clear close connect cook cool cover cut defrost depress descale detach dial
disassemble discard disconnect dispense drain dry dust empty ensure enter fasten fill fit flip
fold follow grasp grind grip hang heat hold insert install keep knead let level lift line load
locate lock lower make measure microwave mix move open operate pierce place plug position pour
preheat press program pull push put raise reattach refill refit reinsert release remove repeat
replace reset return rinse rotate run scrape screw secure select set shake slide soak sort spin
squeeze stack start steam stir stop store switch take tamp tap tighten tilt toast touch turn
twist unclip unfold unhook unload unlock unplug unscrew untie use vacuum wait wash wind wipe
wrap
arrange bake blend chill clamp clip coat coil collect confirm dip eject extend feed flatten fry
grease guide heat iron label lay lean loosen mash melt mop oil overtighten peel pinch pour
prepare press process remove roll rotate scrub seal sear serve set soak spray spread sprinkle
squeeze steam sterilise sterilize stretch swirl thaw thread tighten tip toss transfer trim turn
unwind vacuum wet whisk increase decrease reduce adjust unfold lift lower hold wipe cover empty
rinse repeat replace reassemble refill reconnect restart resume retighten drop fold fit
""".split())


_AUX_WORDS = frozenset({"is", "are", "was", "were", "be", "been", "am", "has", "have", "had", "do",
                        "does", "did"})
_SYMBOL_MODIFIERS = frozenset({"+", "-", "\u2212", "\u2013"})  # 'the + and - buttons'


def _noun_modifier_adjective(t: Token) -> bool:
    """A word tagged as an adjective that is really a noun modifier ('oven gloves')."""
    if t.tag_ == "NNP":
        return True
    if t.tag_ not in ("JJ", "JJR"):
        return False
    w = t.lower_
    if w in _COMMON_ADJECTIVES:
        return False
    if "-" in w:
        return not _hyphen_adjective(w)
    return not any(w.endswith(suf) and len(w) - len(suf) >= 3 for suf in _ADJ_SUFFIXES)


_HYPHEN_ADJ_ENDS = ("safe", "free", "proof", "resistant", "based", "sized", "shaped", "like",
                    "friendly", "stick", "stable", "tight", "coloured", "colored", "frozen", "made", "tone")


def _hyphen_adjective(w: str) -> bool:
    """'microwave-safe', 'non-stick', 'heat-resistant': a hyphenated adjective, not a noun unit."""
    first, _, last = w.partition("-")
    last = last.rsplit("-", 1)[-1]
    return first in ("non", "semi", "extra", "well", "half") or last in _HYPHEN_ADJ_ENDS or \
        last.endswith(("ed", "ful", "less", "able", "ible", "ous", "ive"))


def _np_internal(t: Token) -> bool:
    tag = t.tag_
    if t.lower_.endswith("wise") or t.lower_ in _SUBORDINATORS:
        return False  # 'clockwise', 'anticlockwise': manner adverbs the tagger calls nouns
    if _title_label(t):
        return True
    toks = _toks(t)
    if tag == "VBD" and t.i + 1 < len(toks) and (toks[t.i + 1].tag_ in _NOUN_TAGS or _is_label(toks[t.i + 1])):
        return True  # 'Place chosen K-Cup': a participle the tagger read as past tense
    if _part_noun_after_noun(t):
        return True
    return (tag in _NOUN_TAGS or _is_label(t)
            or tag in ("DT", "PDT", "PRP$", "CD", "JJ", "JJR", "JJS", "VBN", "VBG", "HYPH", "POS", "NNPS")
            or (tag in ("VB", "VBP", "VBD") and t.dep_ in ("dobj", "pobj", "compound", "nsubjpass", "conj"))
            or (tag in ("VB", "VBP") and t.lower_ not in IMPERATIVE_VERBS and t.lower_ not in _AUX_WORDS
                and t.i > 0 and toks[t.i - 1].tag_ in _NOUN_TAGS)
            or (t.text in _SYMBOL_MODIFIERS and t.i + 1 < len(toks) and toks[t.i + 1].text != "."))


def _title_label(t: Token) -> bool:
    """A Title-case word inside a sentence names a control or part ('press Start again')."""
    return t.is_alpha and t.text[:1].isupper() and not t.is_sent_start and t.i > _bounds(t)[0] \
        and not t.text.isupper() and t.tag_ not in ("PRP", "DT", "IN", "CC", "MD")


def _part_noun_after_noun(t: Token) -> bool:
    """'the feed screw into', 'the spray arm nozzles regularly', 'the wine cooler stand': a part
    noun (or a plural the tagger read as a verb) right after a noun, not taking an object."""
    toks = _toks(t)
    if t.i == 0 or t.tag_ not in ("VB", "VBD", "VBP", "VBZ", "VBN", "JJR"):
        return False
    prev = toks[t.i - 1]
    if prev.tag_ not in ("NN", "NNS", "JJ") or _is_label(prev):
        return False
    nxt = toks[t.i + 1] if t.i + 1 < _bounds(t)[1] else None
    if nxt is not None and (nxt.lower_ in _OBJECT_STARTS or nxt.tag_ in ("CD",)):
        return False
    if t.lower_ in _PART_NOUNS:
        # not after 'let the lid', 'make the filter': there the next word is the bare infinitive
        k = t.i - 1
        while k > _bounds(t)[0] and toks[k].tag_ not in ("DT", "PRP$"):
            k -= 1
        return not (k > _bounds(t)[0] and toks[k - 1].lower_ in ("let", "make", "help", "have"))
    return t.tag_ == "VBZ" and t.dep_ in ("dobj", "pobj", "compound", "conj", "nsubj", "appos") and \
        t.lower_.endswith("s") and prev.tag_ in ("NN", "NNS")


def _headlike(t: Token, nxt: Token | None) -> bool:
    """Can ``t`` be the head noun of the chunk that ends at it?"""
    if t.lower_ in _PREDICATE_WORDS and t.i > 0 and _toks(t)[t.i - 1].tag_ in _NOUN_TAGS:
        return False  # 'hold the hose upright'
    if t.tag_ in _NOUN_TAGS or _is_label(t) or _title_label(t) or _part_noun_after_noun(t):
        return True
    if t.tag_ == "VBG":
        return True  # nominal -ing at the end of a noun run ('the front facing')
    if t.tag_ in ("VB", "VBP", "VBD", "JJ", "JJR") and t.dep_ in ("dobj", "pobj", "nsubjpass", "compound"):
        return True
    if t.tag_ in ("JJ", "JJR") and t.dep_ in ("conj", "nmod", "appos") and _noun_modifier_adjective(t):
        return True
    if t.tag_ in ("VB", "VBP") and t.lower_ not in IMPERATIVE_VERBS and t.lower_ not in _AUX_WORDS \
            and t.i > 0 and _toks(t)[t.i - 1].tag_ in _NOUN_TAGS:
        return True
    return False


class _Parsed:
    """One parsed sentence (a spaCy Span) of a block, mapping doc offsets to source offsets.

    ``skip`` is the index of a token the rules must ignore (-1: none), e.g. a subject a caller
    prepended to force a verb reading.
    """

    __slots__ = ("sent", "block", "skip")

    def __init__(self, sent: Span, block: _Block, skip: int = -1) -> None:
        self.sent = sent
        self.block = block
        self.skip = skip

    def src(self, char: int) -> int:
        return self.block.to_source(char)

    def src_end(self, char_end: int) -> int:
        """Source offset just past doc char ``char_end - 1`` (past a label's closing quote)."""
        closer = self.block.closers.get(char_end)
        return closer if closer is not None else self.block.to_source(char_end - 1) + 1


class _Chunk:
    __slots__ = ("tokens", "words", "head", "end")

    def __init__(self, tokens: list[Token], words: list[Token], head: Token, end: int) -> None:
        self.tokens = tokens
        self.words = words
        self.head = head
        self.end = end  # index after the chunk


def _chunk_at(doc: Sequence[Token], i: int, limit: int, stops: set[int]) -> _Chunk | None:
    """The noun phrase starting at token ``i`` (before ``limit``): head + one noun modifier."""
    if i >= limit or i in stops:
        return None
    t = doc[i]
    if t.tag_ in ("PRP",) and t.lower_ not in ("you", "i", "we"):
        return _Chunk([t], [t], t, i + 1)
    if t.tag_ in ("DT",) and t.lower_ in ("this", "these", "that", "those", "both") and \
            (i + 1 >= limit or not _np_internal(doc[i + 1]) or doc[i + 1].tag_ in ("DT",)):
        return _Chunk([t], [t], t, i + 1)
    j = i
    toks: list[Token] = []
    while j < limit and j not in stops:
        u = doc[j]
        if toks and u.dep_ in ("advmod", "oprd", "acomp", "npadvmod", "xcomp", "ccomp", "attr") \
                and u.head.i < u.i and _headlike(toks[-1], u) and \
                (u.tag_ not in _NOUN_TAGS or u.lower_ in _PREDICATE_WORDS) and not _part_noun_after_noun(u):
            break
        if toks and (toks[-1].tag_ in _NOUN_TAGS or _is_label(toks[-1]) or _part_noun_after_noun(toks[-1])) and (
                u.lower_ in _PREDICATE_WORDS or u.lower_.endswith("wards")
                or (u.tag_ in ("VBG", "VBN", "VBD", "VBP", "NN") and u.dep_ in ("acl", "relcl", "advcl")
                    and u.lower_.endswith(("ing", "ed", "wound", "left", "kept"))
                    and j + 1 < limit and doc[j + 1].tag_ in ("IN", "TO"))
                or (u.tag_ in ("VBD", "VBN", "VBP") and u.lower_ in ("wound", "left", "stuck", "kept", "held"))):
            break  # 'the mop standing in', 'threads wound around', 'the hose upright'
        if toks and u.tag_ == "VBG" and j + 1 < limit and doc[j + 1].lower_ in ("in", "on", "at", "into", "onto") \
                and toks[-1].tag_ in _NOUN_TAGS:
            break
        if toks and u.text in ("ON", "OFF", "UP", "DOWN", "OUT") and toks[-1].tag_ in _NOUN_TAGS \
                and not _is_label(toks[-1]) and (j + 1 >= limit or doc[j + 1].tag_ not in _NOUN_TAGS):
            break  # 'switch the kettle OFF': a shouted particle after the object
        if toks and (toks[-1].tag_ in _NOUN_TAGS or _is_label(toks[-1])) and (
                u.tag_ in ("CD", "DT", "PDT", "PRP$") or (u.tag_ in ("JJ", "JJS") and not _noun_modifier_adjective(u))):
            break  # 'rinse the rice two or three times', 'press PULSE several times'

        if u.tag_ == "VBG" and toks and j + 1 < limit and doc[j + 1].tag_ in ("DT", "PRP$", "PRP", "CD"):
            break  # 'measure the rice using the cup': a participle adjunct with its own object
        if _np_internal(u):
            toks.append(u)
            j += 1
            continue
        if u.lower_ in ("or", "and", ",") and toks and (toks[-1].tag_ in ("CD", "JJ") or toks[-1].text in _SYMBOL_MODIFIERS) \
                and j + 1 < limit and (doc[j + 1].tag_ in ("CD", "JJ") or doc[j + 1].text in _SYMBOL_MODIFIERS):
            toks.append(u)
            j += 1
            continue
        break
    # A noun followed by a finite verb is a clause subject, not part of this object.
    # Trim trailing words that cannot head a noun phrase ('time required', 'iron upright').
    while toks and not _headlike(toks[-1], doc[j] if j < len(doc) else None):
        toks.pop()
    # 'leave the iron unattended': a predicate adjective after the noun is not the head.
    while len(toks) >= 2 and toks[-1].tag_ in ("JJ", "JJR", "VBN") and not _noun_modifier_adjective(toks[-1]) \
            and _headlike(toks[-2], toks[-1]) and toks[-2].tag_ not in ("JJ", "JJR", "VBN"):
        toks.pop()
    # Cut at a second determiner ('the water the ...') or at a nominal -ing that has an object
    # of its own further right.
    if not toks:
        return None
    end = toks[-1].i + 1
    for k in range(1, len(toks)):
        if toks[k].tag_ in ("DT", "PDT", "PRP$") and toks[k - 1].tag_ not in ("CC",):
            toks = toks[:k]
            while toks and not _headlike(toks[-1], None):
                toks.pop()
            if not toks:
                return None
            end = toks[-1].i + 1
            break
    head = toks[-1]
    words = [head]
    if len(toks) >= 2:
        m = toks[-2]
        if _is_label(m) or (m.tag_ in _NOUN_TAGS and m.lower_ not in _UNIT_WORDS) or m.tag_ == "VBG" \
                or (m.tag_ in ("VB", "VBP") and m.dep_ == "compound") or _noun_modifier_adjective(m):
            # 'ground coffee', 'sparkling water': a participle or adjective the tagger called a noun
            if not ((m.tag_ in ("VBG", "NN") and m.lower_ in _COMMON_ADJECTIVES) and not _is_label(m)):
                words = [m, head]
    return _Chunk(toks, words, head, end)


# Container nouns that are partitive only when counted ('a knob of butter', 'two jars of ...'),
# not 'the knob of the oven'.
_COUNTED_PARTITIVE = frozenset({"knob", "knobs", "jar", "jars", "bottle", "bottles", "tube", "tubes",
                                "bag", "bags", "can", "cans", "carton", "cartons", "bowl", "bowls",
                                "jug", "jugs", "mug", "mugs", "slice", "slices"})


def _skip_partitive(doc: Sequence[Token], ch: _Chunk, limit: int, stops: set[int]) -> _Chunk:
    counted = ch.head.lower_ in _COUNTED_PARTITIVE and ch.tokens[0].lower_ in ("a", "an", "one") \
        or ch.head.lower_ in _COUNTED_PARTITIVE and ch.tokens[0].like_num
    if (ch.head.lower_ in _PARTITIVE or counted) and ch.end + 1 < limit and doc[ch.end].lower_ == "of":
        inner = _chunk_at(doc, ch.end + 1, limit, stops)
        if inner is not None:
            return inner
    return ch


def _is_measure(ch: _Chunk) -> bool:
    """'10 seconds', 'one minute', 'about 90 minutes': a time or measure phrase."""
    h = ch.head.lower_
    if ch.head.like_num and len(ch.tokens) == 1:
        return True
    counted = any(t.tag_ == "CD" or t.like_num or t.lower_ in ("a", "an", "few", "several", "about")
                  for t in ch.tokens[:-1])
    return counted and (h in _TIME_WORDS or h in _UNIT_WORDS)


_PARTICIPLE_WORDS = frozenset({"wound", "left", "stuck", "kept", "held", "attached", "supplied",
                               "provided", "included", "shown", "fitted", "marked"})


def _is_subject_of_clause(doc: Sequence[Token], ch: _Chunk) -> bool:
    return ch.end < len(doc) and doc[ch.end].tag_ in ("MD", "VBZ", "VBP") and \
        doc[ch.end].lower_ not in _PARTICIPLE_WORDS


class _Clause:
    __slots__ = ("verb", "particle", "negated", "objects", "dest", "instrument", "passive")

    def __init__(self, verb: Token) -> None:
        self.verb = verb
        self.particle: Token | None = None
        self.negated = False
        self.objects: list[_Chunk] = []
        self.dest: list[Token] = []
        self.instrument: list[Token] = []
        self.passive = False


def _has_subject(v: Token, skip: int) -> bool:
    """A real subject: not the injected 'You', not split from the verb by a comma or colon, not
    a section label ('WARNING: Do not touch ...')."""
    doc = _toks(v)
    for c in v.children:
        if c.dep_ in _SUBJ and c.i != skip and c.lower_ not in _SECTION_LABELS:
            lo, hi = sorted((c.right_edge.i, v.i))
            if not any(doc[k].text in (",", ":", ";", "(", "\u2013", "\u2014") for k in range(lo, hi)):
                return True
    return False


_SECTION_LABELS = frozenset({"warning", "caution", "note", "notes", "important", "danger", "tip",
                             "tips", "notice", "attention", "hint", "remember", "reminder"})


def _has_to_or_modal(v: Token) -> bool:
    return any(c.dep_ == "aux" and (c.tag_ in ("TO", "MD") or c.lower_ == "to") for c in v.children)


def _preceded_by_to(v: Token) -> bool:
    i = v.i - 1
    doc = _toks(v)
    lo = _bounds(v)[0]
    while i >= lo and doc[i].tag_ == "RB":
        i -= 1
    return i >= lo and doc[i].lower_ == "to"


def _clause_initial(v: Token, sent: Span, skip: int, loose: bool) -> bool:
    """``v`` opens a main clause: sentence start (after openers and 'do not'), after '(' or ';',
    after the comma closing a leading subordinate clause, or (``loose``) after 'and' / 'or' /
    ',' / 'then'."""
    doc = _toks(v)
    i = v.i - 1
    then = False
    while i >= sent.start:
        t = doc[i]
        if i == skip:
            return True
        then = then or t.lower_ == "then"
        if t.lower_ in _CLAUSE_OPENERS or t.lower_ in _NEG_WORDS or t.lower_ in ("do", "don't") \
                or (t.tag_ == "RB" and t.lower_.endswith("ly")):
            i -= 1
            continue
        if t.text == "," and then:
            return True  # ', then add the ...'
        if t.text == "," and i - 1 >= sent.start and doc[i - 1].lower_ in _CLAUSE_OPENERS:
            i -= 1
            continue
        break
    if i < sent.start:
        return True
    t = doc[i]
    if t.text in ("(", ";", ":", "[", "\u2013", "\u2014") or t.tag_ in ("-LRB-",):
        return True
    if (loose or then) and (t.lower_ in ("and", "or", "then", "&") or t.text == ","):
        return True
    if t.text == ",":
        first = doc[sent.start] if sent.start != skip else doc[sent.start + 1]
        return first.lower_ in ("if", "when", "whenever", "once", "after", "before", "while",
                                "to", "in", "for", "during", "until", "as", "with", "for")
    return False


def _in_purpose_clause(v: Token) -> bool:
    """``v`` is a to-infinitive or coordinated under one (not the object-gap case)."""
    if not (_has_to_or_modal(v) or _preceded_by_to(v)) and _after_leading_to_clause(v):
        return False
    t = v
    for _ in range(32):
        if _has_to_or_modal(t) or _preceded_by_to(t):
            return True
        if t.dep_ == "conj" and t.head.i != t.i:
            h = t.head
            if any(c.dep_ == "mark" for c in h.children) and \
                    any(_toks(t)[k].text == "," for k in range(h.i + 1, t.i)):
                return False  # 'If you will not use it, unplug it': the main clause after the comma
            if h.tag_ == "VB" and (_has_to_or_modal(h) or _preceded_by_to(h)):
                # 'Place a cup to fill with hot water ... and press the key': an object-gap
                # infinitive right after the main verb's object closes before 'and'.
                main = h.head
                gap = not any(c.dep_ == "dobj" for c in h.children) and \
                    any(c.dep_ == "dobj" and c.i < h.i for c in main.children)
                return not gap
            t = h
            continue
        return False
    return False


def _after_leading_to_clause(v: Token) -> bool:
    """The sentence opens with 'To ...,' and ``v`` comes after that comma."""
    doc = _toks(v)
    lo = _bounds(v)[0]
    if doc[lo].lower_ != "to" and not (lo + 2 < len(doc) and doc[lo].lower_ == "in" and doc[lo + 2].lower_ == "to"):
        return False
    for k in range(lo, v.i):
        if doc[k].text in (",", ";", ":"):
            return True
    return False


def _imperative_verbs(p: _Parsed) -> list[Token]:
    sent = p.sent
    skip = p.skip
    out: list[Token] = []
    for t in _toks(sent.root)[sent.start:sent.end]:
        if t.i == skip or not (t.is_alpha or (t.text.replace("-", "").isalpha() and "-" in t.text)):
            continue
        if _after_noun_in_phrase(t):
            continue  # 'the wire rack before', 'a dry, level surface': inside a noun phrase
        tag = t.tag_
        parser_verb = tag == "VB" or (skip >= 0 and tag == "VBP" and any(c.i == skip for c in t.children))
        if parser_verb:
            if t.dep_ in ("aux", "auxpass") or _has_to_or_modal(t) or _has_subject(t, skip):
                continue
            if _preceded_by_to(t) or _in_purpose_clause(t):
                continue
            if t.dep_ == "conj" and t.head.tag_ == "VB" and _has_to_or_modal(t.head):
                out.append(t)  # object-gap infinitive closed before 'and' (see _in_purpose_clause)
                continue
            if _main_link(t, p) or _clause_initial(t, sent, skip, loose=False):
                out.append(t)
                continue
            # A base-form verb coordinated with a finite one ('until it clicks and plug in').
            if t.dep_ == "conj" and t.head.tag_ in ("VBZ", "VBD", "VBN", "VBG", "VBP", "IN", "RP", "RB") and \
                    _clause_initial(t, sent, skip, True):
                out.append(t)
                continue
            # '... and unfold its arms', '... and increase the setting': a verb after a
            # coordinator that opens its own object, whatever the parser attached it to.
            if _clause_initial(t, sent, skip, True) and _takes_object_next(t):
                out.append(t)
            continue
        if t.text.isupper() and len(t.text) > 1:
            continue  # an ALL-CAPS label ('choose COOL, DRY or FAN'), not a verb
        # Repair: a manual verb opening a clause, tagged as something else.
        if t.lower_ in IMPERATIVE_VERBS and tag not in ("VBZ", "MD", "VBG", "TO") and \
                not _preceded_by_to(t) and not (t.dep_ in ("aux", "auxpass")) and \
                _clause_initial(t, sent, skip, loose=t.i != sent.start) and _opens_predicate(t):
            if tag in ("VBD", "VBN") and _has_subject(t, skip):
                continue
            out.append(t)
        elif tag in ("NN", "NNP", "JJ", "VBN", "VBD") and _opens_sentence(t, sent, skip) and _takes_object_next(t) \
                and t.lower_ not in _NOT_VERBS:
            # 'Oil the shuttle race', 'Lay the meat ...': a sentence-opening word followed by a
            # determiner or an object pronoun is an imperative whatever its tag.
            out.append(t)
    return out


_NOT_VERBS = frozenset({"all", "both", "each", "every", "only", "note", "caution", "warning",
                        "danger", "important", "tip", "hint", "step", "here", "there", "what",
                        "which", "this", "that", "these", "those", "such", "one", "none"})
_OBJECT_STARTS = frozenset({"the", "a", "an", "your", "its", "their", "this", "these", "that",
                            "those", "any", "all", "each", "both", "it", "them", "some", "every"})


def _takes_object_next(t: Token) -> bool:
    """The next word opens an object: a determiner, a possessive or an object pronoun."""
    doc = _toks(t)
    n = t.i + 1
    if n >= _bounds(t)[1]:
        return False
    u = doc[n]
    if u.lower_ in _PARTICLE_WORDS and n + 1 < _bounds(t)[1] and doc[n + 1].lower_ in _OBJECT_STARTS:
        return True  # 'mop up the water'
    return u.lower_ in _OBJECT_STARTS


def _opens_sentence(t: Token, sent: Span, skip: int) -> bool:
    """``t`` is the first word of the sentence or of a clause after ';' / ':', past openers
    ('then', 'always', 'do not')."""
    doc = _toks(t)
    i = t.i - 1
    while i >= sent.start and i != skip and (doc[i].lower_ in _CLAUSE_OPENERS or doc[i].lower_ in _NEG_WORDS
                                               or doc[i].lower_ in ("do", "don't")
                                               or (doc[i].tag_ == "RB" and doc[i].lower_.endswith("ly"))):
        i -= 1
    return i < sent.start or i == skip or doc[i].text in (";", ":", "(")


def _after_noun_in_phrase(t: Token) -> bool:
    """``t`` directly follows a noun or adjective of a noun phrase (no comma or coordinator
    between): imperatives never do. Also 'a dry, level surface': a word between an adjective
    + comma and a noun."""
    doc = _toks(t)
    lo = _bounds(t)[0]
    if t.i - 1 < lo:
        return False
    prev = doc[t.i - 1]
    if prev.tag_ in ("NN", "NNS") and not _is_label(prev) and t.i - 2 >= lo and \
            doc[t.i - 2].tag_ in ("DT", "PRP$", "JJ", "NN", "NNS", "VBG") and t.lower_ in _PART_NOUNS:
        return True
    if prev.text == "," and t.i - 2 >= lo and doc[t.i - 2].tag_ in ("JJ",) and t.i + 1 < len(doc) \
            and doc[t.i + 1].tag_ in _NOUN_TAGS and doc[t.i - 2].lower_ in _COMMON_ADJECTIVES:
        return True
    return False


def _opens_predicate(t: Token) -> bool:
    """The next word can follow a verb: an object, particle, preposition, adverb or the end."""
    doc = _toks(t)
    n = t.i + 1
    hi = _bounds(t)[1]
    if n >= hi:
        return True
    u = doc[n]
    if u.tag_ in ("MD", "VBZ", "POS") or u.lower_ in ("of", "is", "are", "was", "'s", "will", "can"):
        return False
    if u.tag_ == "VBD":
        # 'Place chosen K-Cup ...': a participle modifying the object, not a past-tense verb.
        return n + 1 < hi and _np_internal(doc[n + 1]) and doc[n + 1].tag_ not in ("DT",)
    return True


def _main_link(v: Token, p: _Parsed) -> bool:
    t = v
    for _ in range(64):
        if t.dep_ == "ROOT":
            return True
        if t.dep_ in ("conj", "parataxis"):
            t = t.head
            continue
        if t.dep_ in ("ccomp", "dep", "appos", "advcl", "csubj", "npadvmod") and \
                _clause_initial(t, p.sent, p.skip, loose=False):
            return True
        return False
    return False


def _negated(v: Token) -> bool:
    for c in v.children:
        if c.dep_ == "neg" or (c.lower_ in _NEG_WORDS and c.i < v.i):
            return True
    doc = _toks(v)
    i = v.i - 1
    lo = _bounds(v)[0]
    while i >= lo and doc[i].tag_ == "RB" and doc[i].lower_ not in _NEG_WORDS:
        i -= 1
    if i >= lo and doc[i].lower_ == "never":
        return True
    if i >= lo and doc[i].lower_ in ("not", "n't") and i - 1 >= lo and \
            doc[i - 1].lower_ in ("do", "does"):
        return True
    return i >= lo and doc[i].lower_ == "don't"


_PHRASAL = frozenset({("turn", "on"), ("turn", "off"), ("switch", "on"), ("switch", "off"),
                      ("plug", "in"), ("pick", "up"), ("take", "out"), ("take", "off"),
                      ("put", "on"), ("put", "away"), ("pull", "out"), ("wind", "up")})


def _is_particle_token(u: Token, nxt: Token | None) -> bool:
    if u.lower_ in ("back", "again", "together"):
        return False
    if u.i > 0 and (_toks(u)[u.i - 1].lower_, u.lower_) in _PHRASAL and \
            (nxt is None or nxt.lower_ not in ("to", "into", "onto", "of", "from")):
        return True  # 'Turn on the water tap': the tagger's preposition is the particle
    if (u.dep_ == "prt" or u.tag_ in ("RP", "RB")) and u.lower_ in _PARTICLE_WORDS:
        # 'pour away the water' (RB) / 'pick up the cup' (RP); 'up to the mark' is a preposition
        return nxt is None or nxt.lower_ not in ("to", "into", "onto", "of", "from")
    return False


def _late_particle(u: Token, nxt: Token | None) -> bool:
    """'turn the kettle off', 'pull the container out', 'press the switch down'."""
    if u.lower_ not in _PARTICLE_WORDS:
        return False
    doc = _toks(u)
    if u.lower_ == "out" and nxt is not None and nxt.lower_ == "of":
        after = doc[nxt.i + 1].lower_ if nxt.i + 1 < len(doc) else ""
        return after not in ("reach", "sight", "range", "direct", "the way")  # 'out of reach' is a place
    if nxt is not None and nxt.lower_ == "to" and u.lower_ in ("down", "up", "off", "out", "over"):
        after = doc[nxt.i + 1] if nxt.i + 1 < len(doc) else None
        if after is not None and (after.tag_ == "VB" or (u.lower_ != "up" and after.tag_ in ("NN", "CD"))):
            return True  # 'slide the trimmer up to shave', 'turn the controller down to position 1'
    if nxt is not None and (nxt.lower_ in ("to", "into", "onto", "of", "from", "the", "a", "an")
                            or _np_internal(nxt)):
        return False
    return u.tag_ in ("RP", "RB", "IN") or u.dep_ in ("prt", "advmod", "prep") or u.text in ("ON", "OFF", "UP", "DOWN", "OUT")


def _clause(v: Token, p: _Parsed, limit: int, stops: set[int]) -> _Clause:
    doc = _toks(v)
    cl = _Clause(v)
    cl.negated = _negated(v)
    i = v.i + 1
    nxt = doc[i + 1] if i + 1 < limit else None
    if i < limit and _is_particle_token(doc[i], nxt):
        cl.particle = doc[i]
        i += 1
    while i < limit and doc[i].tag_ == "RB" and doc[i].lower_ not in _PARTICLE_WORDS \
            and doc[i].lower_ not in _NEG_WORDS and i + 1 < limit and _np_internal(doc[i + 1]):
        i += 1
    if i + 2 < limit and doc[i].lower_ in ("at", "up") and doc[i + 1].lower_ in ("least", "most", "to") \
            and (doc[i + 2].like_num or doc[i + 2].lower_ in ("a", "an", "one")):
        i += 2  # 'add at least one cup of liquid'
    if i + 1 < limit and doc[i].lower_ in ("about", "approximately", "approx", "around", "roughly") \
            and doc[i + 1].like_num:
        i += 1  # 'leave about 10 cm of thread'

    ch = None
    if i < limit and not (doc[i].lower_ == "that" and doc[i].tag_ == "IN"):  # 'make sure that ...'
        ch = _chunk_at(doc, i, limit, stops)
    if ch is not None:
        ch = _skip_partitive(doc, ch, limit, stops)
        if _is_measure(ch) and ch.end + 1 < limit and doc[ch.end].lower_ == "of" and \
                (inner := _chunk_at(doc, ch.end + 1, limit, stops)) is not None and not _is_measure(inner):
            cl.objects = [inner]  # '10 cm of thread': a measure of something is that thing
            after = inner.end
        elif _is_measure(ch):
            cl.objects = []
            after = ch.end
        elif _is_subject_of_clause(doc, ch):
            after = i
        else:
            cl.objects = [ch]
            after = ch.end
            cl.objects += _coordinated(doc, ch, limit, stops, p)
            after = cl.objects[-1].end
        if cl.particle is None and after + 1 < limit and doc[after].lower_ in ("back", "again") \
                and doc[after + 1].lower_ in _PARTICLE_WORDS:
            after += 1  # 'slide the tank back in'
        if cl.particle is None and after < limit and doc[after].lower_ not in ("back", "again", "together"):
            n2 = doc[after + 1] if after + 1 < limit else None
            if _late_particle(doc[after], n2) or (
                    doc[after].dep_ == "prt" and doc[after].head.i == v.i
                    and (n2 is None or n2.lower_ not in ("to", "into", "onto", "of", "from"))):
                cl.particle = doc[after]
    else:
        # Rule 5: no direct object -> the first noun of the first prepositional phrase.
        if i < limit and doc[i].tag_ in ("IN", "TO", "RP") and doc[i].lower_ not in _SUBORDINATORS:
            inner = _chunk_at(doc, i + 1, limit, stops)
            if inner is not None and not (inner.end < limit and doc[inner.end].tag_ in ("VB", "VBZ", "VBP", "MD")
                                          and doc[i].lower_ != "for"):
                inner = _skip_partitive(doc, inner, limit, stops)
                if not _is_measure(inner) and inner.head.tag_ != "PRP":
                    cl.objects = [inner]
    used = {t.i for ch2 in cl.objects for t in ch2.tokens}
    cl.dest = _destination(v, used, limit, stops)
    cl.instrument = _instrument(v, used, limit, stops)
    return cl


def _coordinated(doc: Sequence[Token], first: _Chunk, limit: int, stops: set[int], p: _Parsed) -> list[_Chunk]:
    """'Remove the lid, basket and stem' -> the chunks after the first one."""
    out: list[_Chunk] = []
    cur = first
    while cur.end < limit:
        j = cur.end
        while j + 1 < limit and doc[j].tag_ == "RB" and doc[j + 1].text == ",":
            j += 1
        u = doc[j]
        if u.text == "," or u.lower_ in ("and", "or", "&"):
            k = j + 1
            while k < limit and doc[k].lower_ in ("and", "or", "then", ","):
                k += 1
            if k >= limit or k in stops:
                break
            w = doc[k]
            if w.lower_ in IMPERATIVE_VERBS and w.tag_ not in ("DT",) and not _np_internal_strict(w):
                break
            noun_modifier = w.tag_ in ("VB", "VBP") and w.lower_ not in IMPERATIVE_VERBS and k + 1 < limit \
                and doc[k + 1].tag_ in ("NN", "NNS")  # 'lid and filter basket' with 'filter' as a verb
            if w.tag_ in ("VB", "VBP", "VBZ", "MD", "IN", "TO", "RB", "WRB") and not noun_modifier:
                break
            if w.tag_ == "VBG" and k + 1 < limit and doc[k + 1].lower_ in _OBJECT_STARTS:
                break
            nxt = _chunk_at(doc, k, limit, stops)
            if nxt is None or _is_subject_of_clause(doc, nxt) or _is_measure(nxt):
                break
            nxt = _skip_partitive(doc, nxt, limit, stops)
            out.append(nxt)
            cur = nxt
            continue
        break
    return out


def _np_internal_strict(w: Token) -> bool:
    """A clause-opening word that is still clearly a noun ('and filter basket' tagged NN+dep)."""
    return w.tag_ in _NOUN_TAGS and w.dep_ in ("conj", "dobj", "pobj", "compound") and \
        w.head.tag_ not in ("VB",) and w.head.i > w.i


def _destination(v: Token, used: set[int], limit: int, stops: set[int]) -> list[Token]:
    doc = _toks(v)
    for k in range(v.i + 1, limit):
        t = doc[k]
        if k in stops:
            break
        if t.tag_ in ("IN",) and t.lower_ in _SPATIAL_PREPS and k not in used:
            if t.lower_ == "to" and k > 0 and doc[k - 1].lower_ == "up":
                continue  # 'fill ... up to the MAX mark': a level, not a place
            ch = _chunk_at(doc, k + 1, limit, stops)
            if ch is not None and not _is_measure(ch) and ch.head.i not in used:
                return list(ch.words)
    return []


def _instrument(v: Token, used: set[int], limit: int, stops: set[int]) -> list[Token]:
    """The object of the verb's first 'with' phrase: what the action is done with ('fill the
    tank with filtered or bottled water' -> 'water'); empty when there is none."""
    doc = _toks(v)
    for k in range(v.i + 1, limit):
        if k in stops:
            break
        if doc[k].lower_ == "with" and k not in used:
            j = k + 1
            while j < limit and j not in stops and doc[j].tag_ in ("JJ", "VBN", "CC", ","):
                j += 1  # 'with filtered or bottled water': the modifiers before the noun
            ch = _chunk_at(doc, j, limit, stops)
            if ch is not None and not _is_measure(ch) and ch.head.i not in used:
                return list(ch.words)
            return []
    return []


def _shared_objects(clauses: list[_Clause]) -> None:
    """'Press and hold the START button', 'Do not remove or puncture the lid'."""
    for a in range(len(clauses) - 2, -1, -1):
        c, nxt = clauses[a], clauses[a + 1]
        if c.objects or c.passive or nxt.passive:
            continue
        doc = _toks(c.verb)
        i = (c.particle.i if c.particle is not None else c.verb.i) + 1
        if i < len(doc) and doc[i].lower_ in ("and", "or", "&", ","):
            i += 1
            if i < len(doc) and doc[i].lower_ == "then":
                i += 1
            if i == nxt.verb.i and nxt.objects:
                c.objects = list(nxt.objects)
        if nxt.negated is False and c.negated and nxt.verb.i - (c.particle or c.verb).i <= 2:
            nxt.negated = True


def _modal_passives(p: _Parsed) -> list[_Clause]:
    """'Eggs ... should not be heated': action = participle, object = the subject."""
    out = []
    doc = _toks(p.sent.root)
    for t in doc[p.sent.start:p.sent.end]:
        if t.tag_ != "VBN":
            continue
        kids = list(t.children)
        if not any(c.dep_ == "auxpass" for c in kids):
            continue
        modal = next((c for c in kids if c.dep_ == "aux" and c.tag_ == "MD"), None)
        if modal is None or modal.lower_ not in _INSTRUCTING_MODALS:
            continue
        if any(c.dep_ == "mark" for c in kids) or t.dep_ in ("advcl", "relcl", "acl", "xcomp", "pcomp"):
            continue
        subj = next((c for c in kids if c.dep_ in ("nsubjpass", "nsubj")), None)
        cl = _Clause(t)
        cl.passive = True
        cl.negated = any(c.dep_ == "neg" or c.lower_ in _NEG_WORDS for c in kids)
        start = None
        if subj is not None:
            start = subj.left_edge.i
        elif modal.i > p.sent.start:
            start = p.sent.start if p.sent.start != p.skip else p.sent.start + 1
        if start is None:
            continue
        ch = _chunk_at(doc, start, modal.i, set())
        if ch is None:
            continue
        cl.objects = [_skip_partitive(doc, ch, modal.i, set())]
        out.append(cl)
    return out


def _clauses(p: _Parsed) -> list[_Clause]:
    sent = p.sent
    verbs = sorted(_imperative_verbs(p), key=lambda t: t.i)
    stops = {v.i for v in verbs}
    clauses: list[_Clause] = []
    for n, v in enumerate(verbs):
        limit = verbs[n + 1].i if n + 1 < len(verbs) else sent.end
        cl = _clause(v, p, limit, stops)
        if _is_cross_reference(cl):
            continue
        clauses.append(cl)
    _shared_objects(clauses)
    clauses += _modal_passives(p)
    clauses.sort(key=lambda c: c.verb.i)
    return clauses


_REFERENCE_NOUNS = frozenset({"page", "pages", "p", "fig", "figure", "figures", "section", "chapter",
                              "table", "step", "steps", "illustration", "diagram", "below", "above",
                              "instructions", "manual", "appendix"})


def _is_cross_reference(cl: _Clause) -> bool:
    """'(see Fig. 2)', 'refer to page 12': a pointer into the manual, not an action."""
    if cl.verb.lower_ not in ("see", "refer", "consult"):
        return False
    return not cl.objects or any(ch.head.lower_.rstrip(".") in _REFERENCE_NOUNS for ch in cl.objects)


class _DocCache:
    """Per-doc lookups the rules use many times: the token list (``doc[i]`` builds a new Token
    each call), label start offsets, and the bounds of the sentence being read."""

    __slots__ = ("toks", "label_chars", "bounds")

    def __init__(self, doc: Any) -> None:
        self.toks = list(doc)
        self.label_chars = doc.user_data.get("mb_label_chars", set())
        self.bounds = (0, len(doc))


def _cache(t: Token) -> _DocCache:
    c = t.doc.user_data.get("mb_cache")
    if c is None:
        c = t.doc.user_data["mb_cache"] = _DocCache(t.doc)
    return c


def _toks(t: Token) -> list[Token]:
    return _cache(t).toks


def _is_label(t: Token) -> bool:
    """Token merged from a quoted / bracketed / ALL-CAPS label by the label component."""
    return t.idx in _cache(t).label_chars


def _bounds(t: Token) -> tuple[int, int]:
    """(start, end) token indices of the sentence being read (set by :func:`_steps_of`; much
    cheaper than ``Token.sent``)."""
    return _cache(t).bounds


def _steps_of(p: _Parsed, sentence_index: int) -> list[tuple[Step, int]]:
    """The sentence's steps in text order, each with the token index of its verb."""
    _cache(p.sent.root).bounds = (p.sent.start, p.sent.end)
    steps: list[tuple[Step, int]] = []
    for cl in _clauses(p):
        action = cl.verb.lower_
        if cl.particle is not None:
            action = f"{action} {cl.particle.lower_}"
        dest = [t.text for t in cl.dest]
        instrument = [t.text for t in cl.instrument]
        for ch in cl.objects or [None]:
            words = ch.words if ch is not None else []
            toks = [cl.verb, *words] + ([cl.particle] if cl.particle is not None else [])
            start = min(t.idx for t in toks)
            end = max(t.idx + len(t.text) for t in toks)
            steps.append((Step(
                action=action,
                object=[w.text for w in words],
                negated=cl.negated,
                sentence_index=sentence_index,
                span=(p.src(start), p.src_end(end)),
                destination=dest,
                instrument=instrument,
            ), cl.verb.i))
    return steps
