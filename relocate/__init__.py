"""relocate: feedforward control of flexible manipulators by model inversion and output
relocation (after Seifried, Burkhardt, Held: "Trajectory Control of Serial and Parallel
Flexible Manipulators Using Model Inversion")."""

__version__ = "0.1.0"
