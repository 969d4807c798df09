"""
The node wiring of a trial: which nodes, which params files, which overrides.

One table for ``run_trial`` (a process per node, ``python -m
tracker_planner.nodes.<name> --ros-args ...``) and ``launch/trial.launch.py``
(launch_ros ``Node`` actions): both read config/trial.yaml through
:func:`load_trial_config` and take every node's parameters from
:func:`node_wiring`, so the two cannot drift. With containers on
(trial.yaml ``containers``), the nodes naming the same ``container`` run in
one process (:func:`process_table`): ``python -m
tracker_planner.nodes.node_container`` with one ``<name> --ros-args ... --``
segment per node (:func:`container_command`, parsed back by
:func:`split_container_args`), each node keeping its own name, namespace,
params file and overrides. Plain data only: no launch, no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import importlib.util
import os
from pathlib import Path
import sys
from typing import Iterable, Mapping, Optional

from tracker_planner.errors import InputError
from tracker_planner.resources import config_path
import yaml

PACKAGE = 'tracker_planner'
#: The Fast DDS XML profile (config/) every node of a trial runs with: faster
#: discovery of a new participant, e.g. a respawned node.
DDS_PROFILE = 'fastdds.xml'
#: The variables Fast DDS reads its default profile file from (2.x, 3.x).
DDS_PROFILE_VARS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


@dataclass(frozen=True)
class NodeSpec:
    """One node process of the trial (an entry of config/trial.yaml ``nodes``)."""

    name: str
    namespace: str = '/'
    critical: bool = False
    sim_time: bool = True
    last: bool = False
    #: Niceness added in the child (os.nice, no root needed): nodes outside the
    #: image -> cmd_vel chain yield the CPU to it on a busy machine.
    nice: int = 0
    #: SCHED_RR priority (1-99) of the image -> cmd_vel chain, 0 for the normal
    #: scheduler (tracker_planner.trial.realtime).
    rt_priority: int = 0
    #: A /diagnostics status name the node reports 'ready' under once its start-up is
    #: done (planner_node: numba and scipy loaded); the clock starts after it.
    ready_status: str = ''
    #: A container name: with containers on, the nodes naming the same one run in one
    #: process on one executor (tracker_planner.nodes.node_container); '' runs alone.
    container: str = ''
    #: Parameter overrides on top of config/<name>.yaml (the trial's own settings win).
    params: dict = field(default_factory=dict, hash=False, compare=False)
    #: More overrides for a restarted process (--respawn), e.g. a faster start-up.
    restart_params: dict = field(default_factory=dict, hash=False, compare=False)
    #: Topic remappings (``-r from:=to``), e.g. a team member's /observer/... topics
    #: under its own namespace (:func:`team_nodes`).
    remap: dict = field(default_factory=dict, hash=False, compare=False)

    @property
    def fqn(self) -> str:
        """Return the fully qualified node name, e.g. ``/observer/driver_node``."""
        return self.namespace.rstrip('/') + '/' + self.name

    @property
    def label(self) -> str:
        """Return a file-name-safe label, e.g. ``observer.driver_node``."""
        return self.fqn.strip('/').replace('/', '.')


@dataclass(frozen=True)
class NodeWiring:
    """How one node is started: its params file and the overrides on top of it."""

    spec: NodeSpec
    #: config/<name>.yaml, or None when the node has none.
    params_file: Optional[str]
    #: Overrides, applied after the params file (use_sim_time first).
    overrides: dict

    def with_overrides(self, extra: dict) -> 'NodeWiring':
        """Return this wiring with ``extra`` overrides on top (e.g. restart_params)."""
        return NodeWiring(self.spec, self.params_file, {**self.overrides, **extra})


@dataclass(frozen=True)
class ProcessSpec:
    """
    One process of the trial: a node alone, or a container of several nodes.

    The scheduling of a container is that of its most demanding node: the
    lowest niceness, the highest SCHED_RR priority; it is critical (or
    started last) when one of its nodes is.
    """

    nodes: tuple
    #: The container's name; '' for a node alone.
    container: str = ''

    @property
    def name(self) -> str:
        """Return the node's name, or ``<container>_container``."""
        return f'{self.container}_container' if self.container else self.nodes[0].name

    @property
    def fqn(self) -> str:
        """Return the node's fully qualified name, or the container's name."""
        return self.name if self.container else self.nodes[0].fqn

    @property
    def label(self) -> str:
        """Return its file-name-safe label, which names its log file."""
        return self.name if self.container else self.nodes[0].label

    @property
    def title(self) -> str:
        """Return how messages name it: the node, or the container and its nodes."""
        if not self.container:
            return self.fqn
        return f'{self.name} ({", ".join(n.fqn for n in self.nodes)})'

    @property
    def critical(self) -> bool:
        """Return True when the trial ends if this process dies."""
        return any(n.critical for n in self.nodes)

    @property
    def last(self) -> bool:
        """Return True when it starts after the others."""
        return any(n.last for n in self.nodes)

    @property
    def nice(self) -> int:
        """Return the niceness of the process."""
        return min(n.nice for n in self.nodes)

    @property
    def rt_priority(self) -> int:
        """Return the SCHED_RR priority of the process (0: the normal scheduler)."""
        return max(n.rt_priority for n in self.nodes)

    @property
    def ready_statuses(self) -> list[str]:
        """Return the nodes' ready statuses (/diagnostics names), if any."""
        return [n.ready_status for n in self.nodes if n.ready_status]

    def hosts(self, name: str) -> bool:
        """Return True when it runs the node ``name`` (a node name or fqn)."""
        return any(name in (n.name, n.fqn) for n in self.nodes)


def process_table(nodes: list[NodeSpec], containers: bool) -> list[ProcessSpec]:
    """
    Return the processes that run ``nodes``, in table order.

    With ``containers``, the nodes that name the same container form one
    process, at the place of the first of them; without, and for the nodes
    that name none, each node is its own process.
    """
    out: list[ProcessSpec] = []
    groups: dict[str, list[NodeSpec]] = {}
    for spec in nodes:
        if containers and spec.container:
            if spec.container not in groups:
                groups[spec.container] = []
                out.append(ProcessSpec((), spec.container))
            groups[spec.container].append(spec)
        else:
            out.append(ProcessSpec((spec,)))
    return [ProcessSpec(tuple(groups[p.container]), p.container) if p.container else p
            for p in out]


def load_trial_config(path: Optional[str] = None) -> dict:
    """
    Read config/trial.yaml (or ``path``) into a dict, its ``nodes`` as NodeSpecs.

    Raises InputError naming the file and the field on a bad entry.
    """
    src = path or str(config_path('trial.yaml'))
    try:
        with open(src, encoding='utf-8') as stream:
            cfg = yaml.safe_load(stream) or {}
        cfg['nodes'] = [NodeSpec(**n) for n in cfg.get('nodes', [])]
    except (OSError, yaml.YAMLError, TypeError) as exc:
        raise InputError(f'{src}: cannot read the trial settings ({exc})') from None
    if not cfg['nodes']:
        raise InputError(f'{src}: nodes: empty list')
    for spec in cfg['nodes']:
        if not isinstance(spec.rt_priority, int) or not 0 <= spec.rt_priority <= 99:
            raise InputError(f'{src}: nodes: {spec.fqn}: rt_priority must be an integer in '
                             f'[0, 99] (0: normal scheduler), got {spec.rt_priority!r}')
        if not isinstance(spec.container, str) or not (
                spec.container == '' or spec.container.isidentifier()):
            raise InputError(f'{src}: nodes: {spec.fqn}: container must be a name (letters, '
                             f'digits, _), got {spec.container!r}')
    return cfg


def select_nodes(nodes: list[NodeSpec], only: Optional[Iterable[str]] = None,
                 skip: Optional[Iterable[str]] = None,
                 option: str = '--nodes') -> list[NodeSpec]:
    """
    Return the nodes to start on this host, in table order.

    ``only`` keeps, ``skip`` drops the named nodes; an entry is a node name
    (every instance, e.g. ``driver_node``) or a fully qualified name
    (``/observer/driver_node``). Raises InputError on an unknown entry or an
    empty result.
    """
    def matches(spec: NodeSpec, entries: set[str]) -> bool:
        return spec.name in entries or spec.fqn in entries

    known = {n.name for n in nodes} | {n.fqn for n in nodes}
    for entries, opt in ((only, option), (skip, '--skip-nodes')):
        unknown = sorted(set(entries or ()) - known)
        if unknown:
            raise InputError(f'{opt}: unknown node {", ".join(unknown)} (known: '
                             + ', '.join(n.fqn for n in nodes) + ')')
    chosen = [n for n in nodes if only is None or matches(n, set(only))]
    chosen = [n for n in chosen if not matches(n, set(skip or ()))]
    if not chosen:
        raise InputError(f'{option}: no node left to start')
    return chosen


#: The nodes a team runs once per member, under the member's namespace.
MEMBER_NODES = ('localizer_node', 'controller_node', 'driver_node')
#: A single observer's topics (under /observer) a team member's nodes remap to theirs.
MEMBER_TOPICS = ('odom', 'camera/image_raw', 'camera/scan', 'pose', 'cmd_vel',
                 'turret/cmd_vel', 'controller/stop', 'calibration/cmd_vel')


def member_remap(name: str, goal: bool = True) -> dict:
    """
    Return the remappings of member ``name``'s nodes: /observer/... to /<name>/...

    With ``goal``, /planner/goal to the member's own /<name>/planner/goal (planner_node
    publishes one per member of a team of several).
    """
    out = {f'/observer/{t}': f'/{name}/{t}' for t in MEMBER_TOPICS if name != 'observer'}
    if goal:
        out['/planner/goal'] = f'/{name}/planner/goal'
    return out


def team_nodes(nodes: list[NodeSpec], members: tuple) -> list[NodeSpec]:
    """
    Return the node table of a trial with the observer team ``members`` (their names).

    A single ``observer`` is the table as it is. A team (or one observer named
    otherwise, whose topics are ``/<name>/...``) runs the observer's own nodes
    (:data:`MEMBER_NODES`: localizer, controller, and the observer's driver) once per
    member, in place of the single one: in the namespace ``/<name>``, with the
    ``member`` parameter (its start, limits, sensor from the scenario), its frames and
    its topics remapped to ``/<name>/...`` (:func:`member_remap`). The tracker and the
    planner serve the whole team (they read the team from the scenario); the calibration
    runs on the first member and calibrates every member's localizer.
    """
    members = tuple(members)
    if members in ((), ('observer',)):
        return list(nodes)
    out: list[NodeSpec] = []
    for spec in nodes:
        observer_driver = spec.name == 'driver_node' and spec.namespace.strip('/') == 'observer'
        if spec.name in MEMBER_NODES and (spec.name != 'driver_node' or observer_driver):
            for name in members:
                params = dict(spec.params)
                if spec.name != 'driver_node':
                    params['member'] = name
                if spec.name == 'localizer_node':
                    params.update(odom_frame=f'{name}/odom', camera_frame=f'{name}/camera')
                remap = member_remap(name, goal=len(members) > 1)
                out.append(replace(spec, namespace=f'/{name}', params=params,
                                   remap={**spec.remap, **remap}))
        elif spec.name == 'calibration_node':
            first = members[0]
            params = dict(spec.params, camera_frame=f'{first}/camera',
                          target_nodes=['tracker_node',
                                        *(f'/{m}/localizer_node' for m in members)])
            remap = member_remap(first, goal=False)
            out.append(replace(spec, params=params, remap={**spec.remap, **remap}))
        else:
            out.append(spec)
    return out


def missing_executables(nodes: list[NodeSpec]) -> list[str]:
    """Return the node modules (tracker_planner.nodes.<name>) that are not installed."""
    missing = []
    for name in sorted({n.name for n in nodes}):
        try:
            found = importlib.util.find_spec(f'{PACKAGE}.nodes.{name}') is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            missing.append(name)
    return missing


def dds_env(environ: Mapping[str, str]) -> dict[str, str]:
    """
    Return the environment a trial adds for its nodes: config/fastdds.xml as Fast DDS profile.

    Empty when ``environ`` names a profile file already (either variable of
    DDS_PROFILE_VARS): the user's own profile wins.
    """
    if any(environ.get(var) for var in DDS_PROFILE_VARS):
        return {}
    path = str(config_path(DDS_PROFILE))
    return {var: path for var in DDS_PROFILE_VARS}


def node_wiring(spec: NodeSpec, settings: dict, bag_dir: Path,
                calibration_path: Path) -> NodeWiring:
    """
    Return the params file and overrides of one node in a trial.

    ``settings``: ``scenario_path``, ``seed``, ``strategy`` and
    ``real_time_factor``. sim_node starts paused: whoever runs the trial
    (run_trial, or the launch file's ``start_clock``) unpauses it once the
    recorder subscribes to every topic, so the bag holds the trial from its
    first simulated instant. calibration_node writes ``calibration_path``.
    """
    try:
        params_file: Optional[str] = str(config_path(f'{spec.name}.yaml'))
    except FileNotFoundError:
        params_file = None
    params: dict = {'use_sim_time': bool(spec.sim_time), **spec.params,
                    'scenario': str(settings['scenario_path'])}
    if spec.name == 'sim_node':
        params.update(seed=int(settings['seed']), start_paused=True,
                      real_time_factor=float(settings['real_time_factor']))
    elif spec.name == 'target_node':
        params['seed'] = int(settings['seed'])
    elif spec.name == 'calibration_node':
        params['output_path'] = str(calibration_path)
    elif spec.name == 'planner_node':
        params.update(strategy=str(settings['strategy']), map=str(settings.get('map', 'known')))
    elif spec.name == 'controller_node':
        params['map'] = str(settings.get('map', 'known'))
    elif spec.name == 'recorder_node':
        params.update(bag_path=str(bag_dir), scenario_file=str(settings['scenario_path']),
                      strategy=str(settings['strategy']),
                      trial_duration_s=float(settings.get('duration_s') or 0.0))
    return NodeWiring(spec, params_file, params)


def _param_text(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def node_ros_args(wiring: NodeWiring) -> list[str]:
    """Return the ``--ros-args`` part of a node's command: name, namespace, parameters."""
    spec = wiring.spec
    args = ['--ros-args', '-r', f'__node:={spec.name}', '-r', f'__ns:={spec.namespace}']
    for source, target in spec.remap.items():
        args += ['-r', f'{source}:={target}']
    if wiring.params_file:
        args += ['--params-file', wiring.params_file]
    for key, value in wiring.overrides.items():
        args += ['-p', f'{key}:={_param_text(value)}']
    return args


def node_command(wiring: NodeWiring) -> list[str]:
    """Return the argv that starts one node as ``python -m tracker_planner.nodes.<name>``."""
    return [sys.executable, '-m', f'{PACKAGE}.nodes.{wiring.spec.name}', *node_ros_args(wiring)]


#: The node runner of a container (one process, one executor, several nodes).
CONTAINER_EXECUTABLE = 'node_container'


def container_arguments(wirings: list[NodeWiring]) -> list[str]:
    """Return node_container's arguments: ``<name> --ros-args ... --`` per node."""
    args: list[str] = []
    for wiring in wirings:
        args += [wiring.spec.name, *node_ros_args(wiring), '--']
    return args


def container_command(wirings: list[NodeWiring]) -> list[str]:
    """Return the argv that starts the nodes of ``wirings`` in one node_container process."""
    return [sys.executable, '-m', f'{PACKAGE}.nodes.{CONTAINER_EXECUTABLE}',
            *container_arguments(wirings)]


def process_command(wirings: list[NodeWiring], container: bool) -> list[str]:
    """Return the argv of one process: a container, or the single node of ``wirings``."""
    if container:
        return container_command(wirings)
    (wiring,) = wirings
    return node_command(wiring)


def split_container_args(argv: list[str]) -> tuple[list[tuple[str, list[str]]], list[str]]:
    """
    Parse node_container's arguments into ``(node name, its ROS arguments)`` pairs.

    Each node is ``<name> [--ros-args ... --]`` (the last ``--`` may be left
    out); a ``--ros-args ...`` section after a terminated node, without a
    name, is returned as the process-wide arguments (second item). Raises
    InputError naming the argument at fault.
    """
    nodes: list[tuple[str, list[str]]] = []
    i = 0
    while i < len(argv):
        name = argv[i]
        if name == '--ros-args' and nodes:
            return nodes, list(argv[i:])
        if not name.isidentifier():
            raise InputError(f'argument {i + 1}: expected a node name '
                             f'(e.g. planner_node), got {name!r}')
        i += 1
        args: list[str] = []
        if i < len(argv) and argv[i] == '--ros-args':
            end = argv.index('--', i) if '--' in argv[i:] else len(argv)
            args, i = list(argv[i:end]), end + 1
        nodes.append((name, args))
    if not nodes:
        raise InputError('no node to run (arguments: <name> '
                         '[--ros-args ... --] per node)')
    return nodes, []


def launch_node_kwargs(wiring: NodeWiring, prefix: Optional[str] = None) -> dict:
    """
    Return the keyword arguments of a launch_ros ``Node`` action for one node.

    The same params file and overrides as :func:`node_command`; ``prefix``
    (e.g. ``chrt -r 12``, tracker_planner.trial.realtime.launch_prefix) goes
    in front of the executable.
    """
    spec = wiring.spec
    parameters: list = [wiring.params_file] if wiring.params_file else []
    parameters.append(dict(wiring.overrides))
    return {'package': PACKAGE, 'executable': spec.name, 'name': spec.name,
            'namespace': spec.namespace, 'parameters': parameters, 'output': 'screen',
            'prefix': prefix, 'respawn': False, 'remappings': list(spec.remap.items())}


def launch_container_kwargs(wirings: list[NodeWiring], label: str,
                            prefix: Optional[str] = None) -> dict:
    """
    Return the launch_ros ``Node`` keyword arguments of a container process.

    The executable is node_container with :func:`container_arguments`; no
    ``name``, ``namespace`` or ``parameters``: launch_ros would pass them to
    the whole process, and every node there has its own.
    """
    return {'package': PACKAGE, 'executable': CONTAINER_EXECUTABLE, 'exec_name': label,
            'arguments': container_arguments(wirings), 'output': 'screen', 'prefix': prefix,
            'respawn': False}


#: The launch file's arguments: name -> (default, description). '' takes config/trial.yaml.
LAUNCH_ARGUMENTS = {
    'scenario': ('', 'scenario name or YAML file ("" = config/trial.yaml)'),
    'strategy': ('', 'planner strategy ("" = config/trial.yaml)'),
    'seed': ('', 'simulator and target seed ("" = config/trial.yaml)'),
    'real_time_factor': ('', 'simulated seconds per wall second ("" = config/trial.yaml)'),
    'bag': ('trial_bag', 'rosbag2 folder to record (must not exist); calibration.yaml '
                         'is written next to it'),
    'realtime': ('false', 'SCHED_RR (chrt -r) for the image -> cmd_vel chain'),
    'containers': ('', 'true: the nodes that name a container run in one process '
                       '(node_container); "" = config/trial.yaml'),
}


def _launch_number(values: dict, key: str, kind: type, default):
    text = str(values.get(key) or '').strip()
    if not text:
        return kind(default)
    try:
        return kind(text)
    except ValueError:
        raise InputError(f'launch argument {key}: not a number: {text!r}') from None


def _launch_flag(values: dict, key: str, default: bool) -> bool:
    text = str(values.get(key) or '').strip().lower()
    if not text:
        return default
    if text not in ('true', '1', 'yes', 'false', '0', 'no'):
        raise InputError(f'launch argument {key}: expected true or false, got {text!r}')
    return text in ('true', '1', 'yes')


def launch_entries(values: dict,
                   environ: Optional[Mapping[str, str]] = None) -> list[tuple[str, dict]]:
    """
    Return the launch file's actions as plain data, from its argument values (strings).

    One ``('node', kwargs)`` per process of config/trial.yaml (launch_ros
    ``Node`` keyword arguments from :func:`launch_node_kwargs`, or
    :func:`launch_container_kwargs` for a container: the same wiring as
    run_trial's), then ``('process', kwargs)`` (``ExecuteProcess``)
    for ``start_clock``, which unpauses sim_node once the recorder has
    subscribed to every topic, as run_trial does. Each gets the
    :func:`dds_env` of ``environ`` (default: this process's environment).
    """
    from tracker_planner.resources import resolve_scenario
    from tracker_planner.trial.realtime import launch_prefix
    cfg = load_trial_config()
    name = str(values.get('scenario') or cfg['scenario'])
    scenario = Path(resolve_scenario(name))
    if not scenario.is_file():
        raise InputError(f'launch argument scenario: no scenario file or name {name!r}')
    from tracker_planner.scenario import load_scenario
    # A team scenario (observers:): every member's localizer, controller and driver.
    cfg['nodes'] = team_nodes(cfg['nodes'], load_scenario(str(scenario)).team_names)
    settings = {'scenario_path': str(scenario.resolve()),
                'strategy': str(values.get('strategy') or cfg['strategy']),
                'seed': _launch_number(values, 'seed', int, cfg['seed']),
                'real_time_factor': _launch_number(values, 'real_time_factor', float,
                                                   cfg['real_time_factor'])}
    from tracker_planner.strategies import check_params
    try:
        check_params(settings['strategy'], {})  # a plugin (module:attr, entry point) too
    except InputError as exc:
        raise InputError(f'launch argument strategy: {exc}') from None
    realtime = _launch_flag(values, 'realtime', False)
    containers = _launch_flag(values, 'containers', bool(cfg.get('containers', False)))
    bag = Path(str(values.get('bag') or LAUNCH_ARGUMENTS['bag'][0])).absolute()
    # The Fast DDS profile, as run_trial sets it (launch's additional_env).
    env = dds_env(os.environ if environ is None else environ)
    entries = []
    for proc in process_table(cfg['nodes'], containers):
        wirings = [node_wiring(spec, settings, bag, bag.parent / 'calibration.yaml')
                   for spec in proc.nodes]
        prefix = launch_prefix(proc.nice, proc.rt_priority, realtime)
        kwargs = (launch_container_kwargs(wirings, proc.label, prefix) if proc.container
                  else launch_node_kwargs(wirings[0], prefix))
        entries.append(('node', {**kwargs, 'additional_env': env}))
    entries.append(('process', {'cmd': [sys.executable, '-m', f'{PACKAGE}.commands.start_clock'],
                                'name': 'start_clock', 'output': 'screen',
                                'additional_env': env}))
    return entries
