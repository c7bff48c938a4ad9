"""The documentation says what the code does: the README's first commands are the ones CI runs,
every `navsvc ...` command it writes parses, and docs/benchmarks.md is what the benches' JSON
render (docs/tables.py), never a hand-edited table."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from navsvc.cli import _parser

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _steps(command: str) -> list[list[str]]:
    """A shell line of ``a && b && c`` as its commands, each split into words, pip's -q aside."""
    return [[w for w in shlex.split(part) if w != "-q"] for part in command.split("&&")]


def _first_blocks(n: int) -> list[str]:
    return re.findall(r"```sh\n(.*?)\n```", README, re.S)[:n]


def test_the_first_command_installs_and_runs_the_main_job_with_no_flags():
    install_and_run = _steps(_first_blocks(1)[0])
    assert install_and_run == [["python3", "-m", "venv", ".venv"], [".", ".venv/bin/activate"],
                               ["pip", "install", "-e", "."], ["navsvc", "run"]]


def test_the_second_command_is_the_one_ci_runs():
    readme = _steps(_first_blocks(2)[1])
    ci = [[w for w in shlex.split(line) if w != "-q"] for line in (ROOT / ".ci" / "run").read_text().splitlines()
          if line.strip() and not line.startswith("#") and not line.startswith(("set ", "cd "))]
    assert readme == ci
    assert readme[-1][:3] == ["python", "-m", "pytest"]


def _documented_commands() -> list[str]:
    """Every `navsvc ...` in an inline code span or a shell block of the README."""
    spans = re.findall(r"`(navsvc [^`]+)`", README)
    for block in re.findall(r"```sh\n(.*?)\n```", README, re.S):
        spans += [line.strip() for part in block.splitlines() for line in part.split("&&")
                  if line.strip().startswith("navsvc ")]
    return sorted({re.sub(r"\s+#.*$", "", s).strip() for s in spans})


def _subparser(words: list[str]):
    """The parser of ``navsvc WORDS[0]``, and the words after the command's name."""
    commands = next(a.choices for a in _parser()._actions if isinstance(a.choices, dict) and "run" in a.choices)
    assert words[0] in commands, f"navsvc has no command {words[0]!r}"
    return commands[words[0]], words[1:]


@pytest.mark.parametrize("command", _documented_commands())
def test_every_documented_command_parses(command):
    """A whole command parses as it is written; a command named in a sentence (`navsvc replay`,
    `navsvc sim --from`) names a command and flags that exist."""
    words = shlex.split(command)[1:]
    try:
        _parser().parse_args(words)
        return
    except SystemExit:  # argparse's way of refusing it: a bare mention, or a command that does not exist
        pass
    assert words, command
    parser, rest = _subparser(words)
    if parser.prog == "navsvc bench" and rest and not rest[0].startswith("-"):
        benches = next(a.choices for a in parser._actions if a.dest == "which")
        assert rest[0] in benches, f"navsvc has no bench {rest[0]!r}"
        rest = rest[1:]
    flags = parser._option_string_actions
    assert all(w.startswith("-") and w in flags for w in rest), \
        f"README documents `{command}`, which navsvc does not take"


def test_the_readme_stays_a_manual():
    assert len(README.splitlines()) <= 520
    assert not re.search(r"\b20\d\d-\d\d-\d\d\b", README), "dated entries belong in CHANGELOG.md"


def test_benchmarks_md_is_what_the_bench_json_renders():
    done = subprocess.run([sys.executable, str(ROOT / "docs" / "tables.py"), "--check"], capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr
