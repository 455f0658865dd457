from master.report.report import write_report  # noqa: F401  (the report's entry point)
