"""JSON has no NaN or infinity: figures written as JSON go through :func:`finite`."""
import math


def finite(value):
    """``value`` with every NaN/inf float (inside dicts, lists, tuples) as None."""
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
