"""The arrows point one way: harness -> controllers; only the plant touches MuJoCo, only the
recorders touch Rerun, only the executors touch Dask. Inside the harness, a module
imports only from its own floor or below, the import graph has no circle, and no module or
function grows past what one reader holds at once."""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("controllers", "harness")
ALLOWED = {"mujoco": {"harness/plants/mujoco.py", "harness/plants/mujoco_robot.py",
                      "harness/conformance.py", "harness/conformance_robot.py"},
           "rerun": {"harness/record.py", "harness/record_entities.py", "harness/record_robot.py",
                     "harness/campaign/recording.py"},
           "dask": {"harness/parallel/executors.py"},
           "distributed": {"harness/parallel/executors.py"},
           "harness": set()}

# The harness's floors, lowest first: a module may import from its own floor or below, never
# above. Matched by the longest prefix (harness.campaign covers every module of the package).
FLOORS = (
    # 0: no harness imports but each other: errors, files, tables, seeds, the wind, the memory
    # budget.
    ("harness.errors", "harness.files", "harness.tables", "harness.seeds", "harness.wind",
     "harness.budget"),
    # 0.5: robots as data (names, units, control sets, planning models), read by all above
    ("harness.robots",),
    ("harness.plants",),  # 1: physics
    # 2: configs are data, with their requirements (which count physics steps per interval).
    ("harness.scenarios", "harness.requirements"),
    # 3: the closed loop (and its residuals for a nonlinear model); z -> weather of a config
    ("harness.runner", "harness.residual", "harness.disturbance"),
    # 4: one episode (a robot's plant, plan and controllers: robot_runs)
    ("harness.experiment", "harness.metrics", "harness.conformance", "harness.robot_runs",
     "harness.robot_metrics", "harness.conformance_robot"),
    # 5: views and statistics of runs
    ("harness.record", "harness.record_entities", "harness.record_robot", "harness.plot",
     "harness.stats", "harness.trajectory_file",
     "harness.summary_text", "harness.sequential"),
    ("harness.parallel",),  # 6: executors, workers and their cached setups
    ("harness.campaign",),  # 7: many episodes
    ("harness.search",),  # 8: failure search, on the executors
    ("harness.validate", "harness.html_report"),  # 9: verdicts on campaigns, their page
    ("harness.tune",),  # 10: tuning against campaign statistics and suites' margins
    # 11: the command line, and the pytest plugin (validate in a test, a front end like it)
    ("harness.commands", "harness.cli", "harness.__main__", "harness.pytest_plugin"),
)

# Lines a module or function may have, and the justified exceptions.
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80
LONG_MODULES: set[str] = set()  # none left: every module is within the rule
LONG_FUNCTIONS = {
    # The closed loop: it runs once per physics step at replan_every=1, so it is one function
    # on purpose (locals, no calls per step); the checks before it and the residual after it
    # are helpers.
    "harness/runner.py:run_episode",
    # One compiled (numba) kernel: every Newton step, active-set change and the certificate in
    # one call is what makes it ~2 us a step; split, each call costs more than the work.
    "controllers/mpc/active_set.py:_solve",
}


def sources() -> list[Path]:
    return sorted(p for package in PACKAGES for p in (ROOT / package).rglob("*.py"))


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_roots(path: Path) -> set[str]:
    roots = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            roots |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            roots.add(node.module.split(".")[0])
    return roots


def import_graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports, at module level or inside functions alike.

    `from harness import stats` is an arrow to harness.stats (a module), `from harness.campaign
    import run_campaign` one to the package harness.campaign (its __init__).
    """
    paths = {module_name(p): p for p in sources()}
    graph: dict[str, set[str]] = {}
    for name, path in paths.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        targets = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets |= {alias.name for alias in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: from the package, up level - 1
                    up = package.split(".")[:len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([node.module] if node.module else []))
                for alias in node.names:
                    inner = f"{base}.{alias.name}"
                    targets.add(inner if inner in paths else base)
        graph[name] = {t for t in targets if t in paths and t != name}
    return graph


def floor(module: str) -> int | None:
    best = None
    for level, prefixes in enumerate(FLOORS):
        for prefix in prefixes:
            if module == prefix or module.startswith(prefix + "."):
                if best is None or len(prefix) > best[1]:
                    best = (level, len(prefix))
    return None if best is None else best[0]


def test_only_the_named_modules_import_mujoco_rerun_and_dask():
    for path in sources():
        name = path.relative_to(ROOT).as_posix()
        roots = imported_roots(path)
        for library in ("mujoco", "rerun", "dask", "distributed"):
            if library in roots:
                assert name in ALLOWED[library], f"{name} imports {library}"
        if name.startswith("controllers/"):
            assert "harness" not in roots, f"{name} imports harness"


def test_the_sources_include_every_subpackage():
    names = set(map(module_name, sources()))
    assert {"controllers.mpc.controller", "harness.plants.mujoco", "harness.campaign.rows",
            "harness.validate.verdicts", "harness.commands.run"} <= names


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle as [a, b, ..., a], or None (depth-first, colouring the nodes)."""
    state: dict[str, int] = {}  # 1 on the current path, 2 done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for target in sorted(graph[node]):
            if state.get(target) == 1:
                return path[path.index(target):] + [target]
            if target not in state:
                found = visit(target)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_cycle_finder_names_a_circle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_circle_in_controllers_or_harness():
    cycle = find_cycle(import_graph())
    assert cycle is None, f"import circle: {' -> '.join(cycle)}"


def test_every_harness_module_has_a_floor_and_imports_none_above_it():
    graph = import_graph()
    for module, targets in sorted(graph.items()):
        if not module.startswith("harness") or module == "harness":
            continue
        own = floor(module)
        assert own is not None, f"{module} has no floor in FLOORS"
        for target in sorted(targets):
            if target.startswith("harness") and target != "harness":
                assert floor(target) <= own, (
                    f"{module} (floor {own}) imports {target} (floor {floor(target)})")


def test_no_module_or_function_past_its_size_but_the_justified():
    too_long = []
    for path in sources():
        name = path.relative_to(ROOT).as_posix()
        text = path.read_text()
        if text.count("\n") > MAX_MODULE_LINES and name not in LONG_MODULES:
            too_long.append(f"{name}: {text.count(chr(10))} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES and f"{name}:{node.name}" not in LONG_FUNCTIONS:
                    too_long.append(f"{name}:{node.name}: {lines} lines")
    assert not too_long, "; ".join(too_long)


def test_controllers_import_without_mujoco_or_rerun():
    code = ("import sys; sys.modules['mujoco'] = None; sys.modules['rerun'] = None; "
            "import controllers; controllers.MPC(); "
            "controllers.plan_trajectory(controllers.Task())")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_no_class_name_is_defined_twice_in_the_harness():
    """One name per idea: two classes of one name (three `Estimate`s once) make a reader, and
    an import, guess which is meant."""
    where: dict[str, list[str]] = {}
    for path in sources():
        if not path.relative_to(ROOT).parts[0] == "harness":
            continue
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.ClassDef):
                where.setdefault(node.name, []).append(path.relative_to(ROOT).as_posix())
    twice = {name: paths for name, paths in where.items() if len(paths) > 1}
    assert not twice, twice


# The modules that write to the terminal beside the commands, each for a reason: progress bars
# and lines on stderr (budget's long episode, a campaign's Progress, a cluster's "waiting for
# workers"), the recorders' one note when Rerun is missing.
PRINTERS = {"harness/budget.py", "harness/campaign/progress.py", "harness/parallel/executors.py",
            "harness/campaign/recording.py", "harness/record.py"}


def test_every_command_is_in_harness_commands():
    """A command is a module of harness/commands (or the parser, harness/cli.py): no other
    module is named command, defines a command function, or prints but the PRINTERS."""
    for path in sources():
        name = path.relative_to(ROOT).as_posix()
        if not name.startswith("harness/") or name.startswith("harness/commands/") \
                or name == "harness/cli.py":
            continue
        assert path.stem != "command", f"{name}: a command outside harness/commands"
        tree = ast.parse(path.read_text())
        functions = [node.name for node in ast.walk(tree)
                     if isinstance(node, ast.FunctionDef) and node.name.startswith("command")]
        assert not functions, f"{name} defines {functions}: commands live in harness/commands"
        prints = any(isinstance(node, ast.Call) and getattr(node.func, "id", None) == "print"
                     for node in ast.walk(tree))
        assert not prints or name in PRINTERS, f"{name} prints: only commands write output"
