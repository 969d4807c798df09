"""
A full simulated trial on a real ROS 2 Jazzy install, mirroring run_trial.

    ros2 launch tracker_planner trial.launch.py strategy:=reach_guard

Arguments: scenario (name or file), strategy, seed, real_time_factor, bag
(recorder output folder, must not exist), realtime (true: start the image ->
cmd_vel chain, trial.yaml's rt_priority nodes, under ``chrt -r``; needs
CAP_SYS_NICE or an rtprio limit, e.g. ``@realtime - rtprio 20`` in
/etc/security/limits.conf; default false). The nodes, namespaces and params
files are the ones of run_trial (config/trial.yaml and config/<node>.yaml);
use_sim_time is true everywhere except sim_node, the /clock source. Unlike
run_trial, the launch runs until Ctrl-C and does not write the summary: run
``trial_report <bag>`` afterwards.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
import yaml

PACKAGE = 'tracker_planner'


def _scenario_path(share, name):
    if os.path.isfile(name):
        return os.path.abspath(name)
    name = name if name.endswith('.yaml') else name + '.yaml'
    return os.path.join(share, 'config', 'scenarios', name)


def _nodes(context, *args, **kwargs):
    share = get_package_share_directory(PACKAGE)
    with open(os.path.join(share, 'config', 'trial.yaml'), encoding='utf-8') as stream:
        trial = yaml.safe_load(stream)
    value = {k: LaunchConfiguration(k).perform(context)
             for k in ('scenario', 'strategy', 'seed', 'real_time_factor', 'bag', 'realtime')}
    realtime = value['realtime'].strip().lower() in ('true', '1', 'yes')
    scenario = _scenario_path(share, value['scenario'] or trial['scenario'])
    strategy = value['strategy'] or trial['strategy']
    actions = []
    for spec in trial['nodes']:
        name, ns = spec['name'], spec.get('namespace', '/')
        params = [os.path.join(share, 'config', f'{name}.yaml'), dict(spec.get('params', {})),
                  {'use_sim_time': bool(spec.get('sim_time', True)), 'scenario': scenario}]
        if name == 'sim_node':
            params.append({'seed': int(value['seed']),
                           'real_time_factor': float(value['real_time_factor'])})
        elif name == 'target_node':
            params.append({'seed': int(value['seed'])})
        elif name == 'planner_node':
            params.append({'strategy': strategy})
        elif name == 'recorder_node':
            params.append({'bag_path': value['bag'], 'scenario_file': scenario,
                           'strategy': strategy})
        nice, rt = int(spec.get('nice', 0)), int(spec.get('rt_priority', 0))
        prefix = f'chrt -r {rt}' if realtime and rt else f'nice -n {nice}' if nice else None
        actions.append(Node(package=PACKAGE, executable=name, name=name, namespace=ns,
                            parameters=params, output='screen', prefix=prefix,
                            respawn=False))
    return actions


def generate_launch_description():
    """Return the trial: every node of config/trial.yaml with its params file."""
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='default',
                              description='scenario name or YAML file'),
        DeclareLaunchArgument('strategy', default_value='',
                              description='planner strategy ("" = config/trial.yaml)'),
        DeclareLaunchArgument('seed', default_value='0', description='simulator seed'),
        DeclareLaunchArgument('real_time_factor', default_value='1.0',
                              description='simulated seconds per wall second'),
        DeclareLaunchArgument('bag', default_value='trial_bag',
                              description='rosbag2 folder to record (must not exist)'),
        DeclareLaunchArgument('realtime', default_value='false',
                              description='SCHED_RR (chrt -r) for the image -> cmd_vel chain'),
        OpaqueFunction(function=_nodes),
    ])
