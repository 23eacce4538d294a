"""lfd.metrics (filled in with the concept)."""

__all__: list = []
