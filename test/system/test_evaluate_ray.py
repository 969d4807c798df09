"""
evaluate --engine ray, on a ``ray start --head`` cluster and on a local one.

The cluster: one head node with two CPUs (two Ray workers), on 127.0.0.1 only (Ray's
loopback mode, RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0), a private temp dir, free ports,
no dashboard, no usage reports, token authentication with a token of this test. It
runs in its own process group (``ray start --block``) and is stopped by its process
id; every Ray process of this module is recognised by an environment mark, so the
tests check that none is left.

Fault tolerance: the local cluster's workers get the engine's test hook
(``tracker_planner.ray_engine.CRASH_ONCE_ENV``: ``INDEX:MARKER``): the worker that
first runs trial CRASH_INDEX exits on the spot (``os._exit``), as a killed worker
would; Ray runs that trial again, and the sweep still gives every trial, equal to the
local engine's.
"""

import json
import os
from pathlib import Path
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import time

from conftest import REPO
import pytest
from tracker_planner.ray_engine import CRASH_ONCE_ENV

RAY = str(Path(sys.executable).with_name('ray'))
#: Which trial's first attempt kills its worker.
CRASH_INDEX = 2
IDEAL = ['default', '--strategies', 'chase,max_escape_time', '--behaviours',
         'random,evasive', '--trials', '2', '--duration', '3', '--perception', 'ideal']
CAMERA = ['default', '--strategies', 'max_escape_time', '--behaviours', 'waypoints',
          '--trials', '1', '--duration', '2', '--perception', 'camera']


def _free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _marked_pids(mark):
    """Return the pids of processes whose environment holds this test's mark."""
    needle = f'TP_RAY_TEST_CLUSTER={mark}'.encode()
    pids = []
    for entry in os.listdir('/proc'):
        if entry.isdigit() and int(entry) != os.getpid():
            try:
                env = Path('/proc', entry, 'environ').read_bytes()
            except OSError:
                continue
            if needle in env.split(b'\0'):
                pids.append(int(entry))
    return pids


def _wait(cond, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout_s} s waiting for {what}')
        time.sleep(0.2)


def _ray_env(private_dir):
    """Return the environment of a Ray process of this test: loopback, private, marked."""
    env = dict(os.environ, RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER='0',
               RAY_USAGE_STATS_ENABLED='0', RAY_AUTH_MODE='token',
               RAY_AUTH_TOKEN=secrets.token_hex(32), RAY_TMPDIR=private_dir,
               TP_RAY_TEST_CLUSTER=private_dir)
    env.pop('RAY_ADDRESS', None)
    return env


class Cluster:
    """A one-node Ray cluster on 127.0.0.1 with two CPUs, in its own process group."""

    def __init__(self):
        self.dir = tempfile.mkdtemp(prefix='tpray')
        self.port = _free_port()
        self.address = f'127.0.0.1:{self.port}'
        self.env = _ray_env(self.dir)
        self.log = open(os.path.join(self.dir, 'ray_start.log'), 'w+')
        cmd = [RAY, 'start', '--head', '--block', '--node-ip-address', '127.0.0.1',
               '--port', str(self.port), '--num-cpus', '2', '--include-dashboard', 'false',
               '--disable-usage-stats', '--temp-dir', os.path.join(self.dir, 'ray'),
               '--dashboard-port', str(_free_port()),
               '--dashboard-agent-listen-port', str(_free_port())]
        self.proc = subprocess.Popen(cmd, env=self.env, stdout=self.log,
                                     stderr=subprocess.STDOUT, start_new_session=True)
        try:
            _wait(self._started, 60, 'ray start --head')
        except BaseException:
            self.stop()
            raise

    def _started(self):
        if self.proc.poll() is not None:
            raise AssertionError('ray start exited:\n' + Path(self.log.name).read_text())
        return 'Ray runtime started' in Path(self.log.name).read_text()

    def stop(self):
        """Stop the cluster (SIGTERM, then its group, then any marked process); clean up."""
        if self.proc.poll() is None:
            self.proc.terminate()  # ray start --block drains and stops its processes
            try:
                self.proc.wait(45)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
        try:
            _wait(lambda: not _marked_pids(self.dir), 15, 'the cluster to exit')
        except AssertionError:
            for pid in _marked_pids(self.dir):
                os.kill(pid, signal.SIGKILL)
        self.log.close()
        subprocess.run(['rm', '-rf', self.dir], check=False)


@pytest.fixture(scope='module')
def cluster():
    c = Cluster()
    try:
        yield c
    finally:
        c.stop()


def _evaluate(args, env=None, tmp=None, name='out'):
    out = Path(tmp) / f'{name}.json'
    done = subprocess.run([sys.executable, '-m', 'tracker_planner.commands.evaluate', *args,
                           '--json', str(out)], cwd=str(REPO), env=env,
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    return json.loads(out.read_text()), done


def _columns(stdout):
    """Return the table without its decision-time columns (timings differ run to run)."""
    return [line.split()[:-2] for line in stdout.splitlines() if line.strip()]


@pytest.fixture(scope='module')
def ideal(cluster):
    ray_run = _evaluate([*IDEAL, '--engine', 'ray', '--address', cluster.address],
                        cluster.env, cluster.dir, 'ray_ideal')
    local_run = _evaluate([*IDEAL, '--jobs', '1', '--quiet'], cluster.env, cluster.dir,
                          'local_ideal')
    return ray_run, local_run


def test_ray_trials_equal_local_trials(ideal):
    (ray_json, ray_done), (local_json, local_done) = ideal
    assert len(ray_json['trials']) == 8
    assert ray_json['trials'] == local_json['trials']
    assert len({t['mean_distance_m'] for t in ray_json['trials']}) > 1  # not all alike
    assert _columns(ray_done.stdout) == _columns(local_done.stdout)
    assert 'ray cluster at 127.0.0.1:' in ray_done.stderr
    assert '8/8 trials' in ray_done.stderr  # the same progress bar


def test_local_ray_cluster_and_a_worker_that_dies(ideal, tmp_path):
    # No --address: evaluate starts (and stops) a local cluster of --jobs CPUs. Its
    # workers get the test hook: trial CRASH_INDEX's first worker dies mid-sweep.
    private = tempfile.mkdtemp(prefix='tpray')
    try:
        env = _ray_env(private)
        marker = os.path.join(private, 'crashed')
        env[CRASH_ONCE_ENV] = f'{CRASH_INDEX}:{marker}'
        ray_json, done = _evaluate([*IDEAL, '--trials', '1', '--engine', 'ray', '--jobs',
                                    '2', '--quiet'], env, tmp_path, 'ray_local')
        assert os.path.exists(marker)  # the worker died ...
        local = [t for t in ideal[1][0]['trials'] if t['seed'] == 0]  # the first seeds
        assert len(local) == 4
        assert ray_json['trials'] == local  # ... and no trial is lost
        assert 'local ray cluster of 2 CPUs' in done.stderr
        _wait(lambda: not _marked_pids(private), 30, 'the local cluster to exit')
    finally:
        for pid in _marked_pids(private):
            os.kill(pid, signal.SIGKILL)
        subprocess.run(['rm', '-rf', private], check=False)


def test_camera_trial_on_ray_equals_local(cluster):
    ray_json, _ = _evaluate([*CAMERA, '--engine', 'ray', '--address', cluster.address,
                             '--quiet'], cluster.env, cluster.dir, 'ray_camera')
    local_json, _ = _evaluate([*CAMERA, '--jobs', '1', '--quiet'], cluster.env,
                              cluster.dir, 'local_camera')
    assert ray_json['perception'] == 'camera'
    assert ray_json['trials'] == local_json['trials']


def test_cluster_stops_without_leftovers(cluster):
    assert _marked_pids(cluster.dir)  # the mark finds the cluster's processes
    cluster.stop()
    assert not _marked_pids(cluster.dir)
    assert not os.path.exists(cluster.dir)
