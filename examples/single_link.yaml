# A single flexible link: a motor hub, an elastic aluminium beam and a tip mass, moving
# in the horizontal plane (relocate.systems.schema). The task is the hub angle
# (task: joints): the trajectory prescribes the joint angle, and the output
# y = q + Gamma q_e is the paper's with Gamma = 0 the hub (rigid) output and the
# geometric Gamma the tip deflection seen as an angle from the hub.
# Run:  relocate describe examples/single_link.yaml
name: single_link
material: {E: 7.0e10, rho: 2700, damping: 1.0e-3}   # aluminium
modes: 2
reduction: bare
task: joints
bodies:
  - name: link
    joint: {kind: revolute, parent: ground, at: [0.0, 0.0]}
    parts:
      - {kind: rigid, start: 0.0, end: 0.05, mass: 0.5, inertia: 2.0e-3}    # hub
      - {kind: elastic, start: 0.05, end: 0.65, thickness: 2.0e-3, height: 0.03, elements: 16}
      - {kind: rigid, start: 0.65, end: 0.68, mass: 0.2, inertia: 2.0e-5}   # tip mass
end_effector: {body: link}
trajectory: {kind: joint, start: [0.0], end: [0.8], t0: 0.2, tf: 1.2, horizon: 2.0}
