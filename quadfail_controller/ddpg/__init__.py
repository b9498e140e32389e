"""The DDPG controller: a policy trained offline (`train`), a compiled actor in flight (`policy`).

    quadfail ddpg train [--config config/ddpg/default.yaml] [--seed N] [--out DIR] [--resume]

trains a policy (models/ddpg/policy.pt + .json); the controller `ddpg` flies it. Module map, as `dp/`:
`kernels` (features, the actor MLP, mixing: compiled code), `policy_file` (file format, safe loading,
digests, PolicyFileError), `policy` (the controller), `train` (DDPG, every hyper-parameter in one
dataclass, the training curve), `checkpoint` (a training run's state on disk, to resume it exactly).
The symmetry that maps any rotor's loss onto rotor 4 is `quadfail_controller/symmetry.py`,
shared with `dp`; the flight-time modules never import `train` (nor torch).
"""
