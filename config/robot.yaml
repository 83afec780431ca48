# Robot description used by the task pool (see task_recognition/robot.py).
# Any URDF pinocchio loads works: e.g. for the Unitree G1 in example-robot-data use
#   urdf: package://example-robot-data/robots/g1_description/urdf/g1_29dof.urdf  (and a pool with its frames).
urdf: package://example-robot-data/robots/talos_data/robots/talos_reduced.urdf
srdf: package://example-robot-data/robots/talos_data/srdf/talos.srdf
reference_configuration: half_sitting
free_flyer: true
locked_joints: [gripper_left_joint, gripper_right_joint]   # never driven by the stack of tasks
