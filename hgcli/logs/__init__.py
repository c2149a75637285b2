"""Log ingestion and writing: files in, arrays out (and back)."""
