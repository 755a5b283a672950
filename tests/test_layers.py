"""The layers the README's pipeline table promises, read from the source: no import runs back up,
the light modules load no kernels, the dashboard computes nothing itself, and viser's private API
is reached from one module."""

import ast
import re
import subprocess
import sys
from pathlib import Path

import app

APP = Path(app.__file__).resolve().parent
#: What the dashboard must leave to app/ (app.live, app.maps, app.pipeline): it draws their results.
COMPUTING = {"score_bases", "score_poses", "ik", "replay", "pair_replay", "contacts", "optimize_pair"}


def _modules() -> dict[str, Path]:
    out = {}
    for path in APP.rglob("*.py"):
        parts = path.relative_to(APP.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _imports(name: str, path: Path, modules: dict) -> set[str]:
    """Every app module ``name`` imports, at module level or inside a function."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            out |= {f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names}
    return {m for m in out if m in modules and m != name}


def test_no_import_runs_back_up():
    modules = _modules()
    graph = {name: _imports(name, path, modules) for name, path in modules.items()}
    # A package imports its own modules (app.logs → app.logs.reading): not a way back up.
    graph = {n: {m for m in deps if not m.startswith(n + ".")} for n, deps in graph.items()}
    state, stack = {}, []

    def visit(n):
        state[n] = "open"
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == "open":
                raise AssertionError("import circle: " + " → ".join(stack[stack.index(m):] + [m]))
            if m not in state:
                visit(m)
        stack.pop()
        state[n] = "done"

    for n in sorted(graph):
        if n not in state:
            visit(n)


def test_settings_and_logs_load_no_kernels():
    code = "import sys, app.settings, app.logs; assert 'numba' not in sys.modules, 'numba loaded'"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr


def test_a_score_and_the_dashboard_load_no_torch_sklearn_dask_or_matplotlib():
    """What ``baseplace score`` runs, and what ``serve`` imports, load none of the heavy libraries
    (seconds of a first run): the surrogates, studies and figures import them when they run."""
    code = (
        "import sys, contextlib, io\n"
        "from app.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
        "    assert main(['score', '--arm', 'left']) == 0\n"
        "assert 'score (α = 0.5)' in out.getvalue(), out.getvalue()\n"
        "import app.cli.serving, app.dashboard.server\n"
        "heavy = [m for m in ('torch', 'sklearn', 'dask', 'matplotlib') if m in sys.modules]\n"
        "assert not heavy, f'loaded: {heavy}'\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr


def _calls(path: Path) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else None
            if name in COMPUTING:
                out.append((node.lineno, name))
    return out


def test_the_dashboard_calls_no_scorer_ik_replay_or_pair_search_itself():
    found = {p.name: c for p in (APP / "dashboard").glob("*.py") if (c := _calls(p))}
    assert not found, f"computations under app/dashboard/ (move them to app/live.py or app/maps.py): {found}"


def test_the_check_sees_a_computation_where_there_is_one(tmp_path):
    p = tmp_path / "panel.py"
    p.write_text("from app import scoring, replay\nscoring.score_poses(1)\nreplay.replay(2)\nself.replay.toggle()\n")
    assert _calls(p) == [(2, "score_poses"), (3, "replay")]


def test_viser_internals_are_reached_from_the_adapter_alone():
    private = re.compile(r"viser\._|\._(websock_server|handle_from_node_name|impl|urdf|current_file_upload_states|"
                         r"resolve_client|handle_incoming_message)\b")
    found = {}
    for path in APP.rglob("*.py"):
        if path.name == "viser_adapter.py":
            continue
        text = path.read_text(encoding="utf-8")
        hits = sorted({m.group(0) for m in private.finditer(text)})
        if hits:
            found[str(path.relative_to(APP))] = hits
    assert not found, found


#: The compiled kernels are long by nature (each stage written out on scalars); nothing else is.
KERNEL_MODULES = {"_score_kernels.py", "_clearance_kernels.py"}


def test_files_functions_and_classes_of_one_job():
    too_long = []
    for path in APP.rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        where = path.relative_to(APP)
        if path.name not in KERNEL_MODULES and text.count("\n") > 500:
            too_long.append(f"{where}: {text.count(chr(10))} lines")
        for node in ast.walk(ast.parse(text)):
            size = getattr(node, "end_lineno", 0) - getattr(node, "lineno", 0) + 1
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and size > 80:
                too_long.append(f"{where}:{node.lineno} function {node.name}: {size} lines")
            elif isinstance(node, ast.ClassDef) and size > 300:
                too_long.append(f"{where}:{node.lineno} class {node.name}: {size} lines")
    assert not too_long, too_long


def test_the_benches_and_docs_scripts_import_what_app_has():
    """bench/ and docs/ scripts run by hand, not in the suite: each name they import from app (also
    in the code they hand a child process) must exist, so that a split or a rename cannot leave
    one broken unnoticed."""
    import importlib.util

    root = APP.parent
    missing = []
    for path in sorted((root / "bench").glob("*.py")) + sorted((root / "docs").glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        trees = [tree] + [ast.parse(n.value) for n in ast.walk(tree) if isinstance(n, ast.Constant)
                          and isinstance(n.value, str) and "\nfrom app" in n.value]
        for node in (n for t in trees for n in ast.walk(t)):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "app":
                module = importlib.import_module(node.module)
                for alias in node.names:
                    name = f"{node.module}.{alias.name}"
                    if not hasattr(module, alias.name) and importlib.util.find_spec(name) is None:
                        missing.append(f"{path.name}: {name}")
    assert not missing, missing
