"""
start_clock: start a launched trial's clock once every node is up (launch/trial.launch.py).

sim_node starts paused in a trial (tracker_planner.trial.wiring). This waits,
as run_trial does, until every node of config/trial.yaml is in the node graph,
the recorder subscribes to every published topic and the ready statuses say
'ready'; then it unpauses sim_node and exits 0 at the first /clock (1 when a
node is missing or no clock comes, with the reason on one line). It joins the
domain and discovery range of its environment, like the launched nodes.
"""

from __future__ import annotations

import os
from pathlib import Path
import sys

from tracker_planner.cli import ArgumentParser, command
from tracker_planner.trial import supervisor
from tracker_planner.trial.wiring import load_trial_config


def build_parser() -> ArgumentParser:
    """Return the command-line parser."""
    p = ArgumentParser(prog='start_clock', description=__doc__.split('\n')[1])
    p.add_argument('--config', default=None, help='trial settings YAML (default '
                   'config/trial.yaml: its node list and time-outs)')
    return p


@command
def main(argv=None) -> int:
    """Run the command (see --help)."""
    args = build_parser().parse_args(argv)
    cfg = load_trial_config(args.config)
    settings = {k: v for k, v in cfg.items() if k != 'nodes'}
    settings.update(domain_id=int(os.environ.get('ROS_DOMAIN_ID') or 0), realtime=False)
    gate = supervisor.Trial(settings, [], Path('.'), respawn=False, remote=cfg['nodes'],
                            unpause_sim=True, prog='start_clock', env=dict(os.environ))
    gate.open_monitor()
    try:
        ok = gate.start_up([])
    finally:
        gate.monitor.close()
    if not ok:
        supervisor.say(gate.failure or 'the clock did not start', 'start_clock')
        return supervisor.EXIT_TRIAL_FAILED
    supervisor.say(f'{gate.sim_fqn} runs: /clock at {gate.monitor.clock_s:.2f} s',
                   'start_clock')
    return 0


if __name__ == '__main__':
    sys.exit(main())
