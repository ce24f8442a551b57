"""Markdown pages (the README and docs/) as the tests read them: fenced blocks, sections,
``--8<--`` snippets resolved, python blocks run, ``ilc-pin`` commands run through
``ilc_pin.cli.main``.

A tutorial's test (``tests/test_tutorial_<name>.py`` for ``docs/tutorials/<name>.md``) opens its
page with :class:`Page`, runs its python blocks with :meth:`Page.run_python` and its commands with
:func:`run_commands` in a scratch :func:`checkout`, and compares what they print with the output
blocks the page shows (:meth:`Page.output_after`).
"""

from __future__ import annotations

import builtins
import io
import re
import shlex
from pathlib import Path

from conftest import ROOT

PLACEHOLDER = "/path/to/ilc_pin"  # the pages' stand-in for the directory a command runs in
SNIPPET = re.compile(r'^--8<-- "([^":]+)(?::([\w-]+))?"$', re.MULTILINE)


def resolve_snippets(text: str, base: Path = ROOT) -> str:
    """``--8<-- "FILE:NAME"`` lines replaced as pymdownx.snippets does (``base_path: ["."]``): by the
    lines between ``--8<-- [start:NAME]`` and ``--8<-- [end:NAME]`` of FILE, or all of FILE."""

    def include(m: re.Match) -> str:
        source = (base / m.group(1)).read_text()
        if m.group(2) is None:
            return source.rstrip("\n")
        name = re.escape(m.group(2))
        found = re.search(
            rf"--8<-- \[start:{name}\].*?\n(.*?)^[^\n]*--8<-- \[end:{name}\]", source, re.S | re.M
        )
        assert found, f"no snippet {m.group(2)!r} in {m.group(1)}"
        return found.group(1).rstrip("\n")

    return SNIPPET.sub(include, text)


class Page:
    """One markdown file of the repository, snippets resolved."""

    def __init__(self, path: str | Path):
        self.path = ROOT / path
        self.name = str(path)
        self.text = resolve_snippets(self.path.read_text())

    # ------------------------------------------------------------------ structure
    def blocks(self, lang: str) -> list[tuple[int, str]]:
        """``(line number, code)`` of every fenced block of ``lang`` ('' = no language), dedented."""
        out = []
        for m in re.finditer(r"^( *)```(\w*)\n(.*?)^\1```$", self.text, re.MULTILINE | re.DOTALL):
            if m.group(2) == lang:
                indent = len(m.group(1))
                code = "".join(line[indent:] + "\n" for line in m.group(3).splitlines())
                out.append((self.text[: m.start()].count("\n") + 1, code))
        return out

    def section(self, title: str, level: int = 2) -> str:
        """The text under the heading ``title`` up to the next heading of that level or above."""
        marks = "#" * level
        heading = f"\n{marks} {title}\n"
        start = self.text.index(heading)
        following = re.compile(rf"^#{{1,{level}}} ", re.MULTILINE).search(self.text, start + len(heading))
        return self.text[start : following.start() if following else None]

    def flat(self, title: str | None = None, level: int = 2) -> str:
        """The page's (or a section's) text with every run of whitespace made one space."""
        return " ".join((self.text if title is None else self.section(title, level)).split())

    def table(self, header_start: str) -> list[dict[str, str]]:
        """The rows of the table whose header row starts with ``header_start``, by column name
        (cells stripped of spaces and back-quotes; ``\\|`` is a cell's ``|``)."""
        start = self.text.index(header_start)
        lines = self.text[start:].split("\n\n")[0].splitlines()

        def cells(line: str) -> list[str]:
            return [
                c.strip().strip("`").replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]
            ]

        header = cells(lines[0])
        return [dict(zip(header, cells(line), strict=True)) for line in lines[2:]]

    # ------------------------------------------------------------------ python blocks
    def python_block(self, marker: str) -> tuple[int, str]:
        """The one python block containing ``marker``."""
        found = [b for b in self.blocks("python") if marker in b[1]]
        assert len(found) == 1, f"{self.name}: {len(found)} python blocks contain {marker!r}"
        return found[0]

    def run_python(self, *markers: str) -> tuple[dict, list[str]]:
        """Run the python blocks containing ``markers``, in that order, in one fresh namespace (a
        block continues the names of those before it); what the last one printed."""
        printed: list[str] = []

        def record(*args, **kwargs):
            buffer = io.StringIO()
            builtins.print(*args, **{**kwargs, "file": buffer})
            printed.append(buffer.getvalue().rstrip("\n"))

        namespace: dict = {"__name__": "docs", "print": record}
        for marker in markers:
            del printed[:]  # only the last block's prints are its own
            line, code = self.python_block(marker)
            exec(compile(code, f"{self.name}, block at line {line}", "exec"), namespace)  # noqa: S102
        return namespace, printed

    def print_comments(self, marker: str) -> list[str]:
        """The comments after the block's ``print(...)`` calls: what the page says they print."""
        return re.findall(r"^print\(.*\)  # (.*)$", self.python_block(marker)[1], re.MULTILINE)

    # ------------------------------------------------------------------ bash blocks
    def commands(self) -> list[str]:
        """Every command of the ```bash blocks, continuation lines joined, comments dropped."""
        commands = []
        for _, code in self.blocks("bash"):
            for command in code.replace("\\\n", " ").splitlines():
                command = re.sub(r"\s+#.*$", "", command).strip()
                if command:
                    commands.append(" ".join(command.split()))
        return commands

    def command(self, prefix: str) -> str:
        """The one command starting with ``prefix``."""
        found = [c for c in self.commands() if c.startswith(prefix)]
        assert len(found) == 1, f"{self.name}: {len(found)} commands start with {prefix!r}"
        return found[0]

    def output_after(self, command: str) -> str:
        """The output the page shows for ``command``: the first no-language block after its own."""
        (start,) = [
            line
            for line, code in self.blocks("bash")
            if command in " ".join(code.replace("\\\n", " ").split())
        ]
        return min(block for block in self.blocks("") if block[0] > start)[1]


def cli(command: str, capsys) -> tuple[int, str]:
    """Run an ``ilc-pin ...`` command line through ``main``; its exit code and stdout."""
    from ilc_pin.cli import main

    words = shlex.split(command)
    assert words[0] == "ilc-pin", command
    code = main(words[1:])
    return code, capsys.readouterr().out


def run_commands(page: Page, capsys, *, not_run: dict[str, str] | None = None, codes=None):
    """Run every ``ilc-pin`` command of ``page`` in page order (in the current directory, e.g. a
    :func:`checkout`), except those starting with a key of ``not_run`` (prefix -> why not); each
    must exit 0 unless ``codes`` maps a prefix of it to another code. Every command that is not
    ``ilc-pin`` must be in ``not_run``. Returns ``{command: stdout}``."""
    not_run, codes = not_run or {}, codes or {}
    outputs = {}
    for command in page.commands():
        if any(command.startswith(prefix) for prefix in not_run):
            continue
        assert command.startswith("ilc-pin "), f"{page.name}: neither run nor listed as not run: {command}"
        code, out = cli(command, capsys)
        want = next((c for prefix, c in codes.items() if command.startswith(prefix)), 0)
        assert code == want, f"{command}: exit {code}, the page expects {want}\n{out}"
        outputs[command] = out
    return outputs


def in_order(shown: str, out: str) -> bool:
    """Every line of ``shown`` is a line of ``out``, in the same order."""
    lines = iter(out.splitlines())
    return all(any(line == got for got in lines) for line in shown.splitlines())


def options(command: str) -> set[str]:
    """The option strings of ``ilc-pin COMMAND`` (without ``-h``/``--help``), from the parser."""
    from ilc_pin.cli import build_parser

    parser = build_parser()
    (sub,) = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"]
    return {o for a in sub.choices[command]._actions for o in a.option_strings} - {"-h", "--help"}


def commands() -> list[str]:
    """Every ``ilc-pin`` sub-command, in the parser's order."""
    from ilc_pin.cli import build_parser

    (sub,) = [a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction"]
    return list(sub.choices)
