"""The house rules that keep the rig honest, checked on the source itself: the production code imports only the
contract, the contract imports neither side, the rig's modules import each other without cycles, and no robot is
named in the rig's or the contract's code (a robot is data: its description, FMU folder, DBCs, mapping, sensors)."""
from __future__ import annotations

import ast
import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("harness", "buscontract", "contact")
ALLOWED = {"contact": {"contact", "buscontract"}, "buscontract": {"buscontract"},
           "harness": {"harness", "buscontract"}}


def modules(package: str) -> dict[str, Path]:
    out = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def imports(path: Path, module: str) -> set[str]:
    """Every project module a file imports, at module level or inside functions (absolute and relative), except
    under `if TYPE_CHECKING:`."""
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):       # type-checking imports are annotations, not dependencies
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            node.body = []
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return {name for name in found if name.split(".")[0] in PACKAGES}


@pytest.mark.parametrize("package", PACKAGES)
def test_each_package_imports_only_what_the_house_allows(package):
    for module, path in modules(package).items():
        for name in imports(path, module):
            assert name.split(".")[0] in ALLOWED[package], f"{module} imports {name}"


def test_the_rig_has_no_import_cycles():
    known = modules("harness")
    graph = {m: {n for n in imports(p, m) if n in known and n != m} for m, p in known.items()}
    # a package's __init__ importing its own submodules is how it registers plugins, not a cycle of concepts
    graph = {m: {n for n in deps if not (m != n and n.startswith(m + ".") and known[m].name == "__init__.py")}
             for m, deps in graph.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(module: str) -> None:
        state[module] = 1
        stack.append(module)
        for dependency in sorted(graph[module]):
            if state.get(dependency) == 1:
                cycle = stack[stack.index(dependency):] + [dependency]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if dependency not in state:
                visit(dependency)
        stack.pop()
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module)


def robot_names() -> set[str]:
    names = {"octarm", "arm"}                                   # the robots DESIGN.md announces
    for path in (ROOT / "fixtures" / "robots").glob("*.toml"):
        data = tomllib.loads(path.read_text())
        names |= {data["name"], data["fmu"].lower()}
    names |= {p.name for p in (ROOT / "fmus").iterdir() if (p / "model_config.h").is_file()}
    return names


def code_words(path: Path) -> list[tuple[int, str]]:
    """(line, text) of every identifier and string constant that is not a docstring."""
    tree = ast.parse(path.read_text())
    docstrings = {id(n.body[0].value) for n in ast.walk(tree)
                  if isinstance(n, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
                  and n.body and isinstance(n.body[0], ast.Expr) and isinstance(n.body[0].value, ast.Constant)}
    words = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
            words.append((node.lineno, node.value))
        elif isinstance(node, ast.Name):
            words.append((node.lineno, node.id))
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            words.append((node.lineno, node.name))
        elif isinstance(node, ast.Attribute):
            words.append((node.lineno, node.attr))
    return words


def robot_name_offences(paths, names: set[str]) -> list[str]:
    pattern = re.compile(r"(?<![a-z])(" + "|".join(sorted(names)) + r")(?![a-z])", re.IGNORECASE)
    return [f"{path}:{line}: {text!r}" for path in paths for line, text in code_words(path)
            if pattern.search(text.replace("_", " "))]


@pytest.mark.parametrize("package", ("harness", "buscontract"))
def test_no_robot_is_named_in_generic_code(package):
    offences = robot_name_offences(modules(package).values(), robot_names())
    assert not offences, "robot names in generic code:\n" + "\n".join(offences)


def test_the_name_check_flags_code_and_spares_docstrings(tmp_path):
    source = tmp_path / "sample.py"
    source.write_text('"""Works for the Tendril."""\nHALF_SPACES = {"tendril": 6}\n\n\ndef run_octarm():\n'
                      '    """The OctArm too."""\n    return "hold the arm" + armature\n')
    offences = robot_name_offences([source], {"tendril", "octarm", "arm"})
    assert sorted(o.split(":")[1] for o in offences) == ["2", "5", "7"]     # the literal, the name, "the arm"
