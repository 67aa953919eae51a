"""The ten-line agent of the READMEs runs, against the real server."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

from conftest import REPO, Server

HERE = Path(__file__).resolve().parents[1]
MARK = "<!-- ten-line agent -->"


def agent_block(readme: Path) -> str:
    text = readme.read_text()
    m = re.search(re.escape(MARK) + r"\s*```python\n(.*?)```", text, re.S)
    assert m, f"{readme} has no {MARK} python block"
    return m.group(1)


def test_the_ten_line_agent_plays(gym_server: Server) -> None:
    code = agent_block(HERE / "README.md")
    assert len([line for line in code.splitlines() if line.strip()]) <= 10
    assert "http://127.0.0.1:8080" in code
    namespace: dict[str, Any] = {}
    exec(compile(code.replace("http://127.0.0.1:8080", gym_server.url), "README.md", "exec"), namespace)
    returns = namespace["returns"]
    assert len(returns) == 200 and set(returns) <= {0.0, 1.0}
    # The agent's exact expected return is 0.1972 (examples/python/play_gymnasium.py).
    assert 0.05 < sum(returns) / len(returns) < 0.4


def test_the_top_level_readme_shows_the_same_agent() -> None:
    top = REPO / "README.md"
    if not (top.is_file() and (REPO / "python" / "tests").is_dir()):
        pytest.skip("not in a checkout of the repository")
    assert agent_block(top) == agent_block(HERE / "README.md")
