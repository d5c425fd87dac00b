# A three-link planar arm, two flexible links and a rigid hand, that tracks the pose of
# its end-effector: the point
# (x, y) and the angle phi of the last body's axis from the x axis (task: pose), so its
# three joints are fixed by the three task coordinates (relocate.systems.schema).
# Run:  relocate describe examples/three_link_pose.yaml
name: three_link_pose
material: {E: 7.0e10, rho: 2700, damping: 1.0e-3}   # aluminium
modes: 2
reduction: bare
task: pose
bodies:
  - name: upper_arm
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
      - {kind: rigid, start: 0.24, end: 0.28, mass: 0.25, inertia: 5.0e-5}
  - name: hand
    joint: {kind: revolute, parent: forearm, at: 0.28}
    parts:
      - {kind: rigid, start: 0.0, end: 0.12, mass: 0.15, inertia: 2.0e-4}
end_effector: {body: hand}
# from (0.15, -0.45) pointing along +x to (0.35, -0.40) pointing 30 degrees up
trajectory: {start: [0.15, -0.45, 0.0], end: [0.35, -0.40, 0.5235987755982988],
             t0: 0.2, tf: 1.2, horizon: 1.6, guess: [0.3, 1.8, -2.1]}
