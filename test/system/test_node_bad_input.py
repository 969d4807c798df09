"""
A node process given bad input (here: a scenario file that does not exist) exits with code 2.

It says so on one line, ``<node>: error: <the file and the problem>``, with no traceback.
Started here as run_trial starts it (``python -m tracker_planner.nodes.<node>``); its
console script (``ros2 run``) calls the same ``main``.
"""

import subprocess
import sys

#: Every node that reads the scenario file (recorder_node reads none).
NODES = ('sim_node', 'target_node', 'driver_node', 'localizer_node', 'tracker_node',
         'calibration_node', 'planner_node', 'controller_node', 'gui_node')
MISSING = '/nonexistent/scenario.yaml'
#: Start-up of nine processes at once on two loaded cores.
EXIT_TIMEOUT_S = 120.0


def test_every_node_refuses_a_missing_scenario_with_exit_code_2_and_one_line(tmp_path):
    procs = {name: subprocess.Popen(
        [sys.executable, '-m', f'tracker_planner.nodes.{name}', '--ros-args',
         '-p', f'scenario:={MISSING}'], cwd=tmp_path, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True) for name in NODES}
    outcomes = {}
    try:
        for name, proc in procs.items():
            out, err = proc.communicate(timeout=EXIT_TIMEOUT_S)
            outcomes[name] = (proc.returncode, out + err)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    for name, (code, text) in outcomes.items():
        assert code == 2, f'{name} exited {code}: {text}'
        assert 'Traceback' not in text, f'{name}: {text}'
        errors = [line for line in text.splitlines() if line.startswith(f'{name}: error: ')]
        assert len(errors) == 1 and MISSING in errors[0], f'{name}: {text}'
