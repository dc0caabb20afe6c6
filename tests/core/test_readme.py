"""The README stays true: its Python example runs, its quickstart is two commands, its CLI table names real commands."""

from __future__ import annotations

import os
import re
from pathlib import Path

from sysid.cli import COMMANDS

README = Path(__file__).resolve().parents[2] / "README.md"


def test_python_example_runs(tmp_path):
    code = re.search(r"```python\n(.*?)```", README.read_text(), re.S).group(1)
    cwd = os.getcwd()
    os.chdir(tmp_path)  # the example saves a model file in the working folder
    try:
        exec(compile(code, "README.md", "exec"), {"__name__": "readme"})  # noqa: S102
    finally:
        os.chdir(cwd)
    assert (tmp_path / "vcc.json").is_file()


def test_quickstart_is_two_command_lines():
    text = README.read_text()
    block = re.search(r"## Quickstart\n+```bash\n(.*?)```", text, re.S).group(1)
    lines = [ln for ln in block.splitlines() if ln.strip() and not ln.strip().startswith("#")]
    assert len(lines) == 2
    assert "sysid run" in lines[0] and "pytest" in lines[1]


def test_cli_table_names_existing_commands():
    named = set(re.findall(r"^\| `sysid (\w+)", README.read_text(), re.M))
    assert named and named <= set(COMMANDS)
    assert {"run", "identify", "reduce", "estimate", "validate", "view"} <= named


def test_every_local_link_and_named_path_exists():
    """Markdown links into the repository, and the repository paths the README names in backticks."""
    text = README.read_text()
    links = re.findall(r"\]\(((?!https?:)[^)]+)\)", text)
    paths = re.findall(r"`((?:docs|datasets|tests|bench|tools|sysid|plants|reduction|estimators)/[\w./-]+)`", text)
    missing = [p for p in links + paths if not (README.parent / p.rstrip("/")).exists() and "*" not in p]
    assert links and paths and not missing, missing
