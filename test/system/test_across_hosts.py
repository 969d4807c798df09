"""
Across hosts: a trial split over two Linux network namespaces joined by a veth pair.

The commands come from the README's "Across hosts" section (so the README
shows what runs here): the namespaces, the veth pair with multicast and its
route, then one ``run_trial --nodes`` / ``--skip-nodes`` per namespace under
``ip netns exec``. Only the test's names, domain id and output folders are
substituted, and the same trial options are appended to both. Host A
(simulator, drivers, target, recorder) writes the bag; host B runs the
localizer, tracker, planner and controller (and the rest of the table).

Checked: both hosts finish the trial; the target stays in view as on one host
(visible fraction within 5 points of the same trial run on one host, first);
and the data really crosses the veth (its byte counters hold at least the camera
images the tracker estimated from), not Fast DDS shared memory. Needs root
(network namespaces); this machine and CI run as root, so a non-root run fails.
The namespaces are deleted at the end, also on failure.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import re
import shlex
import signal
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
#: Options appended to every trial of this test (the one-host trial and both hosts).
TRIAL_OPTIONS = ['--duration', '25', '--seed', '0', '--no-plot']
#: Largest allowed difference of visible fraction from the one-host trial.
VISIBLE_TOLERANCE = 0.05
TIMEOUT_S = 300


def readme_commands() -> list[str]:
    """Return the shell lines of the README's "Across hosts" code block."""
    text = (REPO / 'README.md').read_text(encoding='utf-8')
    section = text.split('### Across hosts', 1)[1].split('\n## ', 1)[0]
    blocks = re.findall(r'```sh\n(.*?)```', section, flags=re.S)
    assert len(blocks) == 1, 'README "Across hosts": expected one ```sh block'
    return [ln.strip() for ln in blocks[0].splitlines() if ln.strip()]


def plan(lines: list[str], tag: str, domain: int, out: Path) -> dict:
    """
    Sort the README lines into setup, hosts and cleanup, with this test's names.

    ``tp_a`` / ``tp_b`` (namespaces, and the veth ends ``tp_a0`` / ``tp_b0``)
    become ``tp<tag>a`` / ``tp<tag>b``; ``--domain-id`` and ``--out`` get the
    test's values; ``run_trial`` is this venv's.
    """
    steps: dict = {'setup': [], 'hosts': [], 'cleanup': [], 'namespaces': []}
    for line in lines:
        line = re.sub(r'\btp_([ab])', rf'tp{tag}\1', line)
        argv = shlex.split(line)
        background = argv[-1] == '&'
        argv = [a for a in argv if a != '&']
        if argv == ['wait']:
            continue
        if argv[:3] == ['ip', 'netns', 'add']:
            steps['namespaces'].append(argv[3])
        if argv[:3] == ['ip', 'netns', 'delete']:
            steps['cleanup'].append(argv)
        elif 'run_trial' in argv:
            at = argv.index('run_trial')
            assert argv[:3] == ['ip', 'netns', 'exec'] and at == 4, line
            trial = argv[at + 1:]
            trial[trial.index('--domain-id') + 1] = str(domain)
            folder = out / trial[trial.index('--out') + 1]
            trial[trial.index('--out') + 1] = str(folder)
            steps['hosts'].append({'ns': argv[3], 'out': folder, 'background': background,
                                   'argv': argv[:4] + [str(BIN / 'run_trial')] + trial
                                   + TRIAL_OPTIONS})
        else:
            assert argv[0] == 'ip', f'README "Across hosts": unexpected line {line!r}'
            steps['setup'].append(argv)
    return steps


def test_readme_plan_has_two_hosts_splitting_the_node_table(tmp_path):
    steps = plan(readme_commands(), 'x', 9, tmp_path)
    assert len(steps['namespaces']) == 2 and len(steps['hosts']) == 2
    assert sorted(steps['cleanup']) == sorted(['ip', 'netns', 'delete', ns]
                                              for ns in steps['namespaces'])
    assert {h['ns'] for h in steps['hosts']} == set(steps['namespaces'])
    first, second = (h['argv'] for h in steps['hosts'])
    for argv in (first, second):
        assert argv[argv.index('--discovery-range') + 1] == 'subnet'
        assert argv[argv.index('--domain-id') + 1] == '9'
    # One host starts a list, the other every node but that list: the table is split.
    assert first[first.index('--nodes') + 1] == second[second.index('--skip-nodes') + 1]
    share = set(first[first.index('--nodes') + 1].split(','))
    assert {'sim_node', 'driver_node', 'target_node', 'recorder_node'} <= share
    assert not share & {'localizer_node', 'tracker_node', 'planner_node', 'controller_node'}
    # Only the namespaces' own addresses, one private /24.
    addrs = [a[5] for a in steps['setup'] if a[3:5] == ['addr', 'add']]
    assert len(addrs) == 2 and len({a.rsplit('.', 1)[0] for a in addrs}) == 1
    assert all(a.startswith('10.') and a.endswith('/24') for a in addrs)


def _veth_bytes(ns: str) -> dict:
    out = subprocess.run(['ip', '-n', ns, '-j', '-s', 'link', 'show'], capture_output=True,
                         text=True, check=True).stdout
    return {link['ifname']: link['stats64'] for link in json.loads(out)
            if link.get('link_type') == 'ether'}


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _summary(folder: Path) -> dict:
    path = folder / 'summary.json'
    assert path.is_file(), f'{path}: no summary'
    return json.loads(path.read_text())


@pytest.fixture(scope='module')
def one_host(tmp_path_factory):
    """The same trial on one host (the comparison)."""
    out = tmp_path_factory.mktemp('one_host') / 'trial'
    proc = subprocess.run([str(BIN / 'run_trial'), '--out', str(out), '--domain-id',
                           os.environ['ROS_DOMAIN_ID'], *TRIAL_OPTIONS],
                          capture_output=True, text=True, timeout=TIMEOUT_S)
    assert proc.returncode == 0, proc.stderr
    return _summary(out)


@pytest.fixture(scope='module')
def two_hosts(tmp_path_factory):
    """Run the README's commands in two fresh network namespaces; delete them at the end."""
    if os.geteuid() != 0:
        pytest.fail('test_across_hosts needs root to create network namespaces (ip netns); '
                    'run the system tests as root, as CI does')
    tmp = tmp_path_factory.mktemp('two_hosts')
    steps = plan(readme_commands(), str(os.getpid() % 100000),
                 int(os.environ['ROS_DOMAIN_ID']), tmp)
    procs = []
    try:
        for argv in steps['setup']:
            res = subprocess.run(argv, capture_output=True, text=True)
            assert res.returncode == 0, f'{shlex.join(argv)}: {res.stderr}'
        before = {ns: _veth_bytes(ns) for ns in steps['namespaces']}
        for host in steps['hosts']:
            log = open(host['out'].parent / f'{host["ns"]}.log', 'w')
            procs.append((host, log, subprocess.Popen(host['argv'], stdout=log,
                                                      stderr=subprocess.STDOUT, text=True,
                                                      start_new_session=True)))
        codes = {}
        for host, log, proc in procs:
            try:
                codes[host['ns']] = proc.wait(timeout=TIMEOUT_S)
            except subprocess.TimeoutExpired:
                codes[host['ns']] = None
        after = {ns: _veth_bytes(ns) for ns in steps['namespaces']}
        logs = {h['ns']: (h['out'].parent / f'{h["ns"]}.log').read_text() for h, _, _ in procs}
        yield {'steps': steps, 'codes': codes, 'logs': logs, 'before': before, 'after': after}
    finally:
        for _, log, proc in procs:
            _stop(proc)
            log.close()
        for argv in steps['cleanup']:
            subprocess.run(argv, capture_output=True)
        left = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
        assert not any(ns in left.split() for ns in steps['namespaces'])


def test_two_namespace_trial_keeps_the_target_in_view_as_on_one_host(one_host, two_hosts):
    for ns, code in two_hosts['codes'].items():
        assert code == 0, f'{ns}: run_trial exit {code}:\n{two_hosts["logs"][ns][-3000:]}'
    host_a = two_hosts['steps']['hosts'][0]
    summary = _summary(host_a['out'])
    assert summary['trial']['completed'] is True
    assert summary['duration_s'] >= 24.5
    print(f'\nFIGURE across hosts: visible fraction {summary["visible_fraction"]:.3f} in two '
          f'namespaces, {one_host["visible_fraction"]:.3f} on one host; pipeline latency '
          f'p95 {summary["pipeline_latency_ms"].get("p95")} ms vs '
          f'{one_host["pipeline_latency_ms"].get("p95")} ms')
    assert abs(summary['visible_fraction'] - one_host['visible_fraction']) <= \
        VISIBLE_TOLERANCE
    # Host B's nodes did the work: every chain topic is in host A's bag.
    for topic in ('/observer/pose', '/target/estimate', '/planner/goal', '/observer/cmd_vel'):
        assert summary['topic_counts'].get(topic, 0) > 20, topic


def test_camera_images_cross_the_veth(two_hosts):
    """Host A's veth sent every camera image to host B's tracker and localizer."""
    host_a = two_hosts['steps']['hosts'][0]
    from tracker_planner.trial.bag import read_messages
    bag = host_a['out'] / 'bag'
    sizes = [len(msg.data) for _, _, msg in read_messages(bag, ['/observer/camera/image_raw'])]
    assert len(sizes) > 100
    ns_a = host_a['ns']
    (veth, stats), = two_hosts['after'][ns_a].items()
    sent = stats['tx']['bytes'] - two_hosts['before'][ns_a][veth]['tx']['bytes']
    # Each image goes to two readers in the other namespace (tracker_node, localizer_node);
    # through shared memory, next to nothing would cross the veth.
    least = 2 * sum(sizes)
    print(f'\nFIGURE across hosts: host A sent {sent / 1e6:.1f} MB over {veth}; '
          f'{len(sizes)} images recorded x {sizes[0]} B x 2 readers = {least / 1e6:.1f} MB')
    assert sent >= least
