"""The DP lookup controller: dynamic programming offline (`build`), a table look-up in flight (`policy`).

    quadfail dp build [--vehicle V] [--rotor K] [--reward ours|altitude_rate|switched] [--out FILE]

builds a table (models/dp/<vehicle>_rotor<k>.npz + .json); the controller `dp` flies it. Module map:
`frame` (the reduced state), `law` (the law's packed parameters), `build` (plant transitions, value
iteration), `table` (file format and its checks), `policy` (the controller), `kernels` (compiled code).
The symmetry of the X layout is `quadfail_controller/symmetry.py`, shared with `ddpg`; the flight-time
modules never import `build`.
"""
