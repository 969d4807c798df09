"""start_clock (the launch file's clock gate) against a real, paused sim_node process."""

import os
import subprocess
import sys

from tracker_planner.resources import config_path, resolve_scenario
from tracker_planner.trial.wiring import load_trial_config, node_command, node_wiring
import yaml

TIMEOUT_S = 60


def _config(tmp_path, nodes, startup_timeout_s=30.0):
    with open(config_path('trial.yaml'), encoding='utf-8') as stream:
        cfg = yaml.safe_load(stream)
    cfg.update(nodes=nodes, startup_timeout_s=startup_timeout_s, first_clock_timeout_s=20.0)
    path = tmp_path / 'trial.yaml'
    path.write_text(yaml.safe_dump(cfg))
    return path


def _start_clock(config):
    return subprocess.run([sys.executable, '-m', 'tracker_planner.commands.start_clock',
                           '--config', str(config)], capture_output=True, text=True,
                          timeout=TIMEOUT_S, env=dict(os.environ))


def _sim(tmp_path, config):
    spec = load_trial_config(str(config))['nodes'][0]
    settings = {'scenario_path': str(resolve_scenario('default').resolve()), 'seed': 0,
                'strategy': 'chase', 'real_time_factor': 1.0}
    cmd = node_command(node_wiring(spec, settings, tmp_path / 'bag', tmp_path / 'cal.yaml'))
    assert 'start_paused:=true' in cmd
    log = open(tmp_path / 'sim.log', 'wb')
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ))


def _stop(proc):
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def test_start_clock_unpauses_the_launched_sim(tmp_path):
    config = _config(tmp_path, [{'name': 'sim_node', 'sim_time': False}])
    sim = _sim(tmp_path, config)
    try:
        res = _start_clock(config)
        assert res.returncode == 0, res.stderr + (tmp_path / 'sim.log').read_text()
        assert 'start_clock' in res.stderr and '/sim_node runs: /clock at' in res.stderr
        assert sim.poll() is None
    finally:
        _stop(sim)


def test_start_clock_names_the_nodes_that_never_come(tmp_path):
    config = _config(tmp_path, [{'name': 'sim_node', 'sim_time': False},
                                {'name': 'gui_node', 'namespace': '/nowhere'}],
                     startup_timeout_s=8.0)
    sim = _sim(tmp_path, config)
    try:
        res = _start_clock(config)
        assert res.returncode == 1, res.stderr
        assert 'nodes not in the graph after 8 s: /nowhere/gui_node' in res.stderr
        assert '/sim_node' not in res.stderr.split('graph after')[1]
    finally:
        _stop(sim)
