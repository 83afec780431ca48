# Physics backend of sot_sim (sot_sim/physics.py): Talos tracking the stack of tasks' joint motion in MuJoCo.
# The robot is the task pool's URDF (robot.yaml) compiled by MuJoCo's URDF importer, with a free-floating base,
# a floor, and as its only collision geometry the sole boxes of `contact_urdf`.
urdf: package://example-robot-data/robots/talos_data/robots/talos_reduced.urdf
contact_urdf: package://example-robot-data/robots/talos_data/robots/talos_reduced_box.urdf
contact_links: [leg_left_6_link, leg_right_6_link]   # links whose box collisions are taken from contact_urdf
srdf: package://example-robot-data/robots/talos_data/srdf/talos.srdf   # rotor_params: armature = I_rotor · N²
timestep_s: 0.001           # physics and servo step; joints and base pose are recorded on the reference stamps (200 Hz)
settle_s: 0.5               # the robot first stands still on the floor under its servos (not recorded)
friction: 1.0               # sole/floor sliding friction coefficient
fall:                       # a motion whose base drops or tilts this much has fallen (excluded, counted)
  base_drop_m: 0.15
  base_tilt_deg: 30.0
# Servo settings. Joint groups by name prefix; kp [N·m/rad]; kd = 2 ζ sqrt(kp · (M_ii + armature)) with M_ii the
# joint's diagonal of the joint-space inertia at the reference posture (pinocchio); torques are clamped to
# torque_limit_scale × the URDF effort limits; the gravity feed-forward is the contact-consistent static
# torque of the reference posture (both soles carrying the weight).
servos:
  nominal:
    kp: {leg: 1000.0, torso: 1000.0, arm: 500.0, gripper: 500.0, head: 300.0}
    damping_ratio: 1.0
    gravity_feedforward: true
    velocity_feedforward: false
    torque_limit_scale: 1.0
  soft:                     # upper body (torso, arms, grippers, head) kp / 4
    kp: {leg: 1000.0, torso: 250.0, arm: 125.0, gripper: 125.0, head: 75.0}
    damping_ratio: 1.0
    gravity_feedforward: true
    velocity_feedforward: false
    torque_limit_scale: 1.0
  stiff:                    # every kp × 4
    kp: {leg: 4000.0, torso: 4000.0, arm: 2000.0, gripper: 2000.0, head: 1200.0}
    damping_ratio: 1.0
    gravity_feedforward: true
    velocity_feedforward: false
    torque_limit_scale: 1.0
