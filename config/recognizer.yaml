# Parameters of the `recognizer` node (task_recognition/nodes/recognizer.py; `recognizer --help` lists them
# with their ranges). Override with `--ros-args -p name:=value` or `--params-file FILE`.
/recognizer:
  ros__parameters:
    pool_file: task_pool.yaml      # relative: share/task_recognition/config/
    method: robust                 # paper | robust
    epsilon: 0.0                   # <= 0: automatic (noise floor); the paper used 0.07 (sim), 0.09 (mocap)
    skip_ms: 0.0                   # [ms] start of each motion left out (paper: 100 ms on the real robot)
    speed_threshold: 0.05          # [rad/s] a motion starts above this joint speed
    settle_time_s: 0.5             # [s] ... and ends after this long below it
    speed_window_s: 0.1            # [s] window of the joint-speed estimate
    pre_roll_s: 0.05               # [s] kept before the trigger (the paper's motions are fastest at t = 0)
    stream_timeout_s: 0.5          # [s] a motion ends after this long without samples (stamps / idle)
    reorder_window_s: 0.01         # [s] late samples within this (stamps) are put back in order
    merge_tolerance_s: 0.0005      # [s] JointState parts this close in stamp are one sample (split publishers)
    merge_wait_s: 0.3              # [s] a sample lacking a part waits this long (stamps) for it (lagging publisher, DDS resend)
    queue_depth: 5000              # joint_states messages kept by the middleware while busy (5 s at 1 kHz)
    input_durability: volatile     # of joint_states + base_pose: volatile for a robot; transient_local behind mocap_ik (the mocap chain)
    max_buffer_samples: 20000      # 100 s at 200 Hz
    min_motion_samples: 20         # shorter motions are refused (one line + /diagnostics WARN)
    max_analysis_rate_hz: 0.0      # [Hz] faster motions analysed on every k-th sample (0: all; see --help)
    analysis_processes: 2          # analyses that may run at once (an unexplained motion takes seconds: it no longer holds back the next)
    max_pending_analyses: 4        # motions waiting for the analysis process; beyond: refused with a WARN
    auto_analyze: true
    use_base_pose: true            # match base_pose to joint_states by stamp (else: from the support foot)
    markers_frame: world           # frame_id of ~/markers (the detected targets for RViz / Foxglove)
