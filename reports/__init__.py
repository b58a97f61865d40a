"""reports: self-contained HTML (and JSON) built from stored results; never recomputes a verdict."""

__all__: list[str] = []
