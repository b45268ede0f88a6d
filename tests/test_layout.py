"""The package's shape: no import circle (function-level imports included), world code out of generic code."""

import ast
import subprocess
import sys
from pathlib import Path

import copycat_lite

PACKAGE = Path(copycat_lite.__file__).parent


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """module -> the copycat_lite modules it imports anywhere in its body (top level or inside functions)."""
    modules = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        edges = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                candidates = [target] + [f"{target}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                candidates = [a.name for a in node.names]
            else:
                continue
            edges |= {c for c in candidates if c in modules and c != name}
        graph[name] = edges
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        state[node] = 2
        stack.pop()
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_the_import_graph_has_no_circle():
    graph = import_graph()
    assert "copycat_lite.experiments.runner" in graph and graph["copycat_lite.cli"]  # the walk sees the package
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph))


def test_the_cycle_finder_finds_a_circle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


# The read side (reports) sits on top: it reads records, and nothing that writes them imports it.
# Only the entry points that show reports to a person stand above it.
READ_SIDE = "copycat_lite.reports"
ABOVE_THE_READ_SIDE = {"copycat_lite.cli", "copycat_lite.reproduce"}  # commands: they train and read


def test_nothing_on_the_write_side_imports_the_read_side():
    graph = import_graph()
    assert any(name.startswith(READ_SIDE + ".") for name in graph), "the walk sees the reports package"
    upward = sorted(f"{name} -> {target}" for name, targets in graph.items()
                    if not name.startswith(READ_SIDE) and name not in ABOVE_THE_READ_SIDE
                    for target in targets if target == READ_SIDE or target.startswith(READ_SIDE + "."))
    assert not upward, f"imports that run back up into the reports: {upward}"


def test_the_reports_sit_above_the_runner():
    """The runner is below the reports: some report module reaches it (through the world specs), never back."""
    graph = import_graph()

    def reaches(start: str, goal: str) -> bool:
        seen, todo = set(), [start]
        while todo:
            node = todo.pop()
            if node == goal:
                return True
            if node not in seen:
                seen.add(node)
                todo += sorted(graph.get(node, ()))
        return False

    assert reaches("copycat_lite.reports", "copycat_lite.experiments.worlds")
    assert not reaches("copycat_lite.experiments.runner", "copycat_lite.reports")
    assert not reaches("copycat_lite.experiments.analyses", "copycat_lite.reports")


MODULE_LINE_LIMIT = 600
LONGER_MODULES = {"copycat_lite.analysis.information"}  # the information estimators and the bound, one derivation


def test_no_module_is_longer_than_the_limit():
    too_long = {}
    for path in PACKAGE.rglob("*.py"):
        name = module_name(path)
        lines = len(path.read_text().splitlines())
        if lines > MODULE_LINE_LIMIT and name not in LONGER_MODULES:
            too_long[name] = lines
    assert not too_long, f"modules over {MODULE_LINE_LIMIT} lines (split them by concern): {too_long}"


def heavy_imports(modules: list[str], heavy: list[str]) -> list[str]:
    """Which of ``heavy`` a fresh interpreter has imported after importing ``modules``."""
    code = (f"import sys, {', '.join(modules)}; "
            f"print(','.join(m for m in {heavy!r} if m in sys.modules))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    return [m for m in run.stdout.strip().split(",") if m]


def test_the_toy_world_and_the_generic_layers_import_no_mujoco():
    modules = ["copycat_lite.worlds.toy", "copycat_lite.data", "copycat_lite.train", "copycat_lite.evaluate",
               "copycat_lite.methods", "copycat_lite.experiments.runner"]
    assert heavy_imports(modules, ["mujoco"]) == []


def test_generic_evaluation_names_no_toy_concept():
    tree = ast.parse((PACKAGE / "evaluate.py").read_text())
    code = ast.unparse([node for node in tree.body if not (isinstance(node, ast.Expr)
                                                           and isinstance(node.value, ast.Constant))])
    assert "collision" not in code and "'speed'" not in code and "success" not in code


def test_the_headless_default_is_set_before_anything_imports_mujoco():
    """The package's first import sets MUJOCO_GL=egl, whatever imports MuJoCo next (gymnasium here)."""
    import os

    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    code = ("from copycat_lite.experiments.worlds import make_world; "
            "world = make_world('Hopper-v5', 'smoke'); world.build_method('BCSO'); env = world.make_env(); "
            "import os; assert os.environ['MUJOCO_GL'] == 'egl'; print(env.reset(seed=0)[0].shape)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "(32, 32, 3)" in run.stdout


def test_the_experts_package_loads_no_simulator_or_rl_library_until_asked():
    """``copycat_lite.experts`` (policy and training) imports gymnasium, sb3 and MuJoCo only inside its functions."""
    modules = ["copycat_lite.experts", "copycat_lite.experts.policy", "copycat_lite.experts.training"]
    assert heavy_imports(modules, ["mujoco", "gymnasium", "stable_baselines3", "sb3_contrib"]) == []


# -- the world spec and the methods are asked, never named ------------------------------------------------

WORLD_CLASSES = {"ToyWorld", "MujocoWorld"}
WORLD_MODULES = {"experiments/worlds.py"}  # where the worlds are told apart (world_class)
# where a method's name may be compared: the methods themselves
NAME_TESTS_ALLOWED = ("methods/",)


def spec_leaks(source: str, where: str, method_names) -> list[str]:
    """Where ``source`` (the module at ``where``, relative to the package) asks which world or which method it has.

    A world: ``isinstance``/``issubclass`` against ``ToyWorld`` or ``MujocoWorld``, or a comparison naming either
    (``type(world) is ToyWorld``), outside :data:`WORLD_MODULES`. A method: a comparison with a method's name
    among its operands (``name == "DAgger"``, ``name != "DAgger"``, ``m in ("BCSO", ...)``, a ``case "OURS":``),
    outside :data:`NAME_TESTS_ALLOWED`. Tuples and dicts of names bound to module-level constants are data: only
    a comparison with one is a test of a name, and then it compares with the constant, not with a name.
    """
    def named(node, names) -> bool:
        return any((isinstance(n, ast.Name) and n.id in names) or (isinstance(n, ast.Attribute) and n.attr in names)
                   for n in ast.walk(node))

    def method_name(node) -> bool:
        return any(isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value in method_names
                   for n in ast.walk(node))

    found = []
    for node in ast.walk(ast.parse(source)):
        if where not in WORLD_MODULES:
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                    and node.func.id in ("isinstance", "issubclass") and len(node.args) == 2
                    and named(node.args[1], WORLD_CLASSES)):
                found.append(f"{where}:{node.lineno}: {ast.unparse(node)}")
            elif isinstance(node, ast.Compare) and named(node, WORLD_CLASSES):
                found.append(f"{where}:{node.lineno}: {ast.unparse(node)}")
        if not where.startswith(NAME_TESTS_ALLOWED):
            if isinstance(node, ast.Compare) and any(method_name(o) for o in (node.left, *node.comparators)):
                found.append(f"{where}:{node.lineno}: {ast.unparse(node)}")
            elif isinstance(node, ast.MatchValue) and method_name(node):
                found.append(f"{where}:{node.lineno}: case {ast.unparse(node.value)}")
    return found


def test_the_leak_finder_finds_world_and_method_tests_and_lets_data_be():
    names = {"DAgger", "BCSO", "OURS"}
    leaky = ("def f(world, name, m):\n"
             "    if isinstance(world, ToyWorld) or issubclass(type(world), (worlds.MujocoWorld,)):\n"
             "        return name == 'DAgger' or 'OURS' != name or m in ('BCSO',) + OTHERS\n"
             "    match name:\n"
             "        case 'OURS':\n"
             "            return type(world) is ToyWorld\n")
    assert len(spec_leaks(leaky, "experiments/runner.py", names)) == 7
    assert len(spec_leaks(leaky, "experiments/worlds.py", names)) == 4  # the worlds may tell worlds apart
    assert len(spec_leaks(leaky, "methods/dagger.py", names)) == 3  # the methods may name methods
    data = ("FIRST = ('BCSO', 'OURS')\nLABELS = {'DAgger': 'oracle'}\n"
            "def f(world, m):\n    return world.analyse_after_training and m in FIRST and m != OTHER\n")
    assert spec_leaks(data, "experiments/analyses.py", names) == []


def test_no_code_asks_which_world_or_which_method_it_has():
    """Outside the worlds, code asks the world spec (``World``'s methods: ``analysis_metrics``,
    ``analyse_after_training``, ``train_oracle``, ...), never ``isinstance(world, ToyWorld)``; outside the methods
    it asks the method (``Method.oracle``, ``method_class(name).oracle``), never ``name == "DAgger"``."""
    from copycat_lite.methods import KNOWN_METHODS

    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        found += spec_leaks(path.read_text(), path.relative_to(PACKAGE).as_posix(), set(KNOWN_METHODS))
    assert not found, "ask the world spec or the method instead:\n" + "\n".join(found)
