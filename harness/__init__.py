"""harness: the exact oracle, case families, properties, targets, campaigns and the CLI.

Imports robustray, never the other way round (DESIGN.md section 1).
"""
