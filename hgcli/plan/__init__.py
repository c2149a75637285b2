"""Excitation design: the reference a robot should follow so a log of it identifies every
joint's stiffness to a σ stated beforehand (``hgobs plan``)."""
