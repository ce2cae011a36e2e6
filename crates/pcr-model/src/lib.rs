//! Cosserat-rod kinetostatics of parallel continuum robots: rods, joints, boundary-value residual, every formulation, J/C/K/W and strain. Pure math, no I/O.
