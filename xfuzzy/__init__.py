"""xfuzzy: an explainable hybrid CNN + fuzzy (TSK) controller that learns to follow walls."""

__version__ = "0.1.0"
