"""Every ```python and ```bash block of README.md runs as written, on its own.

Each block runs in a fresh interpreter (python) or ``bash -e`` (bash), with a temporary folder
as its working directory and this interpreter's folder first on PATH, so that ``python`` and
``prosthand`` are the ones under test. A block preceded by the line
``<!-- readme-test: skip (reason) -->`` is reported as skipped with its reason: the install
commands at the top (they create ``.venv``), the benchmarks and the development commands.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"
RUNNERS = {"python": [sys.executable], "bash": ["bash", "-e"]}
FENCE = re.compile(r"^```(\w*)\s*$")
SKIP = re.compile(r"^<!--\s*readme-test:\s*skip\s*\((?P<reason>.+)\)\s*-->\s*$")
TIMEOUT_S = 300  # per block: a guard against a hang, far above any block's few seconds


@dataclass(frozen=True)
class Block:
    """One fenced block: its language, its code, the README line of its first code line."""

    language: str
    code: str
    line: int
    skip_reason: str | None

    @property
    def first_line(self) -> str:
        return next((x for x in self.code.splitlines() if x.strip()), "")


def readme_blocks(text: str) -> list[Block]:
    """The fenced blocks of `text`, in order (every language; closing fences are bare ```)."""
    lines = text.splitlines()
    blocks, i = [], 0
    while i < len(lines):
        match = FENCE.match(lines[i])
        if not match:
            i += 1
            continue
        end = next((j for j in range(i + 1, len(lines)) if lines[j].rstrip() == "```"), None)
        if end is None:
            raise AssertionError(f"README.md line {i + 1}: the fence is never closed")
        skip = SKIP.match(lines[i - 1]) if i > 0 else None
        blocks.append(Block(match.group(1), "\n".join(lines[i + 1:end]) + "\n", i + 2,
                            skip.group("reason") if skip else None))
        i = end + 1
    return blocks


BLOCKS = [b for b in readme_blocks(README.read_text(encoding="utf-8")) if b.language in RUNNERS]


def test_readme_blocks_are_found_and_the_installs_are_not_run():
    """The extraction sees runnable blocks of both languages; nothing that creates .venv is run."""
    runnable = [b for b in BLOCKS if b.skip_reason is None]
    assert {b.language for b in runnable} == {"python", "bash"}
    assert len(runnable) >= 8, [b.line for b in runnable]
    for block in runnable:
        assert "venv" not in block.code and "pip install" not in block.code, block.line
    first = BLOCKS[0]
    assert first.code.startswith("python3 -m venv .venv") and first.skip_reason, "the install block must be skipped"


def test_a_skip_marker_needs_the_line_right_before_the_fence():
    text = "x\n<!-- readme-test: skip (slow) -->\n```bash\necho 1\n```\n\n```python\nprint(2)\n```\n"
    first, second = readme_blocks(text)
    assert (first.language, first.line, first.skip_reason, first.code) == ("bash", 4, "slow", "echo 1\n")
    assert (second.language, second.line, second.skip_reason) == ("python", 8, None)
    with pytest.raises(AssertionError, match="line 2: the fence is never closed"):
        readme_blocks("x\n```bash\necho 1\n")


@pytest.mark.parametrize("block", BLOCKS, ids=[f"line{b.line}-{b.language}" for b in BLOCKS])
def test_readme_block_runs(block: Block, tmp_path: Path):
    where = f"README.md line {block.line} ({block.language} block `{block.first_line}`)"
    if block.skip_reason is not None:
        pytest.skip(f"{where}: {block.skip_reason}")
    script = tmp_path / f"readme_block.{'py' if block.language == 'python' else 'sh'}"
    script.write_text(block.code, encoding="utf-8")
    env = dict(os.environ, PATH=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")]))
    # its own session, so that a timeout ends the commands a shell block started, not only the shell
    with subprocess.Popen([*RUNNERS[block.language], script.name], cwd=tmp_path, env=env, text=True,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True) as process:
        try:
            stdout, stderr = process.communicate(timeout=TIMEOUT_S)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
            pytest.fail(f"{where}: still running after {TIMEOUT_S} s")
    if process.returncode != 0:
        pytest.fail(f"{where} failed with exit status {process.returncode}:\n{stderr[-4000:]}"
                    f"\n(last of its stdout:)\n{stdout[-1000:]}")
