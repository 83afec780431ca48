# colcon workspace of this repository: the packages live in ../src.
# colcon reads this file when run from ros2_ws/ (`cd ros2_ws && colcon build`), as `make build` does.
# Export AMENT_PREFIX_PATH=<repo>/.venv first so the pip-installed ROS 2 packages are found.
# No --symlink-install: colcon cannot symlink the data_files taken from ../config. Installed scripts
# still run the live source code, which the venv imports through its editable install of src/*.
build:
  base-paths: ["../src"]
test:
  base-paths: ["../src"]
list:
  base-paths: ["../src"]
