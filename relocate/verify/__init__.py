"""Verification of feedforwards in an independent, geometrically exact engine (Exudyn).

``relocate.verify.engine`` builds the engine model of a ManipulatorSpec,
``relocate.verify.replay`` replays a feedforward CSV in it and compares the end-effector
with the desired path, ``relocate.verify.fidelity`` compares the project's reduced models
with the engine (frequencies and open-loop responses). Exudyn is the optional extra
``verify``; importing this package does not import it.
"""
