"""
run_trial: a full simulated trial, every node its own process over DDS, recorded as a rosbag2.

Starts the recorder, the GUI, both drivers, the target, calibration, localizer,
tracker, planner and controller, then the simulator (config/trial.yaml, wired
by tracker_planner.trial.wiring as launch/trial.launch.py is); waits for the
node graph (no fixed sleeps); runs ``--duration`` simulated seconds following
/clock with a progress bar; stops every process (SIGINT, then SIGTERM, then
SIGKILL); and writes ``bag/``, ``summary.json`` and ``trial.png`` into
``--out``. Node logs go to ``<out>/logs/``. The phases are in
tracker_planner.trial.supervisor.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import random
import signal
import sys
import time

from tracker_planner.cli import ArgumentParser, command, positive_float
from tracker_planner.errors import InputError
from tracker_planner.resources import resolve_scenario
from tracker_planner.scenario import load_scenario
from tracker_planner.trial import output, supervisor
from tracker_planner.trial.processes import run_phase_usage
from tracker_planner.trial.wiring import (load_trial_config, missing_executables, select_nodes,
                                          team_nodes)

EPILOG = """\
multi-host trials:
  --nodes and --skip-nodes start one host's share of the node table (config/trial.yaml).
  An entry is a node name (every instance: driver_node) or a fully qualified name
  (/observer/driver_node). Every host runs run_trial with the same --domain-id (required
  then), --scenario, --strategy, --seed and --duration, and --discovery-range subnet (or
  ROS_STATIC_PEERS in the environment). Each host waits until the whole table is in the
  graph; the host that runs sim_node starts the clock, the one that runs recorder_node
  writes the bag and the report (the others write summary.json with the trial block only).
  Example: run_trial --domain-id 7 --discovery-range subnet --nodes sim_node,driver_node
"""


def _node_list(text: str) -> list[str]:
    """Parse a comma-separated node list (an argparse type)."""
    return [part.strip() for part in text.split(',') if part.strip()]


def build_parser() -> ArgumentParser:
    """Return the command-line parser."""
    p = ArgumentParser(prog='run_trial', description=__doc__.split('\n')[1], epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--scenario', default=None,
                   help='scenario name or YAML file (default from config/trial.yaml: default)')
    p.add_argument('--strategy', default=None,
                   help='planner strategy: a name, a plugin entry point or module:attr '
                        '(default from config/trial.yaml)')
    p.add_argument('--map', choices=('known', 'scan'), default=None,
                   help="known: the planner and controller read the scenario's obstacles "
                        '(default); scan: only what the scan has shown (map-free)')
    p.add_argument('--duration', type=positive_float, default=None, metavar='S',
                   help='simulated seconds to run (default 50)')
    p.add_argument('--real-time-factor', type=positive_float, default=None, metavar='X',
                   help='simulated seconds per wall second (default 1.0)')
    p.add_argument('--seed', type=int, default=None, help='simulator seed (default 0)')
    p.add_argument('--observers', type=int, default=None, metavar='K',
                   help="a team of K observers (paper Sec. 5): the scenario's observers: "
                        'list cut to K, or extended with observers at free starts seeded by '
                        '--seed (as evaluate --observers); default: the team of the scenario. '
                        'Each member runs its own localizer, controller and driver under '
                        '/<name>; the planner publishes /<name>/planner/goal per member')
    p.add_argument('--out', default='trial_out', metavar='DIR',
                   help='output folder: bag/, summary.json, trial.png, logs/ (default '
                        'trial_out); refused if it exists, unless --overwrite')
    p.add_argument('--overwrite', action='store_true',
                   help='replace the previous trial in --out (its bag, summary, picture, logs)')
    p.add_argument('--respawn', action='store_true',
                   help='restart a node that dies (sim_node and recorder_node end the trial)')
    p.add_argument('--domain-id', type=int, default=None, metavar='N',
                   help='ROS_DOMAIN_ID to use (default: a fresh random one in 1..101)')
    p.add_argument('--nodes', type=_node_list, default=None, metavar='LIST',
                   help='start only these nodes of the table (comma-separated names or fully '
                        'qualified names): the share of one host in a multi-host trial (below)')
    p.add_argument('--skip-nodes', type=_node_list, default=None, metavar='LIST',
                   help='start every node of the table but these (they run on another host)')
    p.add_argument('--discovery-range', choices=supervisor.DISCOVERY_RANGES,
                   default='localhost', help='ROS_AUTOMATIC_DISCOVERY_RANGE of the nodes '
                   '(default localhost; subnet for a multi-host trial)')
    p.add_argument('--no-realtime', action='store_true',
                   help='keep the image -> cmd_vel chain on the normal scheduler (default: '
                        'SCHED_RR when permitted, config/trial.yaml realtime)')
    p.add_argument('--containers', action=argparse.BooleanOptionalAction, default=None,
                   help='run the nodes that name a container in config/trial.yaml (the '
                        'image -> cmd_vel chain) in one process each, on one executor '
                        '(default: config/trial.yaml containers); --respawn then restarts '
                        'a dead container with all its nodes')
    p.add_argument('--no-plot', action='store_true', help='skip trial.png')
    p.add_argument('--gif', action='store_true', help='also write an animated trial.gif')
    p.add_argument('--config', default=None, help='trial settings YAML (default '
                   'config/trial.yaml)')
    return p


def trial_settings(args: argparse.Namespace, cfg: dict) -> tuple[dict, object]:
    """Return the trial's settings (config/trial.yaml, the options on top) and its scenario."""
    settings = {k: v for k, v in cfg.items() if k != 'nodes'}
    for key, value in (('scenario', args.scenario), ('strategy', args.strategy),
                       ('map', args.map),
                       ('duration_s', args.duration),
                       ('real_time_factor', args.real_time_factor), ('seed', args.seed)):
        if value is not None:
            settings[key] = value
    if args.no_realtime:
        settings['realtime'] = False
    if args.containers is not None:
        settings['containers'] = args.containers
    if not 0 <= int(settings['seed']) < 2**31:
        raise InputError(f'--seed: must be in [0, 2^31), got {settings["seed"]}')
    if not 0 < float(settings['duration_s']) <= 1e6:
        raise InputError(f'--duration: must be in (0, 1e6] s, got {settings["duration_s"]}')
    if not 0 < float(settings['real_time_factor']) <= 1e3:
        raise InputError('--real-time-factor: must be in (0, 1000], got '
                         f'{settings["real_time_factor"]}')
    scenario_path = resolve_scenario(str(settings['scenario']))
    scenario = load_scenario(scenario_path)
    settings['scenario_path'] = str(Path(scenario_path).resolve())
    if args.observers is not None:
        if not 1 <= args.observers <= 16:
            raise InputError(f'--observers: must be in [1, 16], got {args.observers}')
        from tracker_planner.mapgen import with_observers
        try:
            team = with_observers(scenario, args.observers, int(settings['seed']))
        except ValueError as exc:
            raise InputError(f'--observers: {exc}') from None
        if team.team_names != scenario.team_names:
            # The nodes read the team from a scenario file: the trial writes its own.
            settings['team_scenario'] = team
        scenario = team
    if len(scenario.team) > 1 and str(settings.get('map', 'known')) == 'scan':
        raise InputError(f'--map scan: the map-free mode drives one observer; scenario '
                         f'{scenario.name} has a team of {len(scenario.team)}')
    from tracker_planner.strategies import check_params
    try:
        check_params(str(settings['strategy']), {})  # a plugin is imported and checked
    except InputError as exc:
        raise InputError(f'--strategy: {exc}') from None
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise InputError(f'--domain-id: must be in [0, 232], got {args.domain_id}')
    if args.domain_id is None and (args.nodes is not None or args.skip_nodes is not None):
        raise InputError('--nodes/--skip-nodes: need --domain-id (every host of the trial '
                         'must use the same one)')
    settings['domain_id'] = (args.domain_id if args.domain_id is not None
                             else random.SystemRandom().randint(1, 101))
    settings['discovery_range'] = args.discovery_range
    return settings, scenario


def write_team_scenario(source: Path, team, path: Path) -> Path:
    """
    Write ``source`` (a scenario YAML file) with the ``observers:`` list of ``team``.

    The members kept from the file keep their entries; an added member is a copy of
    the last one with its own name and start (``mapgen.with_observers``). Returns the
    path written (the trial's scenario: every node reads the team from it).
    """
    import yaml
    with open(source, encoding='utf-8') as stream:
        data = yaml.safe_load(stream)
    raw = list(data.pop('observers', None) or [dict(data.pop('observer'), name='observer')])
    data.pop('observer', None)
    members = []
    for i, member in enumerate(team.team):
        entry = dict(raw[min(i, len(raw) - 1)])
        entry['name'] = member.name
        if member.start is not None:
            entry['start'] = [float(v) for v in member.start]
        members.append(entry)
    data['observers'] = members
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding='utf-8')
    written = load_scenario(str(path))
    if written.team_names != team.team_names:
        raise InputError(f'{path}: the team written is not the team of the trial')
    return path


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


@command
def main(argv=None) -> int:
    """Run the command (see --help)."""
    args = build_parser().parse_args(argv)
    out = Path(args.out)
    output.check_output(out, args.overwrite)  # first: a bad --out is refused before anything
    cfg = load_trial_config(args.config)
    settings, scenario = trial_settings(args, cfg)
    # A team: every member's localizer, controller and driver (wiring.team_nodes).
    cfg['nodes'] = team_nodes(cfg['nodes'], scenario.team_names)
    local = select_nodes(cfg['nodes'], args.nodes, args.skip_nodes)
    remote = [n for n in cfg['nodes'] if n not in local]
    missing = missing_executables(local)
    if missing:
        raise InputError('missing node executables: ' + ', '.join(missing)
                         + ' (no module tracker_planner.nodes.<name>; the trial needs all '
                           f'{len({n.name for n in local})} of them)')
    output.prepare_output(out, args.overwrite)
    team = settings.pop('team_scenario', None)
    if team is not None:
        settings['scenario_path'] = str(write_team_scenario(
            Path(settings['scenario_path']), team, out / 'scenario.yaml').resolve())

    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    say = supervisor.say
    say(f'scenario {scenario.name}, strategy {settings["strategy"]}, '
        f'{settings["duration_s"]:g} s at x{settings["real_time_factor"]:g}, seed '
        f'{settings["seed"]}, ROS_DOMAIN_ID {settings["domain_id"]}, output {out}'
        + (f'; {", ".join(n.fqn for n in remote)} run elsewhere' if remote else ''))
    trial = supervisor.Trial(settings, local, out, args.respawn, remote=remote)
    wall0 = time.monotonic()
    try:
        code = trial.run()
    finally:
        signal.signal(signal.SIGTERM, previous)
    say('all processes stopped; writing the report')
    wall_s = time.monotonic() - wall0
    if trial.failure:
        say(trial.failure)
    record = {'wall_s': round(wall_s, 2), 'domain_id': settings['domain_id'],
              'seed': settings['seed'], 'real_time_factor': settings['real_time_factor'],
              'requested_duration_s': settings['duration_s'],
              'completed': code == 0, 'failure': trial.failure,
              'restarts': {n.fqn: c.restarts for c in trial.children if c.restarts
                           for n in c.spec.nodes},
              'pids': sorted(trial.pids), 'usage': trial.final_usage,
              'run_usage': run_phase_usage(trial.run_usage, trial.final_usage)}
    if any(n.name == 'recorder_node' for n in remote):
        record['nodes'] = [n.fqn for c in trial.children for n in c.spec.nodes]
        path = output.write_summary(out, {'trial': record})
        print(f'wrote {path} (the share of this host; recorder_node runs elsewhere and writes '
              f'the bag and the report; trial {wall_s:.1f} s wall)')
        return code
    if not (trial.bag_dir / 'metadata.yaml').is_file():
        say(f'no bag was written in {trial.bag_dir}')
        return code or supervisor.EXIT_TRIAL_FAILED
    from tracker_planner.trial.report import format_summary, write_report
    summary = write_report(trial.bag_dir, out, scenario=scenario,
                           strategy=settings['strategy'], plot=not args.no_plot,
                           gif=args.gif, map_mode=str(settings.get('map', 'known')))
    summary['trial'] = record
    output.write_summary(out, summary)
    print(format_summary(summary))
    print(f'wrote {out / "bag"}, {out / "summary.json"}'
          + ('' if args.no_plot else f', {out / "trial.png"}')
          + (f', {out / "trial.gif"}' if args.gif else '')
          + f' (trial {wall_s:.1f} s, total {time.monotonic() - supervisor.START_S:.1f} s '
            'wall)')
    return code


if __name__ == '__main__':
    sys.exit(main())
