"""File formats: MCAP episode logs (and, later, the LeRobot Parquet dataset and Hub export)."""
