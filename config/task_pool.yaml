# The task pool of the paper (Sec. V-A) on Talos. Task names are part of the interface.
robot: robot.yaml
support:            # the left sole stays on the ground: resolves the free flyer, never reported
  name: support
  type: placement
  frame: left_sole_link
tasks:
  - {name: com, type: com}
  - {name: two_feet, type: relative_placement, frame: right_sole_link, reference_frame: left_sole_link}
  - {name: right_grab, type: position, frame: gripper_right_base_link}
  - {name: left_grab, type: position, frame: gripper_left_base_link}
  - {name: right_screw, type: placement, frame: gripper_right_base_link}
  - {name: left_screw, type: placement, frame: gripper_left_base_link}
  - {name: gaze, type: gaze, frame: rgbd_optical_frame}
  - {name: head, type: placement, frame: head_2_link}
  - {name: chest, type: orientation, frame: torso_2_link}
regularisation:     # the posture task of real whole-body controllers (lowest level / low QP weight), unknown gain
  name: posture     # (zero allowed): accounted for in every analysis, reported as "regularisation", never a task
  type: posture
  references: [first_sample, half_sitting]
servo_lag:          # the measured joints lag the commanded ones through position servos (reverse_control/servo_lag.py):
  max_time_constant_s: 0.1   # bound of each group's slowest servo's time constant d/k = 2ζ√(I/k) [s]; 1/τ_max above every task gain
  groups:           # servos of one stiffness (joint-name prefixes): the legs carry the robot, the upper body may be softer
    legs: [leg]
    upper_body: [torso, arm, gripper, head]
