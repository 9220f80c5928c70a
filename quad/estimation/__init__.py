"""The controller's side of the sensor boundary: sensor records in, a state estimate out.

- ``low_state``: the one record that crosses from a robot (or the simulator) into the controller,
  the fields of a Go2's low-level state;
- ``kalman``: the linear Kalman filter over base position, velocity and feet (compiled), with its
  noise record;
- ``controller_model``: the controller's own MuJoCo model of the robot, which turns an estimated
  state into what the MPC and the WBIC read (mass matrix, bias forces, foot Jacobians);
- ``sensed``: the three joined: a LowState record to the controller's observation.
"""
