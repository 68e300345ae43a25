"""The arrows point one way: harness -> controllers; only the plant touches MuJoCo, only the
recorders touch Rerun, only the campaign executor touches Dask."""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ALLOWED = {"mujoco": {"harness/plants/mujoco.py", "harness/conformance.py"},
           "rerun": {"harness/record.py", "harness/campaign/recording.py"},
           "dask": {"harness/campaign/executors.py"},
           "distributed": {"harness/campaign/executors.py"},
           "harness": set()}


def imported_roots(path: Path) -> set[str]:
    roots = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            roots |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            roots.add(node.module.split(".")[0])
    return roots


def test_only_the_named_modules_import_mujoco_rerun_and_dask():
    sources = sorted((ROOT / "controllers").glob("*.py")) + sorted(ROOT.glob("harness/**/*.py"))
    for path in sources:
        name = path.relative_to(ROOT).as_posix()
        roots = imported_roots(path)
        for library in ("mujoco", "rerun", "dask", "distributed"):
            if library in roots:
                assert name in ALLOWED[library], f"{name} imports {library}"
        if name.startswith("controllers/"):
            assert "harness" not in roots, f"{name} imports harness"


def test_controllers_import_without_mujoco_or_rerun():
    code = ("import sys; sys.modules['mujoco'] = None; sys.modules['rerun'] = None; "
            "import controllers; controllers.MPC(); "
            "controllers.plan_trajectory(controllers.Task())")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
