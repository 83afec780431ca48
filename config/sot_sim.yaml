# Parameters of `ros2 run sot_sim sot_sim` (sot_sim/nodes/sot_sim_node.py; `sot_sim --help` lists them with
# their ranges). Override with `--ros-args -p name:=value` or `--params-file FILE`.
/sot_sim:
  ros__parameters:
    scenario: "2b"               # scenario id of scenarios_file (the paper's motions: 1, 2a ... 5b)
    scenarios_file: ""           # "" = the installed/shared config/scenarios.yaml; relative = from the current dir, else the config dir
    pool_file: ""                # "" = the `pool:` of scenarios_file; relative = from the current dir, else the config dir
    duration_s: 0.0              # [s] motion duration; 0 = the scenario's own (3 s for the paper's motions)
    rate_hz: 200.0               # [Hz] sampling rate of the simulation and of joint_states
    physics: ""                  # "" = the kinematic motion; nominal / soft / stiff = tracked by Talos in MuJoCo (sot_sim/physics.py)
    physics_file: ""             # "" = the installed/shared config/physics.yaml; relative = from the current dir, else the config dir
    lead_in_s: 0.5               # [s] the robot stands still before the motion (a recognizer needs to see its start)
    real_time: true              # true: one sample per 1/rate_hz; false: publish as fast as possible
    loop: false                  # start the motion over at its end instead of exiting
    min_subscribers: 1           # wait for this many joint_states subscriptions before the first sample (0 = don't)
    subscriber_timeout_s: 30.0   # [s] give up waiting after this long and publish anyway (0 = wait forever)
    linger_s: 1.0                # [s] stay up after the motion (late subscribers still get the latched ground truth)
