"""The package's layout rules that import-linter cannot see: names, not modules.

import-linter (``lint-imports``, run by ``.ci/run``; contracts in ``pyproject.toml``) checks that
each layer imports only the layers below it and that a private module is imported only from
inside its package. These tests add what it does not check: no module imports a private
*name* (``_x``) from another subpackage, every module's ``__all__`` names exist and no module
passes :data:`MAX_LINES`; and, for the tests, that no test module imports another (shared helpers
live in ``tests/helpers.py``).
Reference: the source itself, parsed with :mod:`ast`; no tolerance (a rule holds or it does not).
"""

import ast
import importlib
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
LAYERS = ("numerics", "model", "solve", "analyses", "workflows")


def _module_name(root: pathlib.Path, path: pathlib.Path) -> str:
    if path.is_relative_to(root / "gecko_jax"):
        parts = ("gecko_jax",) + path.relative_to(root / "gecko_jax").with_suffix("").parts
    else:
        parts = ("gecko_sweeps",) + path.relative_to(root / "sweeps").with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imported(root: pathlib.Path, path: pathlib.Path, node: ast.ImportFrom) -> str:
    """The absolute module a ``from ... import`` names."""
    if not node.level:
        return node.module or ""
    here = _module_name(root, path).split(".")
    if path.name != "__init__.py":
        here = here[:-1]
    base = here[: len(here) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _subpackage(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "gecko_jax" and len(parts) > 1 and parts[1] in LAYERS else parts[0]


def _private_name_imports(root: pathlib.Path = ROOT):
    files = sorted((root / "gecko_jax").rglob("*.py")) + sorted((root / "sweeps").rglob("*.py"))
    for path in files:
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.ImportFrom):
                continue
            source = _imported(root, path, node)
            if not source.startswith("gecko_jax"):
                continue
            for alias in node.names:
                private = alias.name.startswith("_") and not alias.name.startswith("__")
                if private and _subpackage(source) != _subpackage(_module_name(root, path)):
                    yield f"{path.relative_to(root)}:{node.lineno} imports {alias.name} from {source}"


def test_no_private_name_crosses_a_subpackage():
    assert list(_private_name_imports()) == []


def test_the_rule_sees_a_crossing(tmp_path):
    """The scan is not vacuous: a private name imported across subpackages is reported, one
    imported inside its own subpackage is not."""
    (tmp_path / "sweeps").mkdir()
    (tmp_path / "gecko_jax" / "model").mkdir(parents=True)
    (tmp_path / "gecko_jax" / "solve").mkdir()
    (tmp_path / "gecko_jax" / "model" / "probe.py").write_text("from ..solve._form import _mask\n")
    (tmp_path / "gecko_jax" / "solve" / "probe.py").write_text("from ._form import _mask\n")
    (tmp_path / "sweeps" / "probe.py").write_text("from gecko_jax.model.scene import _arr\n")
    assert sorted(_private_name_imports(tmp_path)) == [
        "gecko_jax/model/probe.py:1 imports _mask from gecko_jax.solve._form",
        "sweeps/probe.py:1 imports _arr from gecko_jax.model.scene",
    ]


#: Issue 41's bound on a module of the package or of the experiments: one concept a module.
MAX_LINES = 600


def _long_modules(root: pathlib.Path = ROOT, limit: int = MAX_LINES):
    files = sorted((root / "gecko_jax").rglob("*.py")) + sorted((root / "sweeps").rglob("*.py"))
    for path in files:
        n = len(path.read_text().splitlines())
        if n > limit:
            yield f"{path.relative_to(root)}: {n} lines"


def test_no_module_passes_the_line_bound():
    assert list(_long_modules()) == []


def test_the_line_bound_sees_a_long_module(tmp_path):
    """The count is not vacuous: a module one line over the bound is reported, one at it is not."""
    (tmp_path / "sweeps").mkdir()
    (tmp_path / "gecko_jax" / "model").mkdir(parents=True)
    (tmp_path / "gecko_jax" / "model" / "long.py").write_text("x = 1\n" * (MAX_LINES + 1))
    (tmp_path / "sweeps" / "at.py").write_text("x = 1\n" * MAX_LINES)
    assert list(_long_modules(tmp_path)) == [f"gecko_jax/model/long.py: {MAX_LINES + 1} lines"]


def _test_module_imports(tests: pathlib.Path = ROOT / "tests"):
    """Every import, at any depth, in a ``test_*.py`` of another module of ``tests``: the shared
    helpers live in ``helpers`` (with ``conftest``, the only modules a test module may import)."""
    local = {path.stem for path in tests.glob("*.py")} - {"helpers", "conftest"}
    for path in sorted(tests.glob("test_*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or alias.name for alias in node.names] if node.level else [node.module or ""]
            else:
                continue
            for name in names:
                if name.split(".")[0] in local:
                    yield f"{path.name}:{node.lineno} imports {name}"


def test_no_test_module_imports_another():
    assert list(_test_module_imports()) == []


def test_the_rule_sees_a_test_module_import(tmp_path):
    """The scan is not vacuous: a test module imported at the top, inside a function or relatively,
    and a second helper module, are reported; ``helpers``, ``conftest`` and installed packages are not."""
    (tmp_path / "conftest.py").write_text("")
    (tmp_path / "helpers.py").write_text("CONFIGS = 'configs'\n")
    (tmp_path / "problems.py").write_text("")
    (tmp_path / "test_a.py").write_text("import numpy\nfrom helpers import CONFIGS\nfrom test_b import _cfg\n")
    (tmp_path / "test_b.py").write_text("def test_b():\n    import test_a.sub\n    from . import test_c\n")
    (tmp_path / "test_c.py").write_text("import conftest\nfrom problems import random_cases\n")
    assert sorted(_test_module_imports(tmp_path)) == [
        "test_a.py:3 imports test_b",
        "test_b.py:2 imports test_a.sub",
        "test_b.py:3 imports test_c",
        "test_c.py:2 imports problems",
    ]


MODULES = sorted(
    ".".join(("gecko_jax",) + p.relative_to(ROOT / "gecko_jax").with_suffix("").parts).removesuffix(".__init__")
    for p in (ROOT / "gecko_jax").rglob("*.py")
)


@pytest.mark.parametrize("name", MODULES)
def test_every_public_name_of_a_module_exists(name):
    module = importlib.import_module(name)
    missing = [n for n in getattr(module, "__all__", ()) if not hasattr(module, n)]
    assert missing == []
