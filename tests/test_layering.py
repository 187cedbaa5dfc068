"""The layering of DESIGN §2, read from the source: ``topology`` ← ``world`` ← ``env`` ←
``baselines``/``training`` ← ``evaluation``, and ``swarm_env`` never imports torch or SB3.

Every ``import`` / ``from ... import`` statement of a package (at any depth, lazy ones inside
functions included) is checked against the packages it may not reach.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

FORBIDDEN: dict[str, tuple[str, ...]] = {
    "swarm_env/topology": (
        "swarm_env.world", "swarm_env.env", "swarm_env.registry", "baselines", "training",
        "evaluation", "torch", "stable_baselines3", "sb3_contrib",
    ),
    "swarm_env/world": (
        "swarm_env.env", "swarm_env.registry", "baselines", "training", "evaluation", "torch",
        "stable_baselines3", "sb3_contrib",
    ),
    "swarm_env": (
        "baselines", "training", "evaluation", "integrations", "torch", "stable_baselines3",
        "sb3_contrib", "ray",
    ),
    "baselines": (
        "training", "evaluation", "integrations", "torch", "stable_baselines3", "sb3_contrib",
    ),
    "training": ("baselines", "evaluation", "integrations"),
    "evaluation": ("integrations",),
    # Adapters sit on the env's public API; none depends on the project's upper layers.
    "integrations": ("baselines", "training", "evaluation"),
}  # fmt: skip


def imported_modules(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
    return out


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_layer_imports_one_above_it(package):
    files = sorted((ROOT / package).rglob("*.py"))
    assert files, package
    bad = []
    for f in files:
        for line, mod in imported_modules(f):
            if any(mod == p or mod.startswith(p + ".") for p in FORBIDDEN[package]):
                bad.append(f"{f.relative_to(ROOT)}:{line} imports {mod}")
    assert not bad, "\n".join(bad)


def test_the_checker_sees_lazy_imports(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def g():\n    import torch\n    from baselines.line import LinePolicy\n")
    assert imported_modules(f) == [(2, "torch"), (3, "baselines.line")]
