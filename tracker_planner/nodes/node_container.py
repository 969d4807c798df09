"""
node_container: several nodes in one process, on one executor.

    node_container localizer_node --ros-args -r __node:=localizer_node
        --params-file config/localizer_node.yaml -p use_sim_time:=true --
        tracker_node --ros-args ... -- planner_node --ros-args ... --

(one command line, shown on three).

The rclpy counterpart of a C++ component container, given its nodes on the
command line: each ``<name> [--ros-args ... --]`` segment builds the node
class of ``tracker_planner.nodes.<name>`` (the same class its own executable
runs) with those arguments as the node's own (``cli_args``), so each node
keeps its name, namespace, params file, parameters and topics. A
``--ros-args`` section after the last segment, without a name, is for the
process (rclpy.init), not for the nodes.

rclpy's intra-process delivery still serialises every message (no zero-copy),
but the hops between these nodes no longer cross processes: no context
switch, no run-queue wait for another process to wake. The nodes share one
executor thread, so their callbacks run one after another, and one dies with
all: a callback's exception or a kill ends the whole process. run_trial
(trial.yaml ``containers``) runs the image -> cmd_vel chain in one.
"""

from __future__ import annotations

import functools
import importlib
import re
import sys
from typing import Optional, Sequence

from rclpy.node import Node
from tracker_planner.cli import command
from tracker_planner.errors import InputError
from tracker_planner.nodes.common import spin_nodes
from tracker_planner.trial.wiring import split_container_args

PACKAGE = 'tracker_planner.nodes'


def node_class(name: str) -> type:
    """
    Return the Node subclass of ``tracker_planner.nodes.<name>``.

    The one Node subclass defined in that module (not imported into it);
    raises InputError when there is no such module or not exactly one class.
    """
    if not re.fullmatch(r'[a-z][a-z0-9_]*_node', name):
        raise InputError(f'no node {name!r} (a node module is named <name>_node)')
    try:
        module = importlib.import_module(f'{PACKAGE}.{name}')
    except ModuleNotFoundError as exc:
        if exc.name not in (f'{PACKAGE}.{name}', PACKAGE):
            raise
        raise InputError(f'no node {name!r} (no module {PACKAGE}.{name})'
                         ) from None
    classes = [obj for obj in vars(module).values()
               if isinstance(obj, type) and issubclass(obj, Node)
               and obj.__module__ == module.__name__]
    if len(classes) != 1:
        raise InputError(f'{PACKAGE}.{name} defines '
                         f'{len(classes)} node classes, expected one')
    return classes[0]


def node_factories(argv: Sequence[str]) -> tuple[list, list[str]]:
    """
    Return one factory per node segment of ``argv``, and the process-wide ROS arguments.

    Every class is imported before any node is built: a bad name fails before
    anything joins the graph.
    """
    segments, global_args = split_container_args(list(argv))
    factories = []
    for name, args in segments:
        cls = node_class(name)
        factories.append(functools.partial(cls, cli_args=list(args),
                                           use_global_arguments=False))
    return factories, global_args


@command
def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the nodes given on the command line until SIGINT or SIGTERM."""
    argv = list(sys.argv[1:] if argv is None else argv)
    factories, global_args = node_factories(argv)
    return spin_nodes(factories, [sys.argv[0], *global_args])


if __name__ == '__main__':
    # Through the module's own name (python -m): errors then say ``node_container: error``.
    from tracker_planner.nodes.node_container import main as _main
    sys.exit(_main())
