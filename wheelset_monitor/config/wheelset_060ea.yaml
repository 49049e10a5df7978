# The 060EA electric locomotive driving wheelset of the paper "On the bending vibration of a
# train driving wheelset". Units, ranges and descriptions of every parameter: docs/parameters.md
# (SI units). Exponents carry a sign (2.1e+11), as YAML 1.1 readers need.
/**:
  ros__parameters:
    wheelset:
      id: "060EA-axle-1"
      axle_length: 2.11
      axle_diameter: 0.1991
      youngs_modulus: 2.1e+11
      density: 7850.0
      wheel_mass: 500.0
      wheel_inertia: 48.82  # the paper's value; see docs/model.md
      wheel_position: 0.305
      gear_mass: 350.0
      gear_inertia: 17.0
      gear_position: 0.52
      wheel_polar_inertia: 48.82
      gear_polar_inertia: 17.0
      wheel_radius: 0.625
    model:
      elastic_modes: 2
      damping_ratio: 0.02
