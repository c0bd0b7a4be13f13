"""File formats: MCAP episode logs, the LeRobot v3.0 Parquet dataset (conversion, statistics, validation), Hub export,
the original corpus's import and per-frame feature files."""
