"""Static checks the test command runs: ruff lint (incl. pep257 docstrings), format, package.xml, layering.

And the size of every module: at most 500 lines.
"""

import re
import subprocess
import sys

from conftest import REPO_ROOT

RUFF = [sys.executable, "-m", "ruff"]


def test_ruff_lint_including_pep257_docstrings():
    proc = subprocess.run([*RUFF, "check", "."], cwd=REPO_ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_ruff_format_is_clean():
    proc = subprocess.run([*RUFF, "format", "--check", "."], cwd=REPO_ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_package_xml_is_valid_format_3_with_runtime_dependencies():
    from catkin_pkg.package import parse_package

    pkg = parse_package(str(REPO_ROOT / "package.xml"))  # validates against the format rules
    assert pkg.package_format == 3
    assert pkg.name == "shimmy_ros"
    assert pkg.get_build_type() == "ament_python"
    exec_deps = {d.name for d in pkg.exec_depends}
    required = {
        "rclpy",
        "std_msgs",
        "sensor_msgs",
        "geometry_msgs",
        "diagnostic_msgs",
        "std_srvs",
        "rosgraph_msgs",
        "python3-numpy",
        "python3-scipy",
        "python3-yaml",
        "python3-mcap",
    }
    assert required <= exec_deps, required - exec_deps


def test_every_imported_ros_message_package_is_declared():
    from catkin_pkg.package import parse_package

    exec_deps = {d.name for d in parse_package(str(REPO_ROOT / "package.xml")).exec_depends}
    used = set()
    for path in (REPO_ROOT / "shimmy_ros").rglob("*.py"):
        text = path.read_text()
        used |= set(re.findall(r"^\s*from (\w+_msgs|\w+_interfaces|std_srvs|rclpy)\b", text, re.M))
    assert used <= exec_deps, used - exec_deps


CORE_PACKAGES = ("models", "integrate", "analysis", "estimation", "control", "bag", "report")


def test_core_never_imports_rclpy_or_the_node_layer():
    pattern = re.compile(r"^\s*(import rclpy|from rclpy|from \w+_msgs|from shimmy_ros\.nodes)", re.M)
    offenders = [
        str(p.relative_to(REPO_ROOT))
        for pkg in CORE_PACKAGES
        for p in (REPO_ROOT / "shimmy_ros" / pkg).rglob("*.py")
        if pattern.search(p.read_text())
    ]
    assert not offenders, f"the pure core imports ROS: {offenders}"


def test_ros_wheels_stay_out_of_install_requires():
    text = (REPO_ROOT / "setup.py").read_text()
    block = text[text.index("install_requires") : text.index("]", text.index("install_requires"))]
    assert "ros-" not in block and "rclpy" not in block


def test_every_error_the_package_defines_is_a_shimmy_error():
    # One family: the CLI and the node runner catch ShimmyError once. Node-layer exceptions that
    # must subclass an rclpy exception (so rclpy's services handle them) are the only exception.
    import importlib
    import inspect
    import pkgutil

    import shimmy_ros
    from shimmy_ros.errors import ShimmyError

    rclpy_based = {"UndeclaredParameterError"}
    outside = []
    for info in pkgutil.walk_packages(shimmy_ros.__path__, "shimmy_ros."):
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if inspect.isclass(obj) and issubclass(obj, Exception) and obj.__module__ == info.name:
                if not issubclass(obj, ShimmyError) and name not in rclpy_based:
                    outside.append(f"{info.name}.{name}")
    assert not outside, f"errors outside the ShimmyError family: {outside}"


# A module holds one concern; one past this size holds several and is split by concern.
MAX_MODULE_LINES = 500


def test_every_module_is_at_most_500_lines():
    lengths = {
        str(p.relative_to(REPO_ROOT)): len(p.read_text().splitlines())
        for p in (REPO_ROOT / "shimmy_ros").rglob("*.py")
    }
    offenders = sorted(f"{path} ({n} lines)" for path, n in lengths.items() if n > MAX_MODULE_LINES)
    assert not offenders, f"modules over {MAX_MODULE_LINES} lines (split by concern): {', '.join(offenders)}"


# The import direction, lowest layer first: a module may import its own layer or a lower one.
# Within a layer the packages must not import each other in a cycle, and no module graph has one.
LAYERS = (
    ("(top)", "errors", "config_paths", "numerics"),
    ("integrate",),
    ("models",),
    ("analysis", "maps", "estimation", "control", "bag", "report", "scenario", "identify"),
    ("nodes", "cli", "testing"),
)


def _import_graph() -> dict[str, set[str]]:
    """Return module -> the shimmy_ros modules it imports (every import, lazy and TYPE_CHECKING ones too)."""
    import ast

    graph: dict[str, set[str]] = {}
    for path in (REPO_ROOT / "shimmy_ros").rglob("*.py"):
        parts = list(path.relative_to(REPO_ROOT).with_suffix("").parts)
        is_init = parts[-1] == "__init__"
        module = ".".join(parts[:-1] if is_init else parts)
        package = module.split(".") if is_init else module.split(".")[:-1]
        targets = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = package[: len(package) - node.level + 1] if node.level else []
                target = ".".join(base + ([node.module] if node.module else []))
                targets.add(target)
            elif isinstance(node, ast.Import):
                targets |= {alias.name for alias in node.names}
        graph[module] = {t for t in targets if t == "shimmy_ros" or t.startswith("shimmy_ros.")}
    return graph


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "(top)"


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """Return one cycle of ``graph`` as a list of nodes, or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_imports_run_one_way_through_the_layers():
    layer = {unit: i for i, units in enumerate(LAYERS) for unit in units}
    graph = _import_graph()
    unknown = sorted({_unit(m) for m in graph} - set(layer))
    assert not unknown, f"packages without a layer in LAYERS: {unknown}"
    upward = sorted(
        f"{a} -> {b}" for a, targets in graph.items() for b in targets if layer[_unit(b)] > layer[_unit(a)]
    )
    assert not upward, (
        "imports against the direction "
        + " > ".join("/".join(u) for u in LAYERS[::-1])
        + (":\n" + "\n".join(upward))
    )
    packages: dict[str, set[str]] = {}
    for a, targets in graph.items():
        packages.setdefault(_unit(a), set()).update(_unit(b) for b in targets if _unit(b) != _unit(a))
    assert _cycle(packages) is None, f"packages import each other: {_cycle(packages)}"
    # Modules: a package's __init__ importing its own modules is the package face, not a cycle.
    modules = {a: {b for b in bs if not (a.startswith(b + ".") or b == a)} for a, bs in graph.items()}
    assert _cycle(modules) is None, f"modules import each other: {_cycle(modules)}"
