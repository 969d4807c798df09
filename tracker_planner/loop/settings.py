"""
The nodes' settings as a simulated trial runs them: one place for the loop's schedule.

``node_parameters(name)`` reads ``config/<name>.yaml`` (the node's ``ros__parameters``)
with the trial's own overrides for that node from ``config/trial.yaml`` on top (through
``tracker_planner.trial.wiring``, the table run_trial and the launch file start the nodes
from). ``LoopSettings.from_config()`` collects them
for every node of the image -> cmd_vel chain, so the in-process loop runs on the same
camera, odometry, pose, decision, control and driver periods as the nodes, with the
same noise, timeouts and gains; nothing is copied by hand.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
from typing import Any

from tracker_planner.resources import config_path
from tracker_planner.trial.wiring import load_trial_config
import yaml

#: The nodes whose settings the closed loop uses.
LOOP_NODES = ('sim_node', 'driver_node', 'target_node', 'calibration_node', 'localizer_node',
              'tracker_node', 'planner_node', 'controller_node')


def _read_yaml(path) -> Any:
    with open(path, encoding='utf-8') as stream:
        return yaml.safe_load(stream) or {}


def node_parameters(name: str, namespace: str = '/') -> dict:
    """
    Return the parameters run_trial gives node ``name`` (file values, trial overrides on top).

    The per-trial values (scenario, seed, strategy) are not included: they come from the
    trial's description.
    """
    data = _read_yaml(config_path(f'{name}.yaml'))
    params: dict = {}
    for key, block in data.items():
        if key in (name, f'/**/{name}', f'{namespace.rstrip("/")}/{name}') and \
                isinstance(block, dict):
            params.update(block.get('ros__parameters') or {})
    for spec in load_trial_config()['nodes']:
        if spec.name == name and spec.namespace in (namespace, '/'):
            params.update(spec.params)
    for key in ('scenario', 'seed', 'strategy', 'use_sim_time'):
        params.pop(key, None)
    return params


@dataclass(frozen=True)
class LoopSettings:
    """The parameters of every node in the loop (``node_parameters`` of each)."""

    sim: dict
    driver: dict
    target: dict
    localizer: dict
    tracker: dict
    planner: dict
    controller: dict
    calibration: dict

    @classmethod
    def from_config(cls) -> 'LoopSettings':
        """Return them from the installed config files (read once per process)."""
        return _from_config()

    @classmethod
    def read(cls) -> 'LoopSettings':
        """Read them from the installed config files now."""
        return cls(node_parameters('sim_node'), node_parameters('driver_node', '/observer'),
                   node_parameters('target_node'), node_parameters('localizer_node'),
                   node_parameters('tracker_node'), node_parameters('planner_node'),
                   node_parameters('controller_node'), node_parameters('calibration_node'))


@functools.lru_cache(maxsize=1)
def _from_config() -> LoopSettings:
    return LoopSettings.read()
