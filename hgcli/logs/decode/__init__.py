"""Message decoding: JointState and any other type, whole batches at a time."""
