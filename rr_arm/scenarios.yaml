# Named scenarios for `rr-arm simulate --scenario-name NAME` and load_scenario(name=NAME).
# Every key is documented in rr_arm/scenario.py. The report (../shared/report.md)
# does not give Q; Q = I is our choice.

# The report's simulation: R = I (its Fig. 3, top row).
report:
  arm: {link_lengths: [0.5, 0.5], home_bend: 0.1}
  plant_link_lengths: null
  trajectory: {goal: [-0.5, 0.6], waypoints: [], duration: 5.0, knot_period: 0.1}
  controller: {Q: [[1, 0], [0, 1]], R: [[1, 0], [0, 1]], design_model: report}
  simulation:
    duration: 6.0
    log_period: 0.01
    simulator:
      integration_scheme: runge_kutta3
      use_error_control: true
      accuracy: 1.0e-6
      max_step_size: 0.01

# The report's aggressive case: R = 0.1 I (its Fig. 3, bottom row).
report_low_r:
  arm: {link_lengths: [0.5, 0.5], home_bend: 0.1}
  plant_link_lengths: null
  trajectory: {goal: [-0.5, 0.6], waypoints: [], duration: 5.0, knot_period: 0.1}
  controller: {Q: [[1, 0], [0, 1]], R: [[0.1, 0], [0, 0.1]], design_model: report}
  simulation:
    duration: 6.0
    log_period: 0.01
    simulator:
      integration_scheme: runge_kutta3
      use_error_control: true
      accuracy: 1.0e-6
      max_step_size: 0.01

# The report's model uncertainty: the controller designs for 0.5/0.5 m links,
# the simulated arm has 0.55/0.45 m.
model_uncertainty:
  arm: {link_lengths: [0.5, 0.5], home_bend: 0.1}
  plant_link_lengths: [0.55, 0.45]
  trajectory: {goal: [-0.5, 0.6], waypoints: [], duration: 5.0, knot_period: 0.1}
  controller: {Q: [[1, 0], [0, 1]], R: [[1, 0], [0, 1]], design_model: report}
  simulation:
    duration: 6.0
    log_period: 0.01
    simulator:
      integration_scheme: runge_kutta3
      use_error_control: true
      accuracy: 1.0e-6
      max_step_size: 0.01

# A path through two waypoints; segment durations are in proportion to length.
waypoints:
  arm: {link_lengths: [0.5, 0.5], home_bend: 0.1}
  plant_link_lengths: null
  trajectory:
    goal: [-0.5, 0.6]
    waypoints: [[0.6, 0.6], [0.0, 0.8]]
    duration: 5.0
    knot_period: 0.1
  controller: {Q: [[1, 0], [0, 1]], R: [[1, 0], [0, 1]], design_model: report}
  simulation:
    duration: 6.0
    log_period: 0.01
    simulator:
      integration_scheme: runge_kutta3
      use_error_control: true
      accuracy: 1.0e-6
      max_step_size: 0.01

# Beyond the report: track p(t) itself with the nominal joint velocity fed
# forward, gains from the exact kinematic model at each knot.
feedforward:
  arm: {link_lengths: [0.5, 0.5], home_bend: 0.1}
  plant_link_lengths: null
  trajectory: {goal: [-0.5, 0.6], waypoints: [], duration: 5.0, knot_period: 0.1}
  controller:
    Q: [[1, 0], [0, 1]]
    R: [[1, 0], [0, 1]]
    design_model: kinematic
    reference: continuous
    feedforward: true
    synthesis: knot_lqr
  simulation: {duration: 6.0, log_period: 0.01}

# The same with Drake's finite-horizon LQR (a Riccati-ODE TVLQR) along p(t).
finite_horizon:
  arm: {link_lengths: [0.5, 0.5], home_bend: 0.1}
  plant_link_lengths: null
  trajectory: {goal: [-0.5, 0.6], waypoints: [], duration: 5.0, knot_period: 0.1}
  controller:
    Q: [[1, 0], [0, 1]]
    R: [[1, 0], [0, 1]]
    design_model: kinematic
    reference: continuous
    feedforward: true
    synthesis: finite_horizon
    Qf: null
  simulation: {duration: 6.0, log_period: 0.01}

# The feedforward controller starting 1 cm off the path (θ1 + 0.01 rad).
off_path_start:
  arm: {link_lengths: [0.5, 0.5], home_bend: 0.1}
  plant_link_lengths: null
  initial_joint_offset: [0.01, 0.0]
  trajectory: {goal: [-0.5, 0.6], waypoints: [], duration: 5.0, knot_period: 0.1}
  controller:
    Q: [[1, 0], [0, 1]]
    R: [[1, 0], [0, 1]]
    design_model: kinematic
    reference: continuous
    feedforward: true
    synthesis: knot_lqr
  simulation: {duration: 6.0, log_period: 0.01}
