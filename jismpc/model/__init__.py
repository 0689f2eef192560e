"""The robot model: presets (data) and the reduced Pinocchio model the MPC linearizes."""
