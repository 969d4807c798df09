"""The trial's process helpers: finding a run's node processes in /proc."""

import os
import subprocess
import sys

from tracker_planner.trial import processes


def test_child_commands_lists_live_children_with_their_command_lines():
    """A child started here is listed with its argv; other processes' children are not."""
    child = subprocess.Popen([sys.executable, '-c', 'import sys; sys.stdin.read()',
                              'tracker_planner.nodes.planner_node'], stdin=subprocess.PIPE)
    try:
        listed = dict(processes.child_commands(os.getpid()))
        assert child.pid in listed
        assert b'tracker_planner.nodes.planner_node' in listed[child.pid]
        assert processes.node_pids(os.getpid(), 'planner_node') == [child.pid]
        assert processes.node_pids(os.getpid(), 'controller_node') == []
        assert child.pid not in dict(processes.child_commands(os.getppid()))
    finally:
        child.communicate(b'', timeout=10)
    assert child.pid not in dict(processes.child_commands(os.getpid()))
