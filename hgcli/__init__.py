"""hgobs: identify joint stiffness of elastic-joint robots from logs with high-gain observers."""

__version__ = "0.1.0"
