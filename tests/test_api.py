"""The public names: every one in ``boresight.api.__all__`` exists, and every import the
README shows resolves (a renamed or moved function breaks these, not a user's script)."""

import ast
import re
from pathlib import Path

import boresight.api as api

README = Path(__file__).resolve().parents[1] / "README.md"


def test_every_public_name_exists_once():
    assert len(api.__all__) == len(set(api.__all__))
    assert [name for name in api.__all__ if not hasattr(api, name)] == []
    # The four halves are there: catalog, frames, solve and telemetry.
    for name in ("load_catalog", "detect_stars", "simulate_frame", "solve_lost_in_space",
                 "SolveSettings", "screen_columns", "screen_frame", "Check", "quaternion_norm"):
        assert name in api.__all__, name


def test_the_readmes_python_imports_resolve():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    # The blocks are sketches (``{name: array, ...}``): only their import statements parse.
    statements = [s for block in blocks
                  for s in re.findall(r"^from boresight[\w.]* import (?:\([^)]*\)|.*)$", block,
                                      flags=re.M)]
    imports = []
    for statement in statements:
        node = ast.parse(statement).body[0]
        imports.append((node.module, [alias.name for alias in node.names]))
    assert len(imports) >= 4
    for module, names in imports:
        namespace = {}
        exec(f"from {module} import {', '.join(names)}", namespace)  # noqa: S102
        assert all(name in namespace for name in names), (module, names)
    # The README shows the public module, not the internal ones.
    assert {module for module, _ in imports} == {"boresight.api"}
