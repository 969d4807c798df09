"""
The closed loop of the tracking system as pure steps, driven by the nodes and by ``evaluate``.

- ``perception``: ``LocalizerStep`` and ``TrackerStep`` (image + scan + odometry in,
  observer pose and target belief out);
- ``planning``: ``PlanningStep`` (belief + pose in, decision out, on the planner's
  schedule, with the lost-target handling);
- ``driving``: ``DrivingStep`` (goal + pose + odometry in, drive and turret commands out);
- ``settings``: the nodes' parameters as a simulated trial runs them (config/);
- ``system``: the whole simulated system in one process on the nodes' schedule.

Nothing here imports ROS; every time is an explicit input.
"""
