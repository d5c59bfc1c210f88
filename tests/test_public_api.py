"""The package-level API of ``baselines``, light imports, and the layering coop_env <- baselines <- train."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import baselines
import coop_env

ROOT = Path(__file__).resolve().parents[1]


def _loaded_after(statement: str) -> set[str]:
    """Top-level module names present in ``sys.modules`` after running ``statement`` in a fresh python."""
    code = f"import sys; {statement}; print(' '.join(sorted({{m.split('.')[0] for m in sys.modules}})))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    return set(out.stdout.split())


def test_top_level_names_are_the_submodule_objects():
    from baselines import coordination, hinf, make_policy, minimax_distribution, policy

    homes = {"policy": policy, "coordination": coordination, "hinf": hinf}
    assert make_policy is policy.make_policy and minimax_distribution is coordination.minimax_distribution
    for name in baselines.__all__:
        assert getattr(baselines, name) is getattr(homes[baselines._EXPORTS[name]], name), name
    assert set(baselines.__all__) <= set(dir(baselines))
    assert baselines.POLICY_NAMES == ("baseline", "pd-lp", "oracle", "qp")
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        baselines.nope  # noqa: B018


def test_top_level_api_solves_and_acts():
    from baselines import CoordinationResult, make_policy, minimax_distribution, qp_distribution

    grasp = coop_env.make_grasp(coop_env.paper_triangle())
    G = coop_env.grasp_matrix(grasp.W, np.array([0.0, 0.7]))
    w = np.array([[1.0, 0.5, 0.01], [-2.0, 1.0, 0.0]])
    for solve in (minimax_distribution, qp_distribution):
        res = solve(G, w, 0.8)
        assert isinstance(res, CoordinationResult) and res.reachable.all()
        np.testing.assert_allclose(np.einsum("bkj,bj->bk", G, res.forces.reshape(2, -1)), w, atol=1e-9)
    core = coop_env.CoopPushCore(num_envs=2)
    obs = core.reset(seed=0)
    actions = make_policy("baseline", num_envs=2).act_batch(obs, core.state())
    assert actions.shape == (2, 3, 2) and np.all(np.abs(actions) <= 1.0)


def test_imports_stay_light():
    # coop_env never pulls torch; `import baselines` loads none of its solvers until a name is used
    env_mods = _loaded_after("import coop_env")
    assert "torch" not in env_mods and "baselines" not in env_mods and "train" not in env_mods
    light = _loaded_after("import baselines")
    assert not {"torch", "scipy", "numba", "cvxpy", "coop_env"} & light
    used = _loaded_after("from baselines import minimax_distribution, make_policy")
    assert "coop_env" in used and not {"torch", "cvxpy", "train"} & used


def _imported_packages(path: Path) -> set[str]:
    """Top-level packages imported at module level or in any function of ``path`` (absolute imports)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_layering_coop_env_then_baselines_then_train():
    for path in sorted((ROOT / "coop_env").rglob("*.py")):
        assert not {"baselines", "train"} & _imported_packages(path), path.name
    for path in sorted((ROOT / "baselines").rglob("*.py")):
        assert "train" not in _imported_packages(path), path.name


def _relative_imports(path: Path) -> set[str]:
    """The sibling modules ``path`` imports (``from .x import ...``), anywhere in the file."""
    return {node.module for node in ast.walk(ast.parse(path.read_text(), str(path)))
            if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module}


def test_views_share_helpers_through_views_not_the_pettingzoo_module():
    from coop_env import centralized, parallel, views

    for name in views.__all__:  # one object, used by every view
        assert getattr(parallel, name, getattr(views, name)) is getattr(views, name)
        assert getattr(centralized, name, getattr(views, name)) is getattr(views, name)
    for module in ("centralized", "vector", "torchrl_env"):
        imported = _relative_imports(ROOT / "coop_env" / f"{module}.py")
        assert "views" in imported and "parallel" not in imported, module
    # no view reaches into the core's private methods
    for module in ("parallel", "centralized", "vector", "torchrl_env", "views"):
        text = (ROOT / "coop_env" / f"{module}.py").read_text()
        assert "core._" not in text and "core()._" not in text, module
