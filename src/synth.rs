//! Synthetic light fields computed by exact ray casting: planes, paper, constant, impulse, checker, noise, ramp.
