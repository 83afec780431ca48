# Parameters of the `replay` node (task_recognition/nodes/replay.py; `replay --help` lists them with their
# ranges). Command-line options (--rate, --loop, ...) override them; so do `--ros-args -p` and `--params-file`.
/replay:
  ros__parameters:
    rate: 1.0                # playback speed factor
    start_offset_s: 0.0      # [s] start this far into the bag
    loop: false
    topics: []               # bag topics to play; empty = all
    remap: []                # ["/joint_states:=/robot/joint_states", ...]
    wait_for: []             # topics needing subscribers before the first message; empty = the JointState topics
                             # (ground_truth ones excepted)
    wait_subscribers: 1      # subscriptions each of them needs (0 = do not wait)
    wait_node: recognizer    # only subscriptions of this node count (any namespace); "" = any node
    wait_timeout_s: 30.0     # [s] play anyway after waiting this long (0 = forever)
