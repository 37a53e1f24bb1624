"""aeroinspect: autonomous visual inspection of dark, confined industrial assets."""

__version__ = "0.1.0"
