"""The code's layout is a map of the method: packages import only downward, no module imports itself back
through others, the method's strings are read in one place, and files and functions stay small."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "gisd"
LAYERS = ["groups", "nn", "envs", "agents", ("runs", "training"), "evaluation", ("downstream", "sweep"), "commands"]
"""Bottom to top: a package may import its own layer and the ones below it."""
RANK = {name: i for i, layer in enumerate(LAYERS) for name in (layer if isinstance(layer, tuple) else (layer,))}
MAX_FILE_LINES = 420
"""About 400: a file may run a few lines over rather than split a class from the functions it needs."""
MAX_FUNCTION_LINES = 60
"""Lines of a function, its signature included and its docstring left out."""
LONG_FUNCTION_MARK = "long:"
"""A function may exceed MAX_FUNCTION_LINES where a comment `# long: <why>` on its first body line says why."""


def module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def runtime_nodes(tree: ast.AST):
    """Every node that can run: all of them but the bodies of `if TYPE_CHECKING:` (imports for annotations)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        yield node
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and isinstance(child.test, ast.Name) and child.test.id == "TYPE_CHECKING":
                stack.extend(child.orelse)
            else:
                stack.append(child)


def imported(path: Path, name: str, known: dict[str, Path]) -> list[tuple[str, int]]:
    """The project modules a module imports, at any level of its code, with their line numbers."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = []
    for node in runtime_nodes(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            candidates = [f"{target}.{a.name}" for a in node.names] + [target]
        elif isinstance(node, ast.Import):
            candidates = [a.name for a in node.names]
        else:
            continue
        for c in candidates:
            # the longest project module that the import names (`from gisd.envs import make` is gisd.envs)
            while c and c not in known:
                c = c.rpartition(".")[0]
            if c and c != name:
                out.append((c, node.lineno))
                break
    return out


def import_graph() -> dict[str, set[str]]:
    known = modules()
    return {name: {t for t, _ in imported(path, name, known)} for name, path in known.items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def layer_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in RANK else None


def test_packages_import_only_downward():
    known = modules()
    upward = []
    for name, path in known.items():
        mine = layer_of(name)
        if mine is None:
            continue
        for target, line in imported(path, name, known):
            theirs = layer_of(target)
            if theirs is not None and RANK[theirs] > RANK[mine]:
                upward.append(f"{path.relative_to(SRC)}:{line} imports {target} ({mine} -> {theirs})")
            if theirs is None and target != "gisd.errors":
                upward.append(f"{path.relative_to(SRC)}:{line} imports {target}, outside the layers")
    assert not upward, "imports above their layer:\n" + "\n".join(upward)


def test_no_import_cycles():
    found = cycles(import_graph())
    assert not found, "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


def test_the_checks_can_fail():
    """The graph checks see a cycle and an upward import when there is one."""
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
    assert RANK["training"] < RANK["evaluation"] and RANK["runs"] == RANK["training"]
    known = modules()
    # a real downward import is seen, with its line
    seen = dict(imported(known["gisd.training.trainer"], "gisd.training.trainer", known))
    assert "gisd.agents.methods" in seen and seen["gisd.agents.methods"] > 1


# the method's strings: `algo` and `policy` are read by gisd.agents.methods (and parsed by the CLI)
METHOD_HOMES = {"gisd/agents/methods.py", "gisd/cli.py"}
METHOD_COMPARISON = re.compile(
    r"""(\b(algo|policy)s?\b(\[[^]]*\])?\s*(==|!=|\bin\b|\bnot in\b))"""
    r"""|((==|!=)\s*["'](metra|gisd)["'])"""
    r"""|(["'](metra|gisd)["']\s*(==|!=))"""
    r"""|(\bin\s*\(\s*["'](equivariant|partial|plain)["'])"""
)


def method_comparisons(text: str) -> list[int]:
    found = []
    for i, line in enumerate(text.splitlines(), 1):
        code = line.split("#")[0]
        m = METHOD_COMPARISON.search(code)
        if m and not (m.group(4) == "in" and re.search(r"\bfor\b", code)):  # `for algo in …` iterates
            found.append(i)
    return found


def test_no_method_strings_outside_their_home():
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = str(path.relative_to(SRC))
        if rel in METHOD_HOMES:
            continue
        for i in method_comparisons(path.read_text()):
            line = _line(path, i)
            if "add_argument" not in line:  # the CLI parser's choices name the methods
                found.append(f"{rel}:{i}: {line.strip()}")
    assert not found, "method strings compared outside gisd.agents.methods:\n" + "\n".join(found)


def _line(path: Path, i: int) -> str:
    return path.read_text().splitlines()[i - 1]


@pytest.mark.parametrize(
    "line",
    [
        'if cfg.algo == "gisd":',
        "if config.policy in POLICIES:",
        'x = policy != "plain"',
        'metra = [m for m in algos if algos[m] == "metra"]',
        'symmetric = policy in ("equivariant", "partial")',
        'if "metra" == name:',
    ],
)
def test_the_method_string_check_sees_a_comparison(line):
    assert method_comparisons(line) == [1]


@pytest.mark.parametrize(
    "line", ['cfg = Config(algo="gisd")', "for algo in algos:", "method = method_of(cfg)", 'if high_level == "plain":']
)
def test_the_method_string_check_passes_other_code(line):
    assert method_comparisons(line) == []


def long_functions(path: Path) -> list[str]:
    lines = path.read_text().splitlines()
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            length = node.end_lineno - node.lineno + 1
            doc = node.body[0] if node.body else None
            if isinstance(doc, ast.Expr) and isinstance(doc.value, ast.Constant) and isinstance(doc.value.value, str):
                length -= doc.end_lineno - doc.lineno + 1  # the docstring documents; it is not code to read
            first = lines[node.body[0].lineno - 1] if node.body else ""
            marked = any(LONG_FUNCTION_MARK in lines[i] for i in range(node.lineno - 1, node.body[0].lineno))
            if length > MAX_FUNCTION_LINES and not marked and f"# {LONG_FUNCTION_MARK}" not in first:
                out.append(f"{path.relative_to(SRC)}:{node.lineno} {node.name} ({length} lines)")
    return out


def test_source_files_are_small():
    big = [
        f"{p.relative_to(SRC)} ({n} lines)"
        for p in sorted(PACKAGE.rglob("*.py"))
        if (n := len(p.read_text().splitlines())) > MAX_FILE_LINES
    ]
    assert not big, f"files over {MAX_FILE_LINES} lines: " + ", ".join(big)


def test_functions_are_short():
    long = [f for p in sorted(PACKAGE.rglob("*.py")) for f in long_functions(p)]
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines without a `# {LONG_FUNCTION_MARK} why` comment:\n" + (
        "\n".join(long)
    )


def test_the_function_check_counts_lines(tmp_path):
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    (tmp_path / "gisd").mkdir()
    path = tmp_path / "gisd" / "m.py"
    doc = '    """' + "\n" * 30 + '    """'
    path.write_text(
        f"def f():\n{body}\n\n\ndef g():\n    # {LONG_FUNCTION_MARK} a table\n{body}\n\n\ndef h():\n{doc}\n{body[:-10]}\n"
    )
    global SRC
    old, SRC = SRC, tmp_path
    try:
        assert [s.split()[1] for s in long_functions(path)] == ["f"]
    finally:
        SRC = old
