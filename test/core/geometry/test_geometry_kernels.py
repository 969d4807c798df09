"""
The one kernel loader: defer, load in the background, the environment switch, the C build.

The fresh-process tests check what a restarting node sees: nothing heavy is
imported before its first answer, and the kernels arrive in the background.
"""

import os
import subprocess
import sys

from conftest import compiled_kernel_expected, REPO
import pytest
from tracker_planner.geometry import kernels


def _fresh_process(code: str, **env_overrides) -> list[str]:
    """Run ``code`` in a fresh interpreter; return its stdout lines."""
    env = {k: v for k, v in os.environ.items() if k != kernels.NO_NUMBA_ENV}
    env.update(env_overrides)
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=300, cwd=str(REPO), env=env)
    assert out.returncode == 0, out.stderr
    return out.stdout.split('\n')


PRELUDE = [
    'import sys',
    'from tracker_planner.geometry import kernels',
    'from tracker_planner.resources import resolve_scenario',
    'from tracker_planner.scenario import load_scenario',
    'from tracker_planner.strategies import make_strategy, ObserverState, TargetBelief',
    "sc = load_scenario(resolve_scenario('default'))",
]


def test_deferred_planner_imports_neither_numba_nor_scipy_before_the_first_decision():
    """Defer, build max_escape_time, decide; numba and scipy come in the background."""
    code = '\n'.join(PRELUDE + [
        'kernels.defer()',
        "s = make_strategy('max_escape_time', sc)",
        'd = s.decide(ObserverState(sc.observer.start), TargetBelief(sc.target.start), 0.0)',
        "print('numba' in sys.modules, 'scipy.sparse' in sys.modules, "
        "kernels.get('geometry'))",
        'kernels.load_in_background().join()',
        "print(kernels.loaded('geometry'), 'scipy.sparse.csgraph' in sys.modules, "
        "kernels.get('geometry') is not None)",
    ])
    assert _fresh_process(code)[:2] == ['False False None', 'True True True']


def test_deferred_reach_guard_decides_without_scipy_then_the_same_with_it():
    """reach_guard's geodesic field: pure-Python Dijkstra until scipy loads; same decision."""
    code = '\n'.join(PRELUDE + [
        'from tracker_planner.strategies import geodesic',
        'kernels.defer()',
        "s = make_strategy('reach_guard', sc)",
        'obs, tgt = ObserverState(sc.observer.start), TargetBelief(sc.target.start)',
        'a = s.decide(obs, tgt, 0.0)',
        "print('numba' in sys.modules, 'scipy' in sys.modules)",
        'kernels.load_in_background().join()',
        'geodesic.clear_field_caches()',
        's.reset()',
        'b = s.decide(obs, tgt, 0.0)',
        "print(kernels.loaded('csgraph'), a.goal == b.goal, a.score == b.score)",
    ])
    assert _fresh_process(code)[:2] == ['False False', 'True True True']


def test_deferred_controller_commands_before_numba_is_loaded():
    """Defer, command (numpy keep-clear), then the kernel arrives in the background."""
    code = '\n'.join([
        'import sys',
        'from tracker_planner import control',
        'from tracker_planner.geometry import kernels',
        'from tracker_planner.resources import resolve_scenario',
        'from tracker_planner.scenario import load_scenario',
        'kernels.defer()',
        "sc = load_scenario(resolve_scenario('default'))",
        'cfg = control.ControlConfig.for_scenario(sc)',
        'x, y = sc.observer.start',
        'cmd = control.follow_goal(cfg, control.DriveState(x, y, 0.0, 0.3), (x + 1, y), '
        '0.0, 0.1, sc)',
        "print('numba' in sys.modules, kernels.get('geometry'), cmd[0] > 0)",
        "kernels.load_in_background(('geometry',)).join()",
        "print(kernels.get('geometry') is not None, kernels.loaded('csgraph'))",
    ])
    assert _fresh_process(code)[:2] == ['False None True', 'True False']


def test_the_environment_switch_keeps_numba_out_for_good():
    code = '\n'.join(PRELUDE + [
        "s = make_strategy('reach_guard', sc)",
        's.decide(ObserverState(sc.observer.start), TargetBelief(sc.target.start), 0.0)',
        "print(kernels.get('geometry'), kernels.require('geometry'), "
        "kernels.load_in_background(('geometry',)), 'numba' in sys.modules)",
        "print(kernels.missing_reason('geometry'))",
        "print(kernels.get('csgraph') is not None)",
    ])
    out = _fresh_process(code, **{kernels.NO_NUMBA_ENV: '1'})
    assert out[:3] == ['None None None False', f'{kernels.NO_NUMBA_ENV} is set', 'True']


def test_twins_only_hides_the_named_kernels_and_restores_them():
    before = kernels.require('csgraph')
    assert before is not None
    with kernels.twins_only('csgraph'):
        assert kernels.get('csgraph') is None and kernels.require('csgraph') is None
        assert 'hidden' in kernels.missing_reason('csgraph')
    assert kernels.get('csgraph') is before
    with pytest.raises(ValueError, match='unknown kernel'):
        kernels.get('nope')


def test_the_c_kernel_is_built_where_a_compiler_and_the_python_headers_exist():
    """The CI rule: with gcc and Python.h present a missing C kernel is a failure, not a skip."""
    expected, why = compiled_kernel_expected()
    ck = kernels.require('c')
    if not expected:
        pytest.skip(f'no C kernel can be built here: {why}')
    assert ck is not None, (f'the C kernel is not built although {why}: '
                            f'{kernels.missing_reason("c")} (pip install -e . builds it)')
    assert ck.vector_bytes(64) in (16, 32, 64)
