# The nine motions of the paper's Table I (Hak et al. 2012, Sec. V-A), on Talos. See sot_sim/scenarios.py.
# Each stack is in priority order (first = highest); the support constraint on the left sole is implicitly
# above every stack. Gains λ are in [1/s] (eq. 1); translations in [m] (world frame), rpy in [rad].
# com, two_feet and chest are hold tasks: they keep their initial value (static balance, flat feet, chest).
pool: task_pool.yaml
defaults:
  duration_s: 3.0
  rate_hz: 200.0
  hold_gain: 2.0          # gain of hold tasks in the stack (their error stays ~0; reported as null)

scenarios:
  "1":
    description: both hands reach forward while looking at a point on the table in front (motion 1.a)
    stack:
      - {task: right_grab, gain: 2.0, target: {relative: {translation: [0.20, -0.02, 0.16]}}}
      - {task: left_grab, gain: 1.6, target: {relative: {translation: [0.17, 0.03, 0.18]}}}
      - {task: gaze, gain: 2.5, target: {relative: {point: [1.5, 0.0, 1.0]}}}
      - {task: com, target: {hold: true}}
      - {task: two_feet, target: {hold: true}}

  "2a":
    description: the right hand reaches forward; the left hand moves only as a side effect
    stack:
      - &reach_2 {task: right_grab, gain: 2.2, target: {relative: {translation: [0.24, -0.02, 0.16]}}}
      - {task: com, target: {hold: true}}
      - {task: two_feet, target: {hold: true}}

  "2b":
    description: same reach, but the left hand is driven to where it ended in 2a (ambiguous with 2a)
    stack:
      - {task: left_grab, gain: 1.7, target: {final_of: "2a"}}
      - *reach_2
      - {task: com, target: {hold: true}}
      - {task: two_feet, target: {hold: true}}

  "3a":
    description: look at an object low on the right while the right hand reaches for it (grab)
    stack:
      - &gaze_3 {task: gaze, gain: 2.6, target: {relative: {point: [1.2, -0.5, 0.9]}}}
      - {task: right_grab, gain: 1.8, target: {relative: {translation: [0.25, 0.05, 0.12]}}}
      - {task: com, target: {hold: true}}
      - {task: two_feet, target: {hold: true}}

  "3b":
    description: same gaze; the right hand goes to 3a's final position with a turned wrist (screw)
    stack:
      - *gaze_3
      - {task: right_screw, gain: 1.8, target: {final_of: "3a", offset: {rpy: [0.0, 0.0, 0.5]}}}
      - {task: com, target: {hold: true}}
      - {task: two_feet, target: {hold: true}}

  "4a":
    description: an object occludes the view; the robot leans to its right to gaze past it, the left hand is dragged
    stack:
      - {task: gaze, gain: 1.9, target: {relative: {point: [1.0, -0.9, 0.8]}}}
      - {task: com, target: {hold: true}}
      - {task: two_feet, target: {hold: true}}

  "4b":
    description: the left hand is driven to its final placement of 4a; the gaze is uncontrolled
    stack:
      - {task: left_screw, gain: 2.0, target: {final_of: "4a"}}
      - {task: com, target: {hold: true}}
      - {task: two_feet, target: {hold: true}}

  "5a":
    description: the right hand reaches a point while the robot looks at that point
    stack:
      - {task: right_grab, gain: 1.8, target: {absolute: &point_5 [0.38, -0.40, 1.02]}}
      - {task: gaze, gain: 3.0, target: {relative: {point: *point_5, image: [0.0, 0.5]}}}
      - {task: com, target: {hold: true}}
      - {task: two_feet, target: {hold: true}}

  "5b":
    description: the same reach with the chest orientation held instead of the gaze
    stack:
      - {task: right_grab, gain: 1.8, target: {absolute: *point_5}}
      - {task: chest, target: {hold: true}}
      - {task: com, target: {hold: true}}
      - {task: two_feet, target: {hold: true}}
