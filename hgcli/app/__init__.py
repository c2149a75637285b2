"""The application: one log identified end to end, checked first, written out."""
