"""Log ingestion: any container in, each signal out as arrays (reader is the front door)."""
