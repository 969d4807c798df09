"""The node table of a team trial: every member's localizer, controller and driver."""

from pathlib import Path

from tracker_planner.trial.wiring import (load_trial_config, node_command, node_wiring,
                                          team_nodes)

SETTINGS = {'scenario_path': '/tmp/team.yaml', 'seed': 0, 'strategy': 'team_cover',
            'real_time_factor': 1.0}


def _command(spec):
    return node_command(node_wiring(spec, SETTINGS, Path('/tmp/bag'), Path('/tmp/cal.yaml')))


def test_a_team_of_one_keeps_the_table():
    nodes = load_trial_config()['nodes']
    assert team_nodes(nodes, ('observer',)) == nodes


def test_every_member_runs_its_own_chain_under_its_namespace():
    nodes = load_trial_config()['nodes']
    team = team_nodes(nodes, ('scout', 'guard'))
    fqns = [n.fqn for n in team]
    for member in ('scout', 'guard'):
        for name in ('localizer_node', 'controller_node', 'driver_node'):
            assert f'/{member}/{name}' in fqns
    # One tracker and one planner for the team; the target keeps its driver; no single chain.
    assert fqns.count('/tracker_node') == 1 and fqns.count('/planner_node') == 1
    assert '/target/driver_node' in fqns
    assert not {'/localizer_node', '/controller_node', '/observer/driver_node'} & set(fqns)
    assert len(team) == len(nodes) + 3
    guard = next(n for n in team if n.fqn == '/guard/controller_node')
    argv = _command(guard)
    assert 'member:=guard' in ' '.join(argv)
    for source, target in (('/observer/pose', '/guard/pose'),
                           ('/observer/cmd_vel', '/guard/cmd_vel'),
                           ('/planner/goal', '/guard/planner/goal'),
                           ('/observer/controller/stop', '/guard/controller/stop')):
        assert f'{source}:={target}' in argv
    localizer = next(n for n in team if n.fqn == '/scout/localizer_node')
    assert localizer.params['odom_frame'] == 'scout/odom'
    assert localizer.params['camera_frame'] == 'scout/camera'


def test_calibration_runs_on_the_first_member_and_calibrates_every_localizer():
    team = team_nodes(load_trial_config()['nodes'], ('scout', 'guard'))
    (cal,) = [n for n in team if n.name == 'calibration_node']
    assert cal.params['target_nodes'] == ['tracker_node', '/scout/localizer_node',
                                          '/guard/localizer_node']
    assert cal.remap['/observer/odom'] == '/scout/odom'
    assert '/planner/goal' not in cal.remap


def test_one_observer_named_otherwise_runs_under_its_name_with_the_single_goal():
    team = team_nodes(load_trial_config()['nodes'], ('scout',))
    (controller,) = [n for n in team if n.name == 'controller_node']
    assert controller.fqn == '/scout/controller_node'
    assert controller.remap['/observer/pose'] == '/scout/pose'
    assert '/planner/goal' not in controller.remap  # planner_node's /planner/goal
