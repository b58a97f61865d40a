"""harness: the exact oracle, case families, properties, targets, campaigns and the CLI.

Imports robustray, never the other way round (docs/design.md section 1).
"""

__all__: list[str] = []
