"""House rules that a glance at the tree should confirm: small modules, docs that stay inside the repo."""

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_MODULE_LINES = 400


def test_no_module_over_400_lines():
    long = {str(p.relative_to(ROOT)): n for p in (ROOT / "grasplook").rglob("*.py")
            if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES}
    assert not long, f"split these modules (one concern each, at most {MAX_MODULE_LINES} lines): {long}"


def test_no_reference_to_a_document_outside_the_repository():
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    text_files = [f for f in tracked if f.endswith((".py", ".md", ".toml", ".cs", ".js", ".html"))
                  and "vendor/" not in f and (ROOT / f).is_file()]
    offenders = [f for f in text_files if "CONTRACT.md" in (ROOT / f).read_text(errors="replace")
                 and f != "tests/test_layout.py"]
    assert not offenders, f"the contract is docs/protocol.md; these still point elsewhere: {offenders}"


def _package_imports() -> dict[str, set[str]]:
    """Module → the grasplook modules it imports, counting every import statement: at the top,
    under ``if TYPE_CHECKING:``, and inside functions (a lazy import is still a dependency)."""
    import ast

    modules = {}
    for path in (ROOT / "grasplook").rglob("*.py"):
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        modules[name.removesuffix(".__init__")] = path

    def resolve(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("grasplook"):
                targets = [resolve(f"{node.module}.{a.name}") or resolve(node.module) for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [resolve(a.name) for a in node.names if a.name.startswith("grasplook")]
            else:
                continue
            graph[module] |= {t for t in targets if t and t != module and not module.startswith(t + ".")}
    return graph


def test_no_import_cycle_between_modules():
    graph = _package_imports()
    cycles = []
    for start in graph:  # a path back to `start` through its imports is a cycle
        seen, todo = set(), list(graph[start])
        while todo:
            module = todo.pop()
            if module == start:
                cycles.append(start)
                break
            if module not in seen:
                seen.add(module)
                todo.extend(graph[module])
    assert not cycles, f"modules on an import cycle (give one side a Protocol or move the shared part): {cycles}"
