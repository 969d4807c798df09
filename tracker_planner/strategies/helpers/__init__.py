"""Building blocks the strategies share; none of these modules registers a strategy."""
