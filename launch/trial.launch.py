"""
A full simulated trial on a real ROS 2 Jazzy install, wired as run_trial wires it.

    ros2 launch tracker_planner trial.launch.py strategy:=reach_guard

Arguments (tracker_planner.trial.wiring.LAUNCH_ARGUMENTS): scenario (name or
file), strategy, seed, real_time_factor (each '' = config/trial.yaml), bag
(recorder output folder, must not exist; calibration_node writes
calibration.yaml next to it), realtime (true: start the image -> cmd_vel
chain, trial.yaml's rt_priority nodes, under ``chrt -r``; needs CAP_SYS_NICE
or an rtprio limit, e.g. ``@realtime - rtprio 20`` in
/etc/security/limits.conf; default false).

The nodes, namespaces, params files and overrides come from
tracker_planner.trial.wiring, the module run_trial builds its commands with:
sim_node starts paused, and ``start_clock`` unpauses it once every node is
up and the recorder subscribes to every topic, so the bag holds the trial
from its first instant. Unlike run_trial, the launch runs until Ctrl-C and
does not write the summary: run ``trial_report <bag>`` afterwards.

launch and launch_ros are imported inside the functions only: the module
loads without them, and the tests check its actions with stand-ins.
"""


def _actions(context, *args, **kwargs):
    """Return the Node and ExecuteProcess actions of the trial (an OpaqueFunction)."""
    from launch.actions import ExecuteProcess
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node
    from tracker_planner.trial.wiring import LAUNCH_ARGUMENTS, launch_entries
    values = {k: LaunchConfiguration(k).perform(context) for k in LAUNCH_ARGUMENTS}
    return [Node(**kwargs) if kind == 'node' else ExecuteProcess(**kwargs)
            for kind, kwargs in launch_entries(values)]


def generate_launch_description():
    """Return the trial: every node of config/trial.yaml, wired as run_trial does."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from tracker_planner.trial.wiring import LAUNCH_ARGUMENTS
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, (default, text) in LAUNCH_ARGUMENTS.items()]
        + [OpaqueFunction(function=_actions)])
