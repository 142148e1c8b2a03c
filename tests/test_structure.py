"""The packages depend one way: no import cycle anywhere in highfid, dataset, surrogate
and pipelines, counting the imports inside functions too (issue 14)."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("highfid", "dataset", "surrogate", "pipelines")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path, name: str, files) -> set[str]:
    """What ``path`` imports (absolute or relative, at any depth of the file): for
    ``from M import x`` the module M.x when it is one, else M."""
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            for a in node.names:
                out.add(f"{mod}.{a.name}" if f"{mod}.{a.name}" in files else mod)
    return out


def graph() -> dict[str, set[str]]:
    files = {module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    g = {}
    for name, path in files.items():
        deps = set()
        for mod in imports_of(path, name, files):
            while mod and mod not in files:
                mod = mod.rpartition(".")[0]
            if mod and mod != name and mod.split(".")[0] in PACKAGES:
                deps.add(mod)
        g[name] = deps
    return g


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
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

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_in_the_four_packages():
    found = cycles(graph())
    assert found == [], "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


def test_packages_depend_one_way():
    """highfid imports none of the others; dataset and surrogate only highfid; pipelines
    any (the layers of STYLE.md)."""
    allowed = {"highfid": {"highfid"}, "dataset": {"dataset", "highfid"},
               "surrogate": {"surrogate", "highfid"}, "pipelines": set(PACKAGES)}
    bad = [(m, d) for m, deps in graph().items() for d in deps
           if d.split(".")[0] not in allowed[m.split(".")[0]]]
    assert bad == []


PIPELINE_FLOORS = ("reports", "tracking", "jobs", "design", "explorer", "cli")
"""The floors of ``pipelines/``, lowest first (issue 39; README "Layout"): a module imports
from its own floor or the ones below, never above. reports: tables and figures of numbers
handed to them; tracking: where runs and models are kept (MLflow, a model directory's
files); jobs: generate, train, evaluate, report and what each logs; design: the design-space
answers on those models; explorer: the web page on them; cli: the command line over all."""


def floor(module: str) -> int | None:
    """The floor of a module of ``pipelines/`` (None outside the floors)."""
    parts = module.split(".")
    if parts[0] == "pipelines" and len(parts) > 2 and parts[1] in PIPELINE_FLOORS:
        return PIPELINE_FLOORS.index(parts[1])
    return None


def upward(g: dict[str, set[str]]) -> list[tuple[str, str]]:
    """(module, what it imports) for every import that runs up a floor of ``pipelines/``."""
    return sorted((m, d) for m, deps in g.items() for d in deps
                  if floor(m) is not None and floor(d) is not None and floor(d) > floor(m))


def test_the_floor_check_finds_an_import_up_the_floors():
    g = {"pipelines.reports.a": {"pipelines.jobs.b"}, "pipelines.cli.c": {"pipelines.jobs.b"}}
    assert upward(g) == [("pipelines.reports.a", "pipelines.jobs.b")]


def test_no_import_runs_up_the_floors_of_pipelines():
    found = upward(graph())
    assert found == [], "imports up a floor: " + "; ".join(f"{m} -> {d}" for m, d in found)
    assert {p.name for p in (ROOT / "pipelines").iterdir() if (p / "__init__.py").is_file()} \
        == set(PIPELINE_FLOORS), "a subpackage of pipelines/ without its floor"


def test_readme_layout_table_names_every_module():
    """The README's layout table matches the tree (issues 14, 25): every module of the four
    packages and of their subpackages (besides private ones) is named there, every
    subpackage has its row."""
    text = (ROOT / "README.md").read_text()
    table = text[text.index("## Layout"):text.index("\n## ", text.index("## Layout") + 3)]
    missing = [str(p.relative_to(ROOT).with_suffix("")) for pkg in PACKAGES
               for p in sorted((ROOT / pkg).rglob("*.py"))
               if not p.stem.startswith("_") and f"`{p.stem}`" not in table]
    missing += [str(d.relative_to(ROOT)) for pkg in PACKAGES for d in (ROOT / pkg).iterdir()
                if (d / "__init__.py").is_file() and f"`{d.relative_to(ROOT)}/`" not in table]
    assert missing == [], f"modules the README layout table does not name: {missing}"


def test_the_repository_reads_no_folder_outside_itself():
    """A clone stands on its own (issue 35): no file of the product, the tests, the build or
    the docs names the team's reference folder beside the checkout or the variable that
    pointed at it; the paper's numbers ship as package data."""
    import subprocess
    outside = ("../" + "shared", "HST_" + "SHARED_DATA")
    files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                           cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    hits = [f"{f}:{n}" for f in files if not f.startswith(".git")
            and (ROOT / f).is_file() and (ROOT / f).suffix in {".py", ".md", ".toml", ".csv",
                                                              ".cfg", ".txt", ""}
            for n, line in enumerate((ROOT / f).read_text(errors="replace").splitlines(), 1)
            if any(o in line for o in outside)]
    assert hits == []
    from highfid import published
    for name in (published.CIRCUIT_PARAMETERS, published.NEUTRAL_PRESSURE_TESTS):
        assert "paper" in published.source(name) and "table" in published.source(name)
