"""The house: layering, packaging and the one validation rule."""

import ast
import functools
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from inversion_gym import Gains, Reference
from inversion_gym.aircraft import load_condition
from inversion_gym.envs import EnvConfig
from inversion_gym.inversion import SingularSetError
from inversion_gym.scenarios import paper_reference
from inversion_gym.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]
#: The layers, lowest first: a module may import only modules of its own layer or below. ``agents`` installs
#: as ``inversion_gym.agents``; its own modules are layered too (``AGENT_LAYERS``).
LAYERS = [
    {"validation", "jit", "packing"},
    {"aircraft", "turbulence", "sensors"},
    {"dynamics"},
    {"reference"},
    {"saturation"},
    {"inversion", "incremental"},
    {"law"},
    {"scenarios"},
    {"simulation", "plotting"},
    {"analysis"},
    {"envs"},
    {"agents"},
]
AGENT_LAYERS = [
    {"errors", "seeds", "hyperparams_opt"},
    {"files", "yaml12", "zips"},
    {"expert", "skip"},
    {"residual"},
    {"loading"},
    {"suite"},
    {"checkpoints", "bc", "mpc", "seeds_study", "video", "report", "ledger"},
    {"optimize", "dagger", "selection", "ensemble", "benchmark", "hyperparams"},
    {"evaluation", "experiment", "validation", "gated"},
    {"cli"},
]


def _layer(module: str) -> int:
    part = module.split(".")[1] if module.startswith("inversion_gym.") else module
    return next(i for i, names in enumerate(LAYERS) if part in names)


def _agent_layer(module: str) -> int:
    name = module.split(".")[2]
    return next(i for i, names in enumerate(AGENT_LAYERS) if name in names)


def _package_imports(path: Path, package: str) -> set[str]:
    """inversion_gym modules imported by a file, at its top and inside its functions alike (relative imports
    resolved; ``from . import kernel`` names the module kernel)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.startswith("inversion_gym"):
                found.add(mod)
                found |= {f"{mod}.{a.name}" for a in node.names if _is_module(f"{mod}.{a.name}")}
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("inversion_gym.")}
    return {m for m in found if m not in ("inversion_gym", "inversion_gym.envs", "inversion_gym.agents")}


def _is_module(name: str) -> bool:
    return name in _modules()


@functools.cache
def _modules() -> dict[str, Path]:
    """Every module of the package (``__init__`` files are the packages' faces) and its file."""
    found = {}
    for p in (ROOT / "inversion_gym").rglob("*.py"):
        if p.stem != "__init__":
            found[("inversion_gym." if p.parent.name == "inversion_gym" else "inversion_gym.envs.") + p.stem] = p
    for p in (ROOT / "agents").glob("*.py"):
        if p.stem != "__init__":
            found["inversion_gym.agents." + p.stem] = p
    return found


@functools.cache
def _graph() -> dict[str, set[str]]:
    graph = {}
    for module, path in _modules().items():
        package = module.rsplit(".", 1)[0]
        graph[module] = {m for m in _package_imports(path, module) if m in _modules() and m != module}
        assert package  # every module lives in a package
    return graph


def test_lower_layers_never_import_higher_ones():
    checked = 0
    for module, imported in _graph().items():
        own = _layer(module)
        for other in imported:
            assert _layer(other) <= own, f"{module} (layer {own}) imports {other} (layer {_layer(other)})"
            if module.startswith("inversion_gym.agents.") and other.startswith("inversion_gym.agents."):
                assert _agent_layer(other) <= _agent_layer(module), f"{module} imports {other}, a higher layer"
            checked += 1
    assert checked > 80


def test_no_module_imports_itself_through_others():
    """No import circle anywhere in the package, counting the imports made inside functions."""
    graph = _graph()
    state: dict[str, int] = {}

    def visit(module, path):
        state[module] = 1
        for other in sorted(graph[module]):
            if state.get(other) == 1:
                raise AssertionError("import circle: " + " -> ".join([*path, module, other]))
            if other not in state:
                visit(other, [*path, module])
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [])
    assert len(graph) > 40


def test_nothing_installs_a_top_level_agents_module(tmp_path):
    code = "import importlib.util, inversion_gym.agents; print(importlib.util.find_spec('agents'))"
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "None"


@pytest.mark.parametrize(
    "make",
    [
        lambda: Gains(lambda1=True),
        lambda: Gains(mu0=0.0),
        lambda: load_condition("I").replace(l_p=True),
        lambda: Reference((0, 0, 0), (1, 1, 1), lambda_c=True),
        lambda: EnvConfig(spread=True),
        lambda: EnvConfig(substeps=2.0),
        lambda: EnvConfig(clip_command=1),
        lambda: EnvConfig(theta_limit_deg=90.0),
    ],
)
def test_one_validation_rule_everywhere(make):
    """Bools are not numbers, floats are not integers, ints are not flags, bounds are bounds: in every
    constructor alike."""
    with pytest.raises(ValueError):
        make()


def test_simulation_reports_how_near_the_singular_set_it_stopped():
    P = load_condition("I")
    d = math.radians
    alpha, beta, phi = d(30), 0.1, d(150)
    sa, ca = math.sin(P.alpha0) + alpha - P.alpha0, math.cos(P.alpha0)
    theta = math.atan(-ca / (sa * math.cos(phi) + beta * math.sin(phi) * ca))  # on M1 (Eq. 9)
    x0 = np.array([0.0, 0.0, 0.0, alpha, beta, phi, theta + 0.05])
    with pytest.raises(SingularSetError) as info:
        simulate(P, P.design_model(), "phi_alpha_beta", paper_reference("phi_alpha_beta"), duration=2.0, x0=x0)
    assert info.value.set_name in ("M", "M1")
    assert 0.0 < info.value.nearness < 1e-2


def test_the_kernels_count_no_references(tmp_path):
    """The kernels' decorator (``jit.OPTIONS``) compiles a function that slices an array without numba's
    reference counting (no NRT call in its code), where plain njit counts: if a numba release stopped
    honouring the private ``_nrt`` option, this fails, and ``jit`` refuses releases outside the tested range."""
    import numba

    from inversion_gym import jit

    def take(a):
        return a[1:3].sum()

    counted = numba.njit(take)
    uncounted = numba.njit(**{**jit.OPTIONS, "cache": False})(take)
    a = np.arange(5.0)
    assert counted(a) == uncounted(a) == 3.0
    assert "NRT_" in counted.inspect_llvm(counted.signatures[0])
    assert "NRT_" not in uncounted.inspect_llvm(uncounted.signatures[0])
    low, high = jit.TESTED_NUMBA
    assert low <= tuple(int(v) for v in numba.__version__.split(".")[:2]) < high


def test_a_first_compile_is_announced_once_on_a_terminal(monkeypatch, capsys):
    """A kernel this process has compiled is not cold (numba's own record of it); a cold one is announced
    once, on a terminal only."""
    import io

    import numpy as np

    from inversion_gym import jit
    from inversion_gym.envs import ManeuverEnv
    from inversion_gym.envs.kernel import step_single
    from inversion_gym.envs.layout import OUT

    env = ManeuverEnv()
    env.reset(seed=0)
    step_single(env._s, env._c, env._g, np.zeros(3), np.empty(36, np.float32), np.empty(OUT.size), env._w)
    assert step_single.overloads and not jit.is_cold(step_single)

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr(jit, "is_cold", lambda dispatcher: True)
    monkeypatch.setattr(jit, "_announced", [False])
    monkeypatch.setattr(jit.sys, "stderr", Terminal())
    assert jit.announce_compile(step_single) and not jit.announce_compile(step_single)
    assert "compiling the env's numba kernels" in jit.sys.stderr.getvalue()
    monkeypatch.setattr(jit, "_announced", [False])
    monkeypatch.setattr(jit.sys, "stderr", io.StringIO())  # a pipe or a log file: nothing said
    assert not jit.announce_compile(step_single)
