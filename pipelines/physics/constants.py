"""Physical constants in SI units, with the values gprMax 4.0.1 uses."""

C0 = 299792458.0  # speed of light in vacuum, m/s
EPS0 = 8.8541878188e-12  # vacuum permittivity, F/m
MU0 = 1.25663706127e-06  # vacuum permeability, H/m
ETA0 = 376.7303134118051  # impedance of free space, ohm (gprMax's z0)
