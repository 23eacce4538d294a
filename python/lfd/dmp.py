"""lfd.dmp (filled in with the concept)."""

__all__: list = []
