r"""The runnable blocks of the project's Markdown documents: ``shimmy`` commands and Python code.

A fenced block is read in document order. In ``bash`` and ``console`` blocks every command whose first
word is ``shimmy`` is taken (``\`` continues a line; ``$ `` prompts are stripped); a ``console`` block's
lines after a command, up to the next prompt, are the output the text quotes. ``python`` blocks are
code. An HTML comment on the line before a fence tells the runner more (several, ``;``-separated):

- ``doc-run: skip (REASON)``: not run (it needs what a test machine lacks, e.g. a colcon workspace);
- ``doc-run: replace OLD => NEW``: run the block's commands with OLD replaced by NEW (a smaller grid, a
  shorter duration; OLD must occur in one of them);
- ``doc-run: file NAME``: a Python block is written to NAME in the document's working directory;
- ``doc-run: pytest NAME``: a Python block is written to NAME and run by pytest there;
- ``doc-run: fails``: the command is expected to exit with a non-zero status (an error the text shows);
- ``doc-run: shared``: a ``shimmy run ... --output NAME`` that tests of its own check too: the suite
  makes it once (test/conftest.py ``SharedRuns``) and the document reads a copy of its output.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

FENCE = re.compile(r"^```(\w*)\s*$")
DIRECTIVE = re.compile(r"<!--\s*doc-run:\s*(.*?)\s*-->")


@dataclass
class DocBlock:
    """One runnable item of a document: a ``shimmy`` command or a Python block."""

    kind: str  # "command" or "python"
    text: str  # the command line (one line) or the code
    line: int  # 1-based line of the block's fence in the document
    expected_output: list[str] = field(default_factory=list)
    skip: str = ""
    replacements: list[tuple[str, str]] = field(default_factory=list)
    file: str = ""
    pytest: bool = False
    fails: bool = False
    shared: bool = False

    def runnable_text(self) -> str:
        """Return the text with the document's replacements applied."""
        text = self.text
        for old, new in self.replacements:
            text = text.replace(old, new)
        return text


def _parse_directives(comment_line: str) -> dict:
    options: dict = {"replacements": []}
    match = DIRECTIVE.search(comment_line)
    if not match:
        return options
    for part in filter(None, (p.strip() for p in match.group(1).split(";"))):
        word, _, rest = part.partition(" ")
        if word == "skip":
            options["skip"] = rest.strip("() ") or "skipped"
        elif word == "replace":
            old, sep, new = rest.partition(" => ")
            if not sep:
                raise ValueError(f"doc-run replace needs 'OLD => NEW': {part!r}")
            options["replacements"].append((old, new))
        elif word in ("file", "pytest"):
            options["file"] = rest.strip()
            options["pytest"] = word == "pytest"
        elif word == "fails":
            options["fails"] = True
        elif word == "shared":
            options["shared"] = True
        else:
            raise ValueError(f"unknown doc-run directive {part!r}")
    return options


def _shell_commands(body: list[str], console: bool) -> list[tuple[str, list[str]]]:
    """Return (command, quoted output lines) for each ``shimmy`` command of a shell block."""
    commands: list[tuple[str, list[str]]] = []
    pending = ""
    current: tuple[str, list[str]] | None = None
    for raw in body:
        line = raw.rstrip()
        is_prompt = line.startswith("$ ")
        if console and not is_prompt and not pending:
            if current is not None and line.strip():
                current[1].append(line)
            continue
        text = line[2:] if is_prompt else line
        if pending:
            text = pending + " " + text.strip()
        if text.endswith("\\"):
            pending = text[:-1].rstrip()
            continue
        pending = ""
        current = None
        if text.split(maxsplit=1)[:1] == ["shimmy"]:
            current = (text, [])
            commands.append(current)
    return commands


def document_blocks(path: Path) -> list[DocBlock]:
    """Return the runnable blocks of the Markdown document ``path`` in order."""
    lines = path.read_text().splitlines()
    blocks: list[DocBlock] = []
    i = 0
    while i < len(lines):
        match = FENCE.match(lines[i])
        if not match:
            i += 1
            continue
        language, start = match.group(1), i
        end = next(j for j in range(i + 1, len(lines)) if lines[j].startswith("```"))
        body = lines[start + 1 : end]
        options = _parse_directives(lines[start - 1] if start else "")
        found: list[DocBlock] = []
        if language in ("bash", "console", "sh", "shell"):
            for command, output in _shell_commands(body, console=language == "console"):
                found.append(DocBlock("command", command, start + 1, expected_output=output, **options))
        elif language == "python":
            found.append(DocBlock("python", "\n".join(body) + "\n", start + 1, **options))
        for old, _ in options["replacements"]:
            if not any(old in block.text for block in found):
                raise ValueError(f"{path.name} line {start + 1}: doc-run replace {old!r} matches nothing")
        blocks += found
        i = end + 1
    return blocks


def output_matches(expected: list[str], actual: str) -> str:
    """Return "" when every expected line occurs in ``actual`` in order, else what is missing.

    A line matches a line of the output that contains it; ``...`` in an expected line stands for any
    text (numbers that vary between runs are quoted as ``0.0...`` in the documents).
    """
    actual_lines = actual.splitlines()
    position = 0
    for wanted in expected:
        pattern = re.compile(".*".join(re.escape(part) for part in wanted.strip().split("...")))
        for k in range(position, len(actual_lines)):
            if pattern.search(actual_lines[k]):
                position = k + 1
                break
        else:
            return f"quoted output line {wanted.strip()!r} not found (in order) in the output"
    return ""
