# Parameters of `ros2 run sot_sim mocap_sim` (sot_sim/nodes/mocap_sim_node.py). Measurement model: sot_sim/mocap.py.
/mocap_sim:
  ros__parameters:
    source: scenario                # scenario: simulate `scenario` and stream its mocap; joint_states: follow joint_states (+ base_pose)
    scenario: "2a"                  # scenario id of scenarios_file (source: scenario)
    scenarios_file: ""              # "" = the shared config/scenarios.yaml; relative = from the current dir, else the config dir
    mocap_config: ""                # "" = the shared config/mocap.yaml (bodies, simulated unknown frames, noise defaults)
    bodies: []                      # body order of mocap/bodies; [] = the `bodies` list of mocap_config
    duration_s: 0.0                 # [s] motion duration (source: scenario); 0 = the scenario's own
    rate_hz: 200.0                  # [Hz] mocap frame rate (source: scenario)
    lead_in_s: 0.5                  # [s] the robot stands still before the motion (source: scenario)
    position_std_m: -1.0            # [m] σ_p per axis; < 0 = mocap_config's noise.position_std_m
    orientation_std_deg: -1.0       # [deg] σ_o per axis; < 0 = mocap_config's noise.orientation_std_deg
    occlusion_probability: -1.0     # per body per frame; < 0 = mocap_config's noise.occlusion_probability
    flexibility_amplitude_deg: -1.0 # [deg] start-up ankle flexibility; < 0 = mocap_config's (0 there: off)
    seed: 0                         # noise and occlusion random seed
    loop: false                     # source scenario: start over at the end instead of exiting
    min_subscribers: 1              # mocap/bodies subscriptions to wait for before the first frame (0: don't wait)
    subscriber_timeout_s: 0.0       # [s] give up waiting for subscribers after this long (0: wait forever)
    start_delay_s: 0.5              # [s] pause between the subscribers matching and the first frame
    linger_s: 1.0                   # [s] stay up this long after the motion (source scenario)
    history_depth: 1000             # source joint_states: mocap/bodies is transient_local, the newest frames a late subscriber gets
