"""README.md's examples, run in the order written, in one temporary folder.

Every fenced block marked ``bash``/``sh``/``shell`` or ``python`` runs: shell blocks line by line
(``bash -c``, the venv's ``manualbot`` and ``python`` first on PATH), Python blocks one after
another in one namespace, so a block sees what the blocks above it made. What a line shows as
optional, ``[--json]``, is passed; an optional group with a placeholder in capitals or a choice
(``[--color-topic T]``, ``[--ray local|auto|HOST:PORT]``) is left out; ``# ...`` comments are
dropped.

HTML comments just above a block (invisible on the rendered page) steer the test:

- ``<!-- test: skip (reason) -->``: the block is not run;
- ``<!-- test: skip-lines "PREFIX" "PREFIX" (reason) -->``: its lines that start with a prefix
  are not run;
- ``<!-- test: setup`` newline Python code ``-->``: code run first (in the blocks' namespace) to
  make the inputs a block takes as given (``t, Y``, ``scene.pcd``, ...) from the shipped tasks
  and the reference data.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from conftest import DATA, require_data

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
SHELL = {"bash", "sh", "shell", "console"}
FENCE = re.compile(r"^```(\S*)\s*$")
DIRECTIVE = re.compile(r"<!--\s*test:\s*(.*?)\s*-->", re.S)


@dataclass
class Block:
    line: int  # README line of the opening fence (1-based)
    language: str
    code: str
    skip: str | None = None
    skip_lines: tuple[str, ...] = ()
    setup: list[str] = field(default_factory=list)


def _directives(text_before: str) -> list[str]:
    """The ``<!-- test: ... -->`` comments directly above a fence (blank lines between allowed)."""
    found: list[str] = []
    rest = text_before.rstrip()
    while rest.endswith("-->"):
        start = rest.rfind("<!--")
        m = DIRECTIVE.fullmatch(rest[start:])
        if start < 0 or m is None:
            break
        found.insert(0, m.group(1))
        rest = rest[:start].rstrip()
    return found


def readme_blocks(text: str) -> list[Block]:
    lines = text.splitlines()
    blocks: list[Block] = []
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        start, language = i, m.group(1).lower()
        j = i + 1
        while j < len(lines) and not lines[j].startswith("```"):
            j += 1
        block = Block(start + 1, language, "\n".join(lines[start + 1:j]) + "\n")
        for d in _directives("\n".join(lines[:start])):
            if d.startswith("skip-lines"):
                block.skip_lines = tuple(re.findall(r'"([^"]+)"', d))
            elif d.startswith("skip"):
                block.skip = d[len("skip"):].strip() or "no reason given"
            elif d.startswith("setup"):
                block.setup.append(d[len("setup"):])
            else:
                raise AssertionError(f"README.md:{start + 1}: unknown test directive {d!r}")
        blocks.append(block)
        i = j + 1
    return [b for b in blocks if b.language in SHELL | {"python"}]


PLACEHOLDER = re.compile(r"\b[A-Z][A-Z0-9_]*\b")


def shell_command(line: str) -> str:
    """A README command line as it is run (see the module doc); '' for a comment line."""
    words = shlex.split(line, comments=True, posix=True)
    # quote what the shell would split or expand; the brackets and bars of optional groups stay
    text = " ".join(shlex.quote(w) if re.search(r"[\s'\"$`\\;&<>()*?]", w) else w for w in words)

    def optional(m: re.Match[str]) -> str:
        inner = m.group(1)
        return "" if "|" in inner or PLACEHOLDER.search(inner) else f" {inner} "

    while re.search(r"\[[^\[\]]*\]", text):
        text = re.sub(r"\[([^\[\]]*)\]", optional, text)
    return " ".join(text.split())


def test_command_lines_as_run() -> None:
    """The optional-argument convention, on lines of the README's shape."""
    assert shell_command("manualbot perceive scene.pcd [--json] [--plot out.png]   # objects") == \
        "manualbot perceive scene.pcd --json --plot out.png"
    assert shell_command("manualbot db build m/ --views 80 -o o.db [--ray local|auto|HOST:PORT]") == \
        "manualbot db build m/ --views 80 -o o.db"
    assert shell_command("manualbot recognize s.pcd --db o.db [--json [--xyzw]] [--robot-camera T.txt]") == \
        "manualbot recognize s.pcd --db o.db --json --xyzw"
    assert shell_command("# only a comment") == ""
    blocks = readme_blocks('<!-- test: skip (slow) -->\n```bash\nx\n```\n<!-- test: setup\nA = 1\n-->\n\n```python\ny\n```\n')
    assert [(b.language, b.skip, b.setup) for b in blocks] == [("bash", "(slow)", []), ("python", None, ["\nA = 1"])]


def test_readme_examples_run_in_order(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    require_data("pointclouds", "table_scene_mug_stereo_textured.pcd")
    blocks = readme_blocks(README.read_text(encoding="utf-8"))
    assert len(blocks) >= 20
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
           "PYTHONPATH": f"{REPO / 'python'}{os.pathsep}{os.environ.get('PYTHONPATH', '')}", "MANUALBOT_DATA": str(DATA)}
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "readme", "DATA": DATA, "REPO": REPO}
    ran = 0
    for block in blocks:
        if block.skip is not None:
            continue
        for code in block.setup:
            exec(compile(code, f"README.md:{block.line} (setup)", "exec"), namespace)  # noqa: S102
        if block.language == "python":
            exec(compile(block.code, f"README.md:{block.line}", "exec"), namespace)  # noqa: S102
            ran += 1
            continue
        for k, line in enumerate(block.code.splitlines(), start=block.line + 1):
            command = shell_command(line)
            if not command or command.startswith(block.skip_lines or ("\0",)):
                continue
            proc = subprocess.run(["bash", "-c", command], cwd=tmp_path, env=env, capture_output=True, text=True,
                                  timeout=900, stdin=subprocess.DEVNULL)
            assert proc.returncode == 0, f"README.md:{k}: {command!r} exited {proc.returncode}:\n{proc.stderr[-2000:]}"
            ran += 1
    assert ran >= 30
