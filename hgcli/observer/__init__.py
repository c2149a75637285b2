"""The high-gain observers of Nicosia & Tornambè (1989): gains, ε, exact discretization."""
