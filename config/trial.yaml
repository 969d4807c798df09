# Default settings of a simulated trial (run_trial and launch/trial.launch.py).
# Command-line options of run_trial override the first block.
scenario: default              # name under config/scenarios/ or a YAML path
strategy: reach_guard          # a tracker_planner.strategies name, or a plugin: entry point or module:attr (docs/strategies.md)
duration_s: 50.0               # simulated seconds (make trial: <= 90 s wall in all)
real_time_factor: 1.0          # simulated seconds per wall second
seed: 0
realtime: true                 # SCHED_RR for the nodes with rt_priority (when permitted; --no-realtime)
containers: false              # the nodes that name a container run in one process (--containers)
group_nice: false              # niceness on each session autogroup too (off: docs/trial.md)
chain_slice_ms: 0.0            # EEVDF slice request of the rt_priority nodes (Linux >= 6.12, no privilege); 0: default
startup_timeout_s: 40.0        # wall seconds for every node to join the graph
first_clock_timeout_s: 20.0    # wall seconds for /clock to start after sim_node joined
stall_timeout_s: 40.0          # wall seconds without /clock progress ends the trial (first JIT compiles)
shutdown_timeout_s: 5.0        # wall seconds per escalation step (SIGINT, SIGTERM, SIGKILL)
# Every node is its own process: python -m tracker_planner.nodes.<name>, with
# --params-file config/<name>.yaml and use_sim_time true (except sim_node).
# critical: the trial ends when such a node dies (its data or its clock is gone).
# nice: added niceness (os.nice in the child; launch: a `nice -n` prefix). The image ->
#   /target/estimate -> /planner/goal -> /observer/cmd_vel chain (sim, localizer,
#   tracker, planner, controller) stays at 0, so on 2 busy cores it gets the CPU first;
#   the recorder only a little (it must keep up: a SIGKILL may lose at most 1 s).
# rt_priority: SCHED_RR priority (1-99) for the image -> cmd_vel chain, set on every
#   thread once the graph is up, and at spawn for a restarted node (needs CAP_SYS_NICE
#   or an rtprio rlimit; else a warning and niceness 0). A chain node waits for
#   nothing but the CPU the other chain nodes use: on 2 cores this halves the p95
#   image -> cmd_vel latency (docs/benchmarks.md). Each runs for milliseconds per
#   message, far below the kernel's real-time throttling (95 % of each CPU).
# ready_status: a /diagnostics status name the node reports 'ready' under when its
#   start-up is done; the clock starts only then (the planner loads numba and scipy
#   in the background: a decision meanwhile waits for the GIL).
# params: parameter overrides on top of config/<name>.yaml (optional).
# calibration_node spin: false in trials: it calibrates from the motion the controller makes
#   anyway (5 s of frames). The spin no longer fights the controller (it is its own source,
#   /observer/calibration/cmd_vel, which the observer's driver ranks over the controller), but
#   it still holds the observer on the spot for 7.6 s while the target walks away: seeds 0/1
#   kept the target in view 86.5/100 % with it (lost 7.8-14.6 s) against 100/100 % without.
#   The spin calibrates better (yaw offset -0.0004 rad, range scale 1.00000, against
#   -0.006..-0.008 rad and 0.997-0.998 from the motion; the truth is 0 and 1): use it for a
#   stand-alone calibration (docs/trial.md).
# restart_params: more overrides for a process restarted by --respawn (the planner then
#   decides at once with numpy, and loads numba and scipy after its first goal).
nodes:
  - {name: recorder_node, namespace: /, critical: true, nice: 2}
  - {name: gui_node, namespace: /, nice: 10}
  # The observer's driver brakes when a chain node dies (its watchdog, the controller's
  # stop lock): real-time above the chain, so a busy machine does not delay the stop
  # (measured at load 15-20: the lock reached a nice-5 driver up to 0.11 s late).
  - {name: driver_node, namespace: /observer, nice: 5, rt_priority: 15}
  - {name: driver_node, namespace: /target, nice: 10}
  - {name: target_node, namespace: /, nice: 10}
  - {name: calibration_node, namespace: /, nice: 10, params: {spin: false}}
  - {name: localizer_node, namespace: /, rt_priority: 11, container: chain}
  - {name: tracker_node, namespace: /, rt_priority: 12, container: chain}
  - {name: planner_node, namespace: /, rt_priority: 13, ready_status: 'planner_node: start-up',
     restart_params: {preload_kernels: false}, container: chain}
  - {name: controller_node, namespace: /, rt_priority: 14, container: chain}
  # sim_node: /clock and the stepping timer at 50 Hz, odometry and ground truth at 25 Hz
  # (sim_node.yaml: 100/50 Hz): every use_sim_time node wakes for each /clock, and
  # the localizer, controller, calibration, target_node and recorder for each
  # odometry / ground-truth message; that CPU is taken from the image -> cmd_vel chain.
  - {name: sim_node, namespace: /, critical: true, sim_time: false, last: true,
     rt_priority: 10,
     params: {tick_period_s: 0.02, clock_period_s: 0.02, odom_period_s: 0.04,
              ground_truth_period_s: 0.04}}
