"""
run_trial: a full simulated trial, every node its own process over DDS, recorded as a rosbag2.

Starts the recorder, the GUI, both drivers, the target, calibration, localizer,
tracker, planner and controller, then the simulator; waits for the node graph
(rclpy graph API, no fixed sleeps); runs ``--duration`` simulated seconds
following /clock with a progress bar; stops every process (SIGINT, then
SIGTERM, then SIGKILL); and writes ``bag/``, ``summary.json`` and ``trial.png``
into ``--out``. Node logs go to ``<out>/logs/``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import importlib.util
import json
import os
from pathlib import Path
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from typing import Optional

from tracker_planner.cli import ArgumentParser, command, positive_float
from tracker_planner.errors import InputError
from tracker_planner.resources import config_path, resolve_scenario
from tracker_planner.scenario import load_scenario
import yaml

#: What --overwrite may remove from an existing output folder (nothing else).
OUTPUT_ENTRIES = ('bag', 'summary.json', 'trial.png', 'trial.gif', 'logs', 'calibration.yaml')
EXIT_TRIAL_FAILED = 1


@dataclass(frozen=True)
class NodeSpec:
    """One node process of the trial (from config/trial.yaml)."""

    name: str
    namespace: str = '/'
    critical: bool = False
    sim_time: bool = True
    last: bool = False
    #: Niceness added in the child (os.nice, no root needed): nodes outside the
    #: image -> cmd_vel chain yield the CPU to it on a busy machine.
    nice: int = 0
    #: SCHED_RR priority (1-99) of the image -> cmd_vel chain, 0 for the normal
    #: scheduler. Set on every thread once the graph is up (after the start-up
    #: imports), at spawn for a restarted node; needs CAP_SYS_NICE or an rtprio
    #: rlimit, else the node keeps its niceness (one warning). --no-realtime: off.
    rt_priority: int = 0
    #: A /diagnostics status name the node reports 'ready' under once its start-up is
    #: done (planner_node: numba and scipy loaded); the clock starts after it.
    ready_status: str = ''
    #: Parameter overrides on top of config/<name>.yaml (the trial's own settings win).
    params: dict = field(default_factory=dict, hash=False, compare=False)
    #: More overrides for a restarted process (--respawn), e.g. a faster start-up.
    restart_params: dict = field(default_factory=dict, hash=False, compare=False)

    @property
    def fqn(self) -> str:
        """Return the fully qualified node name, e.g. ``/observer/driver_node``."""
        return self.namespace.rstrip('/') + '/' + self.name

    @property
    def label(self) -> str:
        """Return a file-name-safe label, e.g. ``observer.driver_node``."""
        return self.fqn.strip('/').replace('/', '.')


@dataclass
class Child:
    """A running node process."""

    spec: NodeSpec
    cmd: list[str]
    log_path: Path
    #: The command of a restart (spec.restart_params on top); None: cmd.
    restart_cmd: Optional[list[str]] = None
    proc: Optional[subprocess.Popen] = None
    restarts: int = 0
    reported: bool = False
    pids: list[int] = field(default_factory=list)
    boost_until: float = 0.0

    def start(self, env: dict, realtime: bool = False) -> None:
        """
        Start (or restart) the process in its own session, logging to its file.

        ``realtime``: start it under SCHED_RR at ``spec.rt_priority`` (a
        restarted chain node; failing that, the niceness boost below).
        """
        nice = int(self.spec.nice)
        rt = int(self.spec.rt_priority) if realtime else 0
        # A restarted node starts RESPAWN_BOOST niceness steps ahead of its peers for
        # RESPAWN_BOOST_S (tracking must resume within 2 s on a busy machine); check_children
        # then renices it back. A negative niceness needs CAP_SYS_NICE: else no boost.
        boost = RESPAWN_BOOST if self.restarts else 0
        self.boost_until = time.monotonic() + RESPAWN_BOOST_S if boost else 0.0

        def preexec() -> None:
            _die_with_parent()
            if rt:
                try:
                    os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(rt))
                    os.nice(nice)
                    return
                except OSError:
                    pass
            try:
                os.nice(nice - boost)
            except OSError:
                os.nice(nice)
        cmd = self.restart_cmd if self.restarts and self.restart_cmd else self.cmd
        with open(self.log_path, 'ab') as log:
            self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log,
                                         stderr=subprocess.STDOUT, env=env,
                                         start_new_session=True, preexec_fn=preexec)
        self.pids.append(self.proc.pid)

    def alive(self) -> bool:
        """Return True while the process runs."""
        return self.proc is not None and self.proc.poll() is None

    def signal(self, sig: int) -> None:
        """Send sig to the process group (the node and anything it started)."""
        if self.proc is None:
            return
        try:
            os.killpg(self.proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def log_tail(self, lines: int = 3) -> str:
        """Return the last lines of the node's log, on one line."""
        try:
            text = self.log_path.read_text(encoding='utf-8', errors='replace')
        except OSError:
            return ''
        tail = [ln.strip() for ln in text.strip().splitlines()[-lines:]]
        return ' | '.join(t for t in tail if t)


#: Niceness steps a restarted node gets ahead of its configured value, and for how long (s).
RESPAWN_BOOST = 5
RESPAWN_BOOST_S = 10.0


def _load_libc():
    """Return libc through ctypes (loaded in the parent, never after fork), or None."""
    try:
        import ctypes
        return ctypes.CDLL('libc.so.6', use_errno=True)
    except (OSError, ImportError):
        return None


_LIBC = _load_libc() if sys.platform.startswith('linux') else None


def _die_with_parent() -> None:
    """
    In the child before exec: get SIGTERM when run_trial dies (Linux prctl).

    The nodes run in their own sessions (so a terminal's Ctrl-C reaches only
    run_trial, which stops them in order); this makes sure that even a
    SIGKILLed run_trial leaves no node behind. Only a plain system call runs
    here (fork in a threaded parent).
    """
    if _LIBC is not None:
        _LIBC.prctl(1, 15, 0, 0, 0)  # PR_SET_PDEATHSIG, SIGTERM


def load_trial_config(path: Optional[str] = None) -> dict:
    """Read config/trial.yaml (or ``path``) into a dict with the node list as NodeSpecs."""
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
    return cfg


def build_parser() -> ArgumentParser:
    """Return the command-line parser."""
    p = ArgumentParser(prog='run_trial', description=__doc__.split('\n')[1])
    p.add_argument('--scenario', default=None,
                   help='scenario name or YAML file (default from config/trial.yaml: default)')
    p.add_argument('--strategy', default=None,
                   help='planner strategy (default from config/trial.yaml)')
    p.add_argument('--duration', type=positive_float, default=None, metavar='S',
                   help='simulated seconds to run (default 50)')
    p.add_argument('--real-time-factor', type=positive_float, default=None, metavar='X',
                   help='simulated seconds per wall second (default 1.0)')
    p.add_argument('--seed', type=int, default=None, help='simulator seed (default 0)')
    p.add_argument('--out', default='trial_out', metavar='DIR',
                   help='output folder: bag/, summary.json, trial.png, logs/ (default '
                        'trial_out); refused if it exists, unless --overwrite')
    p.add_argument('--overwrite', action='store_true',
                   help='replace the previous trial in --out (its bag, summary, picture, logs)')
    p.add_argument('--respawn', action='store_true',
                   help='restart a node that dies (sim_node and recorder_node end the trial)')
    p.add_argument('--domain-id', type=int, default=None, metavar='N',
                   help='ROS_DOMAIN_ID to use (default: a fresh random one in 1..101)')
    p.add_argument('--no-realtime', action='store_true',
                   help='keep the image -> cmd_vel chain on the normal scheduler (default: '
                        'SCHED_RR when permitted, config/trial.yaml realtime)')
    p.add_argument('--no-plot', action='store_true', help='skip trial.png')
    p.add_argument('--gif', action='store_true', help='also write an animated trial.gif')
    p.add_argument('--config', default=None, help='trial settings YAML (default '
                   'config/trial.yaml)')
    return p


def missing_executables(nodes: list[NodeSpec]) -> list[str]:
    """Return the node modules (tracker_planner.nodes.<name>) that are not installed."""
    missing = []
    for name in sorted({n.name for n in nodes}):
        try:
            found = importlib.util.find_spec(f'tracker_planner.nodes.{name}') is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            missing.append(name)
    return missing


def check_output(out: Path, overwrite: bool) -> None:
    """
    Refuse an output folder that exists (without ``overwrite``) or cannot be written.

    Has no side effects; raises InputError with one clear line.
    """
    if (out.exists() or out.is_symlink()) and not overwrite:
        raise InputError(f'{out}: output folder exists already; pass --overwrite to replace '
                         'the previous trial, or choose another --out')
    if out.exists() and not out.is_dir():
        raise InputError(f'{out}: exists and is not a folder')
    probe = out.absolute()
    while not probe.exists():
        probe = probe.parent
    problem = None if probe.is_dir() else f'{probe} is not a folder'
    if problem is None:
        try:  # os.access is no proof (root, read-only mounts): really write a file
            with tempfile.TemporaryFile(dir=probe):
                pass
        except OSError as exc:
            problem = f'cannot write in {probe}: {exc.strerror or exc}'
    if problem:
        raise InputError(f'{out}: output folder is not writable ({problem})')


def prepare_output(out: Path, overwrite: bool) -> None:
    """
    Create the output folder, or clear a previous trial from it with ``overwrite``.

    Raises InputError when it exists without ``overwrite``, is not a folder,
    or is not writable. Only the entries a trial writes are removed.
    """
    check_output(out, overwrite)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / '.run_trial_write_test'
        probe.write_bytes(b'')
        probe.unlink()
    except OSError as exc:
        raise InputError(f'{out}: output folder is not writable '
                         f'({exc.strerror or exc})') from None
    for entry in OUTPUT_ENTRIES:
        path = out / entry
        try:
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            elif path.exists() or path.is_symlink():
                path.unlink()
        except OSError as exc:
            raise InputError(f'{path}: cannot remove the previous trial '
                             f'({exc.strerror or exc})') from None
    (out / 'logs').mkdir()


def node_command(spec: NodeSpec, params: dict) -> list[str]:
    """Return the argv that starts one node as ``python -m tracker_planner.nodes.<name>``."""
    cmd = [sys.executable, '-m', f'tracker_planner.nodes.{spec.name}', '--ros-args',
           '-r', f'__node:={spec.name}', '-r', f'__ns:={spec.namespace}']
    try:
        cmd += ['--params-file', str(config_path(f'{spec.name}.yaml'))]
    except FileNotFoundError:
        pass
    if spec.sim_time:
        cmd += ['-p', 'use_sim_time:=true']
    for key, value in params.items():
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, float):
            text = repr(value)
        else:
            text = str(value)
        cmd += ['-p', f'{key}:={text}']
    return cmd


def node_params(spec: NodeSpec, settings: dict, bag_dir: Path) -> dict:
    """Per-node parameter overrides: the trial's scenario everywhere, plus specifics."""
    params: dict = dict(spec.params)
    params['scenario'] = settings['scenario_path']
    if spec.name == 'sim_node':
        # Paused until run_trial has seen the recorder subscribe to every topic
        # (Trial.start_clock); then it waits for the DDS matches itself.
        params.update(seed=int(settings['seed']), start_paused=True,
                      real_time_factor=float(settings['real_time_factor']))
    elif spec.name == 'target_node':
        params['seed'] = int(settings['seed'])
    elif spec.name == 'calibration_node':
        params['output_path'] = str(bag_dir.parent / 'calibration.yaml')
    elif spec.name == 'planner_node':
        params['strategy'] = settings['strategy']
    elif spec.name == 'recorder_node':
        params.update(bag_path=str(bag_dir), scenario_file=settings['scenario_path'],
                      strategy=settings['strategy'])
    return params


class Progress:
    """A progress bar on stderr (a line every 10% when stderr is not a terminal)."""

    def __init__(self, total_s: float) -> None:
        self.total_s = total_s
        self.tty = sys.stderr.isatty()
        self.last_decile = -1
        self.wall0 = time.monotonic()

    def update(self, done_s: float) -> None:
        """Show ``done_s`` of ``total_s`` simulated seconds."""
        frac = max(0.0, min(1.0, done_s / self.total_s))
        wall = time.monotonic() - self.wall0
        rtf = done_s / wall if wall > 0 else 0.0
        text = (f'[{"#" * int(frac * 30):<30}] {done_s:6.1f}/{self.total_s:.1f} s sim, '
                f'{wall:5.1f} s wall, x{rtf:.2f}')
        try:
            if self.tty:
                sys.stderr.write('\r' + text)
                sys.stderr.flush()
            elif int(frac * 10) > self.last_decile:
                self.last_decile = int(frac * 10)
                sys.stderr.write(text + '\n')
        except (OSError, ValueError):
            pass

    def close(self) -> None:
        """End the bar's line."""
        if self.tty:
            try:
                sys.stderr.write('\n')
            except (OSError, ValueError):
                pass


_T0 = time.monotonic()


def say(text: str) -> None:
    """Write one status line to stderr, with the wall time since start."""
    try:  # a closed stderr (dead parent pipe) must not stop the shutdown
        sys.stderr.write(f'run_trial [{time.monotonic() - _T0:5.1f} s]: {text}\n')
        sys.stderr.flush()
    except (OSError, ValueError):
        pass


class Trial:
    """Start, watch and stop the node processes of one trial."""

    def __init__(self, settings: dict, nodes: list[NodeSpec], out: Path,
                 respawn: bool) -> None:
        self.settings = settings
        self.out = out
        self.bag_dir = out / 'bag'
        self.respawn = respawn
        #: SCHED_RR for the chain nodes (trial.yaml ``realtime``, run_trial --no-realtime);
        #: False after the first refusal.
        self.realtime = bool(settings.get('realtime', False))
        self.env = dict(os.environ)
        self.env['ROS_DOMAIN_ID'] = str(settings['domain_id'])
        self.env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.env['PYTHONUNBUFFERED'] = '1'
        self.children = []
        for n in nodes:
            params = node_params(n, settings, self.bag_dir)
            self.children.append(Child(
                n, node_command(n, params), out / 'logs' / f'{n.label}.log',
                node_command(n, {**params, **n.restart_params}) if n.restart_params else None))
        self.failure: Optional[str] = None
        self.monitor = None
        self.final_usage: dict = {}
        self.run_usage: dict = {}

    @property
    def pids(self) -> list[int]:
        """Return every process id this trial started (restarts included)."""
        return [pid for c in self.children for pid in c.pids]

    # ----------------------------------------------------------------- phases
    def run(self) -> int:
        """Run the whole trial; return 0, or EXIT_TRIAL_FAILED with self.failure set."""
        os.environ['ROS_DOMAIN_ID'] = self.env['ROS_DOMAIN_ID']
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        from tracker_planner.nodes.trial_monitor import TrialMonitor
        self.monitor = TrialMonitor()
        try:
            # All at once ('last' ones at the end): the trial's clock starts only once
            # the recorder subscribes to every topic, so nothing is missed.
            order = sorted(self.children, key=lambda c: c.spec.last)
            say(f'starting {len(order)} nodes: {", ".join(c.spec.fqn for c in order)}')
            for child in order:
                child.start(self.env)
            if not self.wait_for_graph(order):
                return EXIT_TRIAL_FAILED
            self.wait_for_recorder()
            if not self.wait_for_ready(order):
                return EXIT_TRIAL_FAILED
            self.apply_realtime(order)
            if not self.start_clock() or not self.wait_for_clock():
                return EXIT_TRIAL_FAILED
            self.monitor.spin_once(0.0)
            say(f'all {len(self.children)} nodes are up; running '
                f'{self.settings["duration_s"]:g} s of simulated time')
            self.run_usage = self.usage()
            if not self.follow_clock():
                return EXIT_TRIAL_FAILED
            return 0
        except KeyboardInterrupt:
            self.failure = 'interrupted'
            return 130
        finally:
            self.stop_all()
            self.monitor.close()

    def wait_for_graph(self, group: list[Child]) -> bool:
        """Poll the graph until every node of the group is in it (or one dies)."""
        timeout_s = float(self.settings['startup_timeout_s'])
        deadline = time.monotonic() + timeout_s
        while True:
            self.monitor.spin_once(0.1)
            for child in group:
                if not child.alive():
                    code = child.proc.returncode
                    if code == 0 and not child.spec.critical:
                        continue  # finished its job (e.g. a one-shot calibration)
                    self.failure = (f'{child.spec.fqn} exited during start-up (exit code '
                                    f'{code}); its log {child.log_path}: {child.log_tail()}')
                    return False
            waiting = [c.spec.fqn for c in group if c.alive()]
            missing = self.monitor.missing(waiting)
            if not missing:
                return True
            if time.monotonic() > deadline:
                self.failure = (f'nodes not in the graph after {timeout_s:g} s: '
                                f'{", ".join(missing)} (see {self.out / "logs"})')
                return False

    def wait_for_ready(self, group: list[Child]) -> bool:
        """
        Wait (bounded) for every ``ready_status`` of the group to say 'ready'.

        A planner still loading its kernels when the clock starts would decide
        its first images slowly (the loading holds the GIL). After the timeout
        the trial starts anyway, with a warning.
        """
        waiting = {c.spec.ready_status: c for c in group if c.spec.ready_status}
        if not waiting:
            return True
        deadline = time.monotonic() + float(self.settings['startup_timeout_s'])
        while True:
            self.monitor.spin_once(0.1)
            if not self.check_children():
                return False
            missing = [n for n in waiting if not self.monitor.ready(n)]
            if not missing:
                return True
            if time.monotonic() > deadline:
                say('warning: not ready after '
                    f'{self.settings["startup_timeout_s"]:g} s: '
                    + ', '.join(f'{waiting[n].spec.fqn} ({n}: '
                                f'{self.monitor.status.get(n, "no status")})' for n in missing)
                    + '; starting the clock anyway')
                return True

    def apply_realtime(self, group: list[Child]) -> None:
        """
        Give the chain nodes (``rt_priority`` > 0) SCHED_RR before the clock starts.

        Only now, after their start-up (imports, caches): a busy real-time
        start-up would take the CPU from everything else. Warns once, naming
        the reason, when the system refuses; the nodes then keep their niceness.
        """
        if not self.realtime:
            return
        chain = [c for c in group if c.spec.rt_priority > 0 and c.alive()]
        for child in chain:
            problem = set_realtime(child.proc.pid, int(child.spec.rt_priority))
            if problem:
                self.realtime = False
                say(f'warning: no real-time scheduling for the image -> cmd_vel chain '
                    f'({child.spec.fqn}: {problem}; needs CAP_SYS_NICE or `ulimit -r`): '
                    'the chain runs at niceness 0, with higher latency on a busy machine '
                    '(docs/benchmarks.md)')
                for done in chain[:chain.index(child)]:
                    _set_normal(done.proc.pid)
                return
        if chain:
            say('SCHED_RR for ' + ', '.join(f'{c.spec.fqn} ({c.spec.rt_priority})'
                                            for c in chain))

    def wait_for_recorder(self) -> None:
        """Wait (bounded) until the recorder subscribes to every published topic."""
        if not any(c.spec.name == 'recorder_node' for c in self.children):
            return
        deadline = time.monotonic() + float(self.settings['startup_timeout_s'])
        while True:
            self.monitor.spin_once(0.1)
            missing = self.monitor.unrecorded_topics()
            if not missing:
                return
            if time.monotonic() > deadline:
                say(f'warning: the recorder has not subscribed to {", ".join(missing)}')
                return

    def start_clock(self) -> bool:
        """
        Unpause sim_node (its ``start_paused`` parameter, SetParameters service).

        sim_node then waits until every subscription the graph shows on its
        topics (the recorder's among them) is matched in DDS, and starts the
        clock: the bag holds the trial from its first simulated instant.
        """
        sim = [c for c in self.children if c.spec.name == 'sim_node']
        if not sim:
            return True
        fqn = sim[0].spec.fqn
        timeout_s = float(self.settings['first_clock_timeout_s'])
        problem = self.monitor.set_parameter(fqn, 'start_paused', False, timeout_s,
                                             alive=self.check_children)
        if problem and not self.failure:
            self.failure = f'cannot start {fqn}: {problem} (see {self.out / "logs"})'
        return not problem

    def wait_for_clock(self) -> bool:
        """Wait for the first /clock message (bounded)."""
        s = self.settings
        deadline = time.monotonic() + float(s['first_clock_timeout_s'])
        while self.monitor.clock_s is None:
            self.monitor.spin_once(0.1)
            if not self.check_children():
                return False
            if time.monotonic() > deadline:
                self.failure = (f'no /clock from sim_node within {s["first_clock_timeout_s"]} s '
                                f'(see {self.out / "logs"})')
                return False
        return True

    def follow_clock(self) -> bool:
        """Run until /clock has advanced by duration_s; watch the processes meanwhile."""
        s = self.settings
        duration_s = float(s['duration_s'])
        self.monitor.spin_once(0.0)
        t0 = self.monitor.clock_s
        progress = Progress(duration_s)
        last_clock, last_change = t0, time.monotonic()
        try:
            while True:
                self.monitor.spin_once(0.05)
                now = self.monitor.clock_s
                progress.update(now - t0)
                if now - t0 >= duration_s:
                    return True
                if now != last_clock:
                    last_clock, last_change = now, time.monotonic()
                elif time.monotonic() - last_change > float(s['stall_timeout_s']):
                    self.failure = (f'/clock stopped at {now - t0:.1f} s for '
                                    f'{s["stall_timeout_s"]} s; ending the trial')
                    return False
                if not self.check_children():
                    return False
        finally:
            progress.close()

    def check_children(self) -> bool:
        """Handle dead processes: end the trial (critical), respawn, or warn once."""
        for child in self.children:
            if child.boost_until and time.monotonic() > child.boost_until and child.alive():
                child.boost_until = 0.0
                _renice(child.proc.pid, int(child.spec.nice))
            if child.alive() or child.proc is None:
                continue
            code = child.proc.returncode
            if child.spec.critical:
                self.failure = (f'{child.spec.fqn} died (exit code {code}); ending the trial, '
                                f'the bag recorded so far is kept. Its log: {child.log_tail()}')
                return False
            if code == 0:
                continue
            if self.respawn:
                child.restarts += 1
                say(f'{child.spec.fqn} died (exit code {code}); respawning '
                    f'(restart {child.restarts})')
                child.start(self.env, realtime=self.realtime and child.spec.rt_priority > 0)
            elif not child.reported:
                child.reported = True
                say(f'warning: {child.spec.fqn} died (exit code {code}); the trial goes on '
                    f'without it (use --respawn to restart nodes). Its log: {child.log_tail()}')
        return True

    def usage(self) -> dict[str, dict[str, float]]:
        """
        Return CPU use of each running node (from /proc).

        ``cpu_s`` (user + system) and ``rss_mb`` from /proc/<pid>/stat; from
        /proc/<pid>/schedstat (all threads of the process): ``oncpu_s``,
        ``runq_wait_s`` (time runnable but waiting for a CPU) and ``slices``
        (times it was scheduled in). Missing files leave keys out.
        """
        out = {}
        tick = os.sysconf('SC_CLK_TCK') if hasattr(os, 'sysconf') else 100
        page_mb = (os.sysconf('SC_PAGE_SIZE') if hasattr(os, 'sysconf') else 4096) / 2**20
        for child in self.children:
            if not child.alive():
                continue
            pid = child.proc.pid
            try:
                with open(f'/proc/{pid}/stat', encoding='utf-8') as stream:
                    fields = stream.read().rsplit(')', 1)[1].split()
            except (OSError, IndexError):
                continue
            row = {'cpu_s': round((int(fields[11]) + int(fields[12])) / tick, 2),
                   'rss_mb': round(int(fields[21]) * page_mb, 1), 'nice': int(fields[16]),
                   'rt_priority': int(fields[37]) if len(fields) > 37 else 0, 'pid': pid}
            row.update(_schedstat(pid))
            out[child.spec.fqn] = row
        return out

    def stop_all(self) -> None:
        """
        Stop the recorder, then everything else, escalating signals.

        The recorder goes first: on SIGINT it drains its queues up to that
        moment while the publishers still exist (a middleware may drop the
        queued samples of a publisher that has gone).
        """
        self.final_usage = self.usage()
        recorder = [c for c in self.children if c.spec.name == 'recorder_node']
        others = [c for c in self.children if c not in recorder]
        try:
            self.stop(recorder)
            self.stop(others)
        finally:  # whatever happened above (a second Ctrl-C, ...): nothing survives
            for child in self.children:
                child.signal(signal.SIGKILL)

    def stop(self, group: list[Child]) -> None:
        """SIGINT, then SIGTERM, then SIGKILL after shutdown_timeout_s each."""
        timeout_s = float(self.settings['shutdown_timeout_s'])
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            alive = [c for c in group if c.alive()]
            if not alive:
                break
            if sig != signal.SIGINT:
                say(f'{", ".join(c.spec.fqn for c in alive)} still running; sending '
                    f'{signal.Signals(sig).name}')
            for child in alive:
                child.signal(sig)
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline and any(c.alive() for c in alive):
                time.sleep(0.05)
        for child in group:
            if child.proc is not None:
                child.signal(signal.SIGKILL)  # the group: nothing left behind
                try:
                    child.proc.wait(timeout=timeout_s)
                except subprocess.TimeoutExpired:
                    say(f'{child.spec.fqn} (pid {child.proc.pid}) did not exit')


def _thread_ids(pid: int) -> list[int]:
    """Return the thread ids of process ``pid`` (raises OSError when it is gone)."""
    return [int(t) for t in os.listdir(f'/proc/{pid}/task')]


def _set_normal(pid: int) -> None:
    """Put every thread of process ``pid`` back under SCHED_OTHER."""
    try:
        tids = _thread_ids(pid)
    except OSError:
        return
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass


def _renice(pid: int, nice: int) -> None:
    """Set the niceness of every thread of process ``pid`` (Linux: nice is per thread)."""
    try:
        tids = _thread_ids(pid)
    except OSError:
        tids = [pid]
    for tid in tids:
        try:
            os.setpriority(os.PRIO_PROCESS, tid, nice)
        except OSError:
            pass


def set_realtime(pid: int, priority: int) -> Optional[str]:
    """
    Put every thread of process ``pid`` under SCHED_RR at ``priority``.

    Linux schedules threads: the executor's and the DDS receive threads all
    need it (threads started later inherit it). Returns None, or the reason it
    could not (e.g. no CAP_SYS_NICE), leaving the process as it was.
    """
    try:
        tids = _thread_ids(pid)
    except OSError as exc:
        return f'cannot list its threads ({exc.strerror})'
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_RR, os.sched_param(priority))
        except ProcessLookupError:
            continue  # the thread ended meanwhile
        except OSError as exc:
            _set_normal(pid)  # all or nothing
            return exc.strerror or str(exc)
    return None


def _schedstat(pid: int) -> dict[str, float]:
    """Sum /proc/<pid>/task/*/schedstat: on-CPU s, run-queue wait s, timeslices."""
    oncpu = wait = slices = 0
    try:
        tasks = os.listdir(f'/proc/{pid}/task')
    except OSError:
        return {}
    for tid in tasks:
        try:
            with open(f'/proc/{pid}/task/{tid}/schedstat', encoding='utf-8') as stream:
                a, b, c = stream.read().split()[:3]
        except (OSError, ValueError):
            continue
        oncpu, wait, slices = oncpu + int(a), wait + int(b), slices + int(c)
    return {'oncpu_s': round(oncpu * 1e-9, 3), 'runq_wait_s': round(wait * 1e-9, 3),
            'slices': slices}


def run_phase_usage(start: dict, end: dict) -> dict[str, dict[str, float]]:
    """
    Return per-node CPU figures of the simulated run only (``end - start``).

    Per node: ``cpu_s``, ``oncpu_s``, ``runq_wait_s``, ``slices`` and
    ``wait_per_slice_ms`` (mean run-queue wait each time it got a CPU: what a
    wake-up costs in waiting); nodes missing in either snapshot are left out.
    """
    out = {}
    for fqn, b in end.items():
        a = start.get(fqn)
        if a is None or a.get('pid') != b.get('pid'):  # absent, or restarted meanwhile
            continue
        row = {k: round(b[k] - a[k], 3) for k in ('cpu_s', 'oncpu_s', 'runq_wait_s', 'slices')
               if k in a and k in b}
        if row.get('slices'):
            row['wait_per_slice_ms'] = round(1e3 * row['runq_wait_s'] / row['slices'], 3)
        out[fqn] = row
    return out


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


@command
def main(argv=None) -> int:
    """Run the command (see --help)."""
    args = build_parser().parse_args(argv)
    out = Path(args.out)
    check_output(out, args.overwrite)  # first: a bad --out is refused before anything
    cfg = load_trial_config(args.config)
    settings = {k: v for k, v in cfg.items() if k != 'nodes'}
    for key, value in (('scenario', args.scenario), ('strategy', args.strategy),
                       ('duration_s', args.duration),
                       ('real_time_factor', args.real_time_factor), ('seed', args.seed)):
        if value is not None:
            settings[key] = value
    if args.no_realtime:
        settings['realtime'] = False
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
    from tracker_planner.strategies import strategy_names
    names = strategy_names()
    if settings['strategy'] not in names:
        raise InputError(f'--strategy: unknown strategy {settings["strategy"]!r} '
                         f'(known: {", ".join(names)})')
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise InputError(f'--domain-id: must be in [0, 232], got {args.domain_id}')
    settings['domain_id'] = (args.domain_id if args.domain_id is not None
                             else random.SystemRandom().randint(1, 101))
    missing = missing_executables(cfg['nodes'])
    if missing:
        raise InputError('missing node executables: ' + ', '.join(missing)
                         + ' (no module tracker_planner.nodes.<name>; the trial needs all '
                           f'{len({n.name for n in cfg["nodes"]})} of them)')
    prepare_output(out, args.overwrite)

    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    say(f'scenario {scenario.name}, strategy {settings["strategy"]}, '
        f'{settings["duration_s"]:g} s at x{settings["real_time_factor"]:g}, seed '
        f'{settings["seed"]}, ROS_DOMAIN_ID {settings["domain_id"]}, output {out}')
    trial = Trial(settings, cfg['nodes'], out, args.respawn)
    wall0 = time.monotonic()
    try:
        code = trial.run()
    finally:
        signal.signal(signal.SIGTERM, previous)
    say('all processes stopped; writing the report')
    wall_s = time.monotonic() - wall0
    if trial.failure:
        say(trial.failure)
    if not (trial.bag_dir / 'metadata.yaml').is_file():
        say(f'no bag was written in {trial.bag_dir}')
        return code or EXIT_TRIAL_FAILED
    from tracker_planner.trial.report import format_summary, write_report
    summary = write_report(trial.bag_dir, out, scenario=scenario,
                           strategy=settings['strategy'], plot=not args.no_plot,
                           gif=args.gif)
    summary['trial'] = {'wall_s': round(wall_s, 2), 'domain_id': settings['domain_id'],
                        'seed': settings['seed'],
                        'real_time_factor': settings['real_time_factor'],
                        'requested_duration_s': settings['duration_s'],
                        'completed': code == 0, 'failure': trial.failure,
                        'restarts': {c.spec.fqn: c.restarts for c in trial.children
                                     if c.restarts},
                        'pids': sorted(trial.pids), 'usage': trial.final_usage,
                        'run_usage': run_phase_usage(trial.run_usage, trial.final_usage)}
    with open(out / 'summary.json', 'w', encoding='utf-8') as stream:
        json.dump(summary, stream, indent=2)
        stream.write('\n')
    print(format_summary(summary))
    print(f'wrote {out / "bag"}, {out / "summary.json"}'
          + ('' if args.no_plot else f', {out / "trial.png"}')
          + (f', {out / "trial.gif"}' if args.gif else '')
          + f' (trial {wall_s:.1f} s, total {time.monotonic() - _T0:.1f} s wall)')
    return code


if __name__ == '__main__':
    sys.exit(main())
