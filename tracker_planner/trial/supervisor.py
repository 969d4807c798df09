"""
Supervise one trial: start its node processes, gate the clock, follow it, stop everything.

The phases, in order: start every node (the ``last`` ones at the end); wait
until each is in the node graph (rclpy graph API, no fixed sleeps); wait for
the recorder to subscribe to every published topic and for the nodes' ready
statuses; give the image -> cmd_vel chain SCHED_RR; unpause sim_node and wait
for the first /clock; follow /clock for the trial's duration with a progress
bar, handling dead processes (end, respawn or warn); stop the recorder first,
then the rest (SIGINT, SIGTERM, SIGKILL).

On a host that runs only part of the node table (run_trial --nodes), the
nodes of the other hosts are waited for in the graph as well, and their ready
statuses; sim_node is unpaused by the host that runs it.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import sys
import time
from typing import Optional, Sequence

from tracker_planner.trial import output
from tracker_planner.trial.processes import Child, stop_group, usage
from tracker_planner.trial.realtime import renice, set_chain_realtime, set_process_slice
from tracker_planner.trial.wiring import (dds_env, DDS_PROFILE_VARS, node_wiring, NodeSpec,
                                          process_command, process_table)

EXIT_TRIAL_FAILED = 1
EXIT_INTERRUPTED = 130
#: The discovery ranges run_trial offers (ROS_AUTOMATIC_DISCOVERY_RANGE).
DISCOVERY_RANGES = ('localhost', 'subnet')
#: Wall-clock reference for the status lines (the command's start).
START_S = time.monotonic()


def say(text: str, prog: str = 'run_trial') -> None:
    """Write one status line to stderr, with the wall time since start."""
    try:  # a closed stderr (dead parent pipe) must not stop the shutdown
        sys.stderr.write(f'{prog} [{time.monotonic() - START_S:5.1f} s]: {text}\n')
        sys.stderr.flush()
    except (OSError, ValueError):
        pass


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


def trial_env(domain_id: int, discovery_range: str = 'localhost') -> dict[str, str]:
    """Return the environment of the trial's processes and monitor (Fast DDS profile included)."""
    if discovery_range not in DISCOVERY_RANGES:
        raise ValueError(f'discovery range {discovery_range!r} not in {DISCOVERY_RANGES}')
    env = dict(os.environ)
    env.update(dds_env(os.environ))
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = discovery_range.upper()
    env['PYTHONUNBUFFERED'] = '1'
    return env


class Trial:
    """Start, watch and stop the node processes of one trial."""

    def __init__(self, settings: dict, nodes: list[NodeSpec], out: Path,
                 respawn: bool, remote: Sequence[NodeSpec] = (),
                 unpause_sim: Optional[bool] = None, prog: str = 'run_trial',
                 env: Optional[dict] = None) -> None:
        """
        Prepare the trial; nothing starts before :meth:`run`.

        ``nodes``: the ones to start here; ``remote``: the rest of the node
        table, run elsewhere (waited for in the graph). ``unpause_sim``:
        whether this supervisor starts sim_node's clock (default: when it
        runs sim_node itself). ``env``: the processes' environment (default
        :func:`trial_env` of the settings' domain and discovery range).
        """
        self.settings = settings
        self.out = out
        self.bag_dir = output.bag_dir(out)
        self.respawn = respawn
        self.remote = list(remote)
        self.prog = prog
        #: SCHED_RR for the chain nodes (trial.yaml ``realtime``, run_trial --no-realtime);
        #: False after the first refusal.
        self.realtime = bool(settings.get('realtime', False))
        #: Niceness on each node's session autogroup as well (trial.yaml ``group_nice``).
        self.group_nice = bool(settings.get('group_nice', False))
        #: The chain's EEVDF slice request without SCHED_RR (trial.yaml ``chain_slice_ms``).
        self.slice_ns = int(round(float(settings.get('chain_slice_ms', 0.0)) * 1e6))
        self.env = env if env is not None else trial_env(
            int(settings['domain_id']), settings.get('discovery_range', 'localhost'))
        #: One process per node, or per container (trial.yaml ``containers``, run_trial
        #: --containers): a container restarted by --respawn restarts all its nodes.
        self.children = []
        for proc in process_table(list(nodes), bool(settings.get('containers', False))):
            wirings = [node_wiring(n, settings, self.bag_dir, output.calibration_path(out))
                       for n in proc.nodes]
            container = bool(proc.container)
            restart = (process_command([w.with_overrides(w.spec.restart_params)
                                        for w in wirings], container)
                       if any(n.restart_params for n in proc.nodes) else None)
            self.children.append(Child(proc, process_command(wirings, container),
                                       output.log_path(out, proc.label), restart))
        sims = [n for n in list(nodes) + self.remote if n.name == 'sim_node']
        self.sim_fqn = sims[0].fqn if sims else None
        self.unpause_sim = (any(n.name == 'sim_node' for n in nodes)
                            if unpause_sim is None else unpause_sim)
        self.failure: Optional[str] = None
        self.monitor = None
        self.final_usage: dict = {}
        self.run_usage: dict = {}

    @property
    def node_count(self) -> int:
        """Return how many nodes this trial starts (containers count their nodes)."""
        return sum(len(c.spec.nodes) for c in self.children)

    @property
    def pids(self) -> list[int]:
        """Return every process id this trial started (restarts included)."""
        return [pid for c in self.children for pid in c.pids]

    def say(self, text: str) -> None:
        """Write one status line."""
        say(text, self.prog)

    # ----------------------------------------------------------------- phases
    def open_monitor(self) -> None:
        """Join the trial's domain with the graph and /clock monitor."""
        for key in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', *DDS_PROFILE_VARS):
            if key in self.env:
                os.environ[key] = self.env[key]
        from tracker_planner.nodes.trial_monitor import TrialMonitor
        self.monitor = TrialMonitor()

    def run(self) -> int:
        """Run the whole trial; return 0, or EXIT_TRIAL_FAILED with self.failure set."""
        self.open_monitor()
        try:
            # All at once ('last' ones at the end): the trial's clock starts only once
            # the recorder subscribes to every topic, so nothing is missed.
            order = sorted(self.children, key=lambda c: c.spec.last)
            self.say(f'starting {len(order)} processes: '
                     f'{", ".join(c.spec.title for c in order)}')
            for child in order:
                child.start(self.env, group_nice=self.group_nice, slice_ns=self.slice_ns)
            if not self.start_up(order):
                return EXIT_TRIAL_FAILED
            self.say(f'all {self.node_count + len(self.remote)} nodes are up; running '
                     f'{self.settings["duration_s"]:g} s of simulated time')
            self.run_usage = usage(self.children)
            if not self.follow_clock():
                return EXIT_TRIAL_FAILED
            return 0
        except KeyboardInterrupt:
            self.failure = 'interrupted'
            return EXIT_INTERRUPTED
        finally:
            self.stop_all()
            self.monitor.close()

    def start_up(self, order: list[Child]) -> bool:
        """Gate the clock: graph, recorder, ready statuses, SCHED_RR, first /clock."""
        if not self.wait_for_graph(order):
            return False
        self.wait_for_recorder()
        if not self.wait_for_ready(order):
            return False
        self.apply_realtime(order)
        if not self.start_clock() or not self.wait_for_clock():
            return False
        self.monitor.spin_once(0.0)
        return True

    def wait_for_graph(self, group: list[Child]) -> bool:
        """Poll the graph until every node of the group (and the remote ones) is in it."""
        timeout_s = float(self.settings['startup_timeout_s'])
        deadline = time.monotonic() + timeout_s
        while True:
            self.monitor.spin_once(0.1)
            for child in group:
                if not child.alive():
                    code = child.proc.returncode
                    if code == 0 and not child.spec.critical:
                        continue  # finished its job (e.g. a one-shot calibration)
                    self.failure = (f'{child.spec.title} exited during start-up (exit code '
                                    f'{code}); its log {child.log_path}: {child.log_tail()}')
                    return False
            waiting = ([n.fqn for c in group if c.alive() for n in c.spec.nodes]
                       + [n.fqn for n in self.remote])
            missing = self.monitor.missing(waiting)
            if not missing:
                return True
            if time.monotonic() > deadline:
                remote = {n.fqn for n in self.remote}
                elsewhere = [m for m in missing if m in remote]
                self.failure = (f'nodes not in the graph after {timeout_s:g} s: '
                                f'{", ".join(missing)} (see {self.out / "logs"}'
                                + (f'; {", ".join(elsewhere)} run on another host'
                                   if elsewhere else '') + ')')
                return False

    def wait_for_ready(self, group: list[Child]) -> bool:
        """
        Wait (bounded) for every ``ready_status`` of the group to say 'ready'.

        A planner still loading its kernels when the clock starts would decide
        its first images slowly (the loading holds the GIL). After the timeout
        the trial starts anyway, with a warning.
        """
        waiting = {n.ready_status: n for c in group for n in c.spec.nodes if n.ready_status}
        waiting.update({n.ready_status: n for n in self.remote if n.ready_status})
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
                self.say('warning: not ready after '
                         f'{self.settings["startup_timeout_s"]:g} s: '
                         + ', '.join(f'{waiting[n].fqn} ({n}: '
                                     f'{self.monitor.status.get(n, "no status")})'
                                     for n in missing)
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
        refused = set_chain_realtime([(c.spec.fqn, c.proc.pid, int(c.spec.rt_priority))
                                      for c in chain])
        if refused:
            self.realtime = False
            if self.slice_ns:  # set_chain_realtime's reset dropped the slice of the ones before
                for c in chain:
                    set_process_slice(c.proc.pid, self.slice_ns)
            self.say(f'warning: no real-time scheduling for the image -> cmd_vel chain '
                     f'({refused[0]}: {refused[1]}; needs CAP_SYS_NICE or `ulimit -r`): '
                     'the chain runs at niceness 0, with higher latency on a busy machine '
                     '(docs/benchmarks.md)')
        elif chain:
            self.say('SCHED_RR for ' + ', '.join(f'{c.spec.fqn} ({c.spec.rt_priority})'
                                                 for c in chain))

    def wait_for_recorder(self) -> None:
        """Wait (bounded) until the recorder subscribes to every published topic."""
        if not any(c.spec.hosts('recorder_node') for c in self.children) and \
                not any(n.name == 'recorder_node' for n in self.remote):
            return
        deadline = time.monotonic() + float(self.settings['startup_timeout_s'])
        while True:
            self.monitor.spin_once(0.1)
            missing = self.monitor.unrecorded_topics()
            if not missing:
                return
            if time.monotonic() > deadline:
                self.say(f'warning: the recorder has not subscribed to {", ".join(missing)}')
                return

    def start_clock(self) -> bool:
        """
        Unpause sim_node (its ``start_paused`` parameter, SetParameters service).

        sim_node then waits until every subscription the graph shows on its
        topics (the recorder's among them) is matched in DDS, and starts the
        clock: the bag holds the trial from its first simulated instant.
        """
        if not self.unpause_sim or self.sim_fqn is None:
            return True
        timeout_s = float(self.settings['first_clock_timeout_s'])
        problem = self.monitor.set_parameter(self.sim_fqn, 'start_paused', False, timeout_s,
                                             alive=self.check_children)
        if problem and not self.failure:
            self.failure = f'cannot start {self.sim_fqn}: {problem} (see {self.out / "logs"})'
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
                renice(child.proc.pid, int(child.spec.nice), self.group_nice)
            if child.alive() or child.proc is None:
                continue
            code = child.proc.returncode
            if child.spec.critical:
                self.failure = (f'{child.spec.title} died (exit code {code}); ending the trial, '
                                f'the bag recorded so far is kept. Its log: {child.log_tail()}')
                return False
            if code == 0:
                continue
            if self.respawn:
                child.restarts += 1
                every = (f' all its {len(child.spec.nodes)} nodes'
                         if child.spec.container else '')
                self.say(f'{child.spec.title} died (exit code {code}); respawning{every} '
                         f'(restart {child.restarts})')
                child.start(self.env, realtime=self.realtime and child.spec.rt_priority > 0,
                            group_nice=self.group_nice, slice_ns=self.slice_ns)
            elif not child.reported:
                child.reported = True
                self.say(f'warning: {child.spec.title} died (exit code {code}); the trial goes '
                         'on without it (use --respawn to restart nodes). Its log: '
                         f'{child.log_tail()}')
        return True

    def stop_all(self) -> None:
        """
        Stop the recorder, then everything else, escalating signals.

        The recorder goes first: on SIGINT it drains its queues up to that
        moment while the publishers still exist (a middleware may drop the
        queued samples of a publisher that has gone).
        """
        self.final_usage = usage(self.children)
        recorder = [c for c in self.children if c.spec.hosts('recorder_node')]
        others = [c for c in self.children if c not in recorder]
        timeout_s = float(self.settings['shutdown_timeout_s'])
        try:
            stop_group(recorder, timeout_s, self.say)
            stop_group(others, timeout_s, self.say)
        finally:  # whatever happened above (a second Ctrl-C, ...): nothing survives
            for child in self.children:
                child.signal(signal.SIGKILL)
