"""The shared core every layer builds on: vehicle, target, scenario, state layout, wire numbers,
paths, errors, version and the shared compiled kinematics. It imports nothing else of quadfail and no ROS."""
