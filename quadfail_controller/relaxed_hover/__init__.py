"""Relaxed hover: the classical model-based fault-tolerant controller.

[MD14] M. W. Mueller and R. D'Andrea, "Stability and control of a quadrocopter despite the complete
loss of one, two, or three propellers", ICRA 2014. The modules cite its parts by topic (dynamics,
relaxed hover, control: reduced attitude / linearisation / LQR / translational); the equation labels
(R1)-(R3) are ours. Everything is derived in FRD body and NED world axes.

model.py the rotational dynamics from the vehicle file; equilibrium.py the relaxed hover with one rotor
lost; lqr.py the Riccati solver; design.py linearisation and gains; policy.py the controller.
"""
