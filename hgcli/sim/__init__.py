"""A simulated elastic-joint arm logged as real stacks log it (``hgobs simulate``)."""
