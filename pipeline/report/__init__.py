"""``pvae report``: the study's tables and figures beside the paper's (reports/report.md and .html)."""
