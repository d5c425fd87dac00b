# A pick-and-place with the two-link example arm (examples/two_link.yaml): from the pick
# point up over an obstacle to the place point, at rest at each waypoint (blend: rest,
# each segment the ninth-order rest-to-rest polynomial; blend: smooth would pass the
# middle point without stopping). Units SI, angles in rad.
# Run:  relocate describe examples/pick_and_place.yaml --plot path.png
name: pick_and_place
material: {E: 7.0e10, rho: 2700, damping: 1.0e-3}   # aluminium
modes: 2
reduction: bare
bodies:
  - name: upper_arm
    # hangs along -y at joint angle 0: the frame of Eq. (10)
    joint: {kind: revolute, parent: ground, at: [0.0, 0.0], angle: -1.5707963267948966}
    parts:
      - {kind: rigid, start: 0.0, end: 0.05, mass: 0.40, inertia: 2.0e-4}
      - {kind: elastic, start: 0.05, end: 0.30, thickness: 2.0e-3, height: 0.05, elements: 12}
      - {kind: rigid, start: 0.30, end: 0.34, mass: 0.60, inertia: 3.0e-4}
  - name: forearm
    joint: {kind: revolute, parent: upper_arm, at: 0.34}
    parts:
      - {kind: rigid, start: 0.0, end: 0.04, mass: 0.20, inertia: 8.0e-5}
      - {kind: elastic, start: 0.04, end: 0.24, thickness: 1.5e-3, height: 0.03, elements: 12}
      - {kind: rigid, start: 0.24, end: 0.26, mass: 0.08, inertia: 4.0e-6}
end_effector: {body: forearm}
trajectory:
  kind: waypoints
  points: [[0.12, -0.40], [0.21, -0.30], [0.30, -0.40]]   # pick, over the obstacle, place
  times: [0.2, 0.8, 1.4]                                  # s
  blend: rest
  horizon: 1.8
