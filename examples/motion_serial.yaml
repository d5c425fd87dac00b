# A new motion of the serial preset for `relocate feedforward` (any trajectory kind of
# docs/machines.md): a rest-to-rest diagonal line, 1 s, analysed to 1.6 s.
kind: line
start: [0.20, -0.40]
end: [0.32, -0.50]
t0: 0.2
tf: 1.2
horizon: 1.6
