# The 060EA electric locomotive driving wheelset of the paper "On the bending vibration of a
# train driving wheelset", SI units.
# Exponents carry a sign (2.1e+11): PyYAML reads 2.1e11 as a string.
/**:
  ros__parameters:
    wheelset:
      id: "060EA-axle-1"        # hardware_id in diagnostics
      axle_length: 2.11         # l [m]
      axle_diameter: 0.1991     # d [m]
      youngs_modulus: 2.1e+11   # E [Pa]
      density: 7850.0           # rho [kg/m^3]
      wheel_mass: 500.0         # M_r [kg], each wheel
      wheel_inertia: 48.82      # J_r [kg m^2], each wheel (the paper's value; see docs/model.md)
      wheel_position: 0.305     # a [m], from each axle end
      gear_mass: 350.0          # M_c [kg] (0 = no gear)
      gear_inertia: 17.0        # J_c [kg m^2]
      gear_position: 0.52       # c [m], from x = 0
      wheel_polar_inertia: 48.82  # [kg m^2] about the axle, each wheel (docs/rotation.md)
      gear_polar_inertia: 17.0  # [kg m^2] about the axle (docs/rotation.md)
      wheel_radius: 0.625       # rolling radius [m] (1.25 m wheel)
    model:
      elastic_modes: 2          # 2 = the paper's model; more = converged
      damping_ratio: 0.02       # modal viscous damping of the elastic modes
