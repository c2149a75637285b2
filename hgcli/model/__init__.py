"""Robot models: link-side rigid-body dynamics from a URDF."""
