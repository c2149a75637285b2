"""The ``hgobs`` command line: options in, the application called, results shown."""
