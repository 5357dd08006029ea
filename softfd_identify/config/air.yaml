# The chambers' air for the monitor's command-driven air estimate (softfd_identify.air_estimate): the pumps'
# datasheet values and each chamber's volume at rest and fully inflated (its pump at full duty against the
# leak: the chamber filled with water through its tube measures both). SI units (m^3, m^3/s, Pa, K). A lab
# writes its own (train --air FILE); these are the demo plant's (softfd_sim's shipped converged trunk), and
# test_air_estimate.py holds them equal to the simulator's.
air:
  rest_volume: 2.961e-05       # m^3, each of the 3 chambers at rest
  full_volume: 6.72e-05        # m^3, each fully inflated (51.3 kPa here: full_inflation_pressure)
  free_flow: 3.3e-05           # m^3/s, a pump's free flow (2 L/min)
  stall_pressure: 52500.0      # Pa, the inflating pump's largest gauge pressure
  vacuum_pressure: -5000.0     # Pa, the deflating pump's lowest gauge pressure
  leak_conductance: 1.5e-11    # m^3/(s Pa), valve seat and fittings
  dead_band: 0.001             # |u| below this closes the valve
  p_atm: 101325.0              # Pa
  temperature: 293.15          # K
