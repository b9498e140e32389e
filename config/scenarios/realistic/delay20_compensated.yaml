# The realistic suite: realistic/delay20 (the same seed, so the same starts) with the controller told the delays: it
# predicts the state its command will meet (quadfail_controller/delay_compensation.py).
name: realistic_delay20_compensated
description: rotor 4 lost at 1 s, 20 ms state and 20 ms command delay, compensated by prediction
vehicle: hummingbird
controller: dp
controller_knows_fault: true
duration_s: 30
control_rate_hz: 100
target: {altitude_m: 100.0}
initial_state: {Zn: -100.0}
randomize: {U: [-0.5, 0.5], V: [-0.5, 0.5], phi: [-0.05, 0.05], theta: [-0.05, 0.05], psi: [-3.14159, 3.14159]}
faults:
  - {rotor: 4, time_s: 1.0, effectiveness: 0.0}
transient_s: 10
runs: 1000
seed: 1252
delay: {state_periods: 2, command_periods: 2, compensate: true}   # the controller predicts over the 40 ms
