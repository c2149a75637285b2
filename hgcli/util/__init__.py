"""Utilities every layer uses: atomic writes, checked inputs, safe text, native stderr."""
