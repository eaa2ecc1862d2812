# Named scenarios for `rr-arm simulate --scenario-name NAME` and load_scenario(name=NAME).
# Every key is documented in rr_arm/scenario.py and the config it names. Each
# scenario lists only what it changes from `report`, merged in with `<<: *report`
# (a YAML merge replaces a whole top-level key such as `controller:`, whose
# unnamed fields then take their defaults, which are the report's).

# The report's simulation: the shipped 2R with 0.5/0.5 m links and home
# θ1 = θ2 = δθ = 0.1 rad (arm.link_lengths and arm.home_bend, left at their
# defaults), R = I (its Fig. 3, top row). The report does not give Q; Q = I
# is our choice. Q and R null mean I.
report: &report
  arm:
    model: package://rr_arm/models/rr_arm.urdf
    task_coordinates: [x, y]
  plant_model: null
  plant_link_lengths: null
  trajectory: {goal: [-0.5, 0.6], waypoints: [], duration: 5.0, knot_period: 0.1}
  controller: {Q: null, R: null, design_model: report, reference: knots, synthesis: knot_lqr}
  simulation:
    duration: 6.0
    log_period: 0.01
    simulator:
      integration_scheme: runge_kutta3
      use_error_control: true
      accuracy: 1.0e-6
      max_step_size: 0.1

# The report's aggressive case: R = 0.1 I (its Fig. 3, bottom row).
report_low_r:
  <<: *report
  controller: {R: [[0.1, 0], [0, 0.1]], design_model: report}

# The report's model uncertainty: the controller designs for 0.5/0.5 m links,
# the simulated arm has 0.55/0.45 m.
model_uncertainty:
  <<: *report
  plant_link_lengths: [0.55, 0.45]

# A path through two waypoints; segment durations are in proportion to length.
waypoints:
  <<: *report
  trajectory:
    goal: [-0.5, 0.6]
    waypoints: [[0.6, 0.6], [0.0, 0.8]]

# Beyond the report: track p(t) itself with the nominal joint velocity fed
# forward, gains from the exact kinematic model at each knot.
feedforward:
  <<: *report
  controller:
    design_model: kinematic
    reference: continuous
    feedforward: true
    synthesis: knot_lqr

# The same with Drake's finite-horizon LQR (a Riccati-ODE TVLQR) along p(t).
finite_horizon:
  <<: *report
  controller:
    design_model: kinematic
    reference: continuous
    feedforward: true
    synthesis: finite_horizon
    Qf: null

# The feedforward controller starting 1 cm off the path (θ1 + 0.01 rad).
off_path_start:
  <<: *report
  initial_joint_offset: [0.01, 0.0]
  controller:
    design_model: kinematic
    reference: continuous
    feedforward: true
    synthesis: knot_lqr

# A redundant planar 3R arm (0.4, 0.35, 0.25 m links about +z) tracking x and
# y: three joints for two coordinates, resolved by the smallest joint motion.
planar_3r:
  <<: *report
  arm:
    model: package://rr_arm/models/planar_3r.urdf
    task_coordinates: [x, y]
    home: [0.2, 0.3, 0.3]
  trajectory: {goal: [-0.3, 0.5], duration: 5.0, knot_period: 0.1}
  controller:
    Q: [[1, 0], [0, 1]]
    R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    design_model: report

# A spatial articulated 3R arm (a turning column, a 0.4 m upper arm and a
# 0.35 m forearm that pitch about +y) tracking x, y and z.
spatial_3r:
  <<: *report
  arm:
    model: package://rr_arm/models/spatial_3r.urdf
    task_coordinates: [x, y, z]
    home: [0.0, -0.3, 0.6]
  trajectory: {goal: [0.1, 0.45, 0.55], duration: 5.0, knot_period: 0.1}
  controller:
    Q: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    design_model: report

# An industrial-style 6R arm with a spherical wrist tracking the pose of its
# flange `tool0`: a 0.39 m move while the tool, pointing down, turns 45° about
# the vertical. The path law with feedforward tracks it (the report's held
# knot lags its path by design). Q = I weighs 1 m like 1 rad: 1 mm like 0.057°.
industrial_6r_pose:
  <<: *report
  arm:
    model: package://rr_arm/models/industrial_6r.urdf
    end_effector_frame: tool0
    task_coordinates: [x, y, z, rx, ry, rz]
    home: [0.0, -0.6, 1.4, 0.0, 0.77, 0.0]
  trajectory:
    goal: [0.42, 0.35, 0.27]
    goal_orientation: [0.0, 1.57, 0.7853981633974483]
    duration: 5.0
    knot_period: 0.1
  controller: {design_model: kinematic, reference: continuous, feedforward: true}

# A redundant 7R arm in the shoulder-elbow-wrist layout tracking the pose of
# its flange: a 0.37 m move while the tool tilts 45° about the world x axis.
# Seven joints for six coordinates, resolved by the smallest joint motion.
redundant_7r_pose:
  <<: *report
  arm:
    model: package://rr_arm/models/redundant_7r.urdf
    end_effector_frame: tool0
    task_coordinates: [x, y, z, rx, ry, rz]
    home: [0.0, 0.8, 0.0, 1.4, 0.0, 0.94, 0.0]
  trajectory:
    goal: [0.5, 0.3, 0.45]
    goal_orientation: [2.356194490192345, 0.0015926535897931, 3.141592653589793]
    duration: 5.0
    knot_period: 0.1
  controller: {design_model: kinematic, reference: continuous, feedforward: true}

# The report's controller as it runs on an arm: sampled at 100 Hz on a
# measurement 20 ms old with 1 mm of noise. `rr-arm margins` says how much
# slower and later it may act.
sampled:
  <<: *report
  controller: {control_period: 0.01}
  sensor: {delay: 0.02, noise_std: 0.001, seed: 0}

# Drake's finite-horizon LQR on the discrete model, sampled and held at the
# knot period it is designed for: the tip lands on the path at every knot.
discrete_sampled:
  <<: *report
  controller:
    design_model: discrete
    reference: continuous
    feedforward: true
    synthesis: finite_horizon
    control_period: 0.1

# The report's arm with mass under torque limits of 2 N·m per joint: they clip
# the torque spikes with which the inverse dynamics answers each knot switch.
torque_limited:
  <<: *report
  plant: dynamic
  dynamics: {torque_limits: [2.0, 2.0]}

# TVLQR on the arm's dynamics (rr_arm.torque_law): the report's arm in the
# vertical plane, lifting its own links, its joint torques from its joint
# state [θ, θ̇] and the integral of its joint error, with Drake's LQR of the
# plant's linearization at every knot and the nominal inverse dynamics fed
# forward. R weighs the torques (1/(N·m)²); no inverse-dynamics servo.
torque_law:
  <<: *report
  plant: dynamic
  dynamics: {gravity_in_plane: true}
  controller:
    command: joint_torque
    reference: continuous
    feedforward: true
    R: [[1.0e-6, 0], [0, 1.0e-6]]
    velocity_weight: 1.0e-6
    integral_weight: 100.0

# The report's run over LCM, for `rr-arm driver` and `rr-arm control` in two
# shells: the driver publishes the 2R's status at 200 Hz, the controller
# commands it at 100 Hz. Drake's default LCM URL (multicast that stays on the
# machine); faults: none.
report_over_lcm:
  <<: *report
  controller: {control_period: 0.01}
  lcm: {status_period: 0.005, command_timeout: 0.2, status_timeout: 0.2}
