# Parameters of `ros2 run task_recognition mocap_ik` (task_recognition/nodes/mocap_ik.py) and the one home of the
# defaults of the per-frame IK of eq. (10)-(11) (task_recognition/mocap_ik.py: IKOptions.defaults(), which has none
# of its own), also used by `task-recognition bench ik`.
/mocap_ik:
  ros__parameters:
    mocap_config: ""                # tracked bodies (config/mocap.yaml); "" = the installed/shared one
    calibration: ""                 # eq. (12) constants (config/mocap_calibration.yaml); "" = the installed/shared one
    robot: ""                       # robot description (config/robot.yaml); "" = the installed/shared one
    bodies: []                      # body order of mocap/bodies; [] = the `bodies` list of mocap_config
    position_weight: 1.0            # [1/m] weight of the translational SE(3) error
    orientation_weight: 0.1         # [1/rad] weight of the rotational SE(3) error (≈ σ_p/σ_o of the mocap)
    max_iterations: 20              # Jacobian evaluations per frame at most
    tolerance: 1.0e-10              # relative cost/step tolerance of the solver
    min_bodies: 3                   # fewer visible bodies: the frame is reported, not solved
    max_position_residual_m: 0.05   # [m] a body farther than this after the fit fails the frame
    solver: lm                      # lm: bounded Levenberg-Marquardt (default, faster); scipy_trf: scipy least_squares
    failure_log_period_s: 1.0       # throttle of the "frame not solved" warning
    history_depth: 1000             # joint_states + base_pose are transient_local: the newest frames a late transient_local subscriber gets
    input_durability: volatile      # of mocap/bodies: transient_local behind mocap_sim following a robot (mocap chain: demo, tests)
