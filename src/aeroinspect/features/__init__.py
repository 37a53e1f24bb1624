"""Feature extraction and matching (SPEC §2): ORB with an adaptive FAST threshold."""

from aeroinspect.features.frontend import FRONTENDS, FrontEnd, FrontEndRunner, get_frontend
from aeroinspect.features.matching import (
    StereoMatches,
    hamming_matches,
    hamming_matrix,
    rotation_consistent,
    stereo_match,
)
from aeroinspect.features.orb import Features, ORBConfig, ORBExtractor, extract_orb
from aeroinspect.features.thresholds import fast_thresholds

__all__ = [
    "FRONTENDS",
    "Features",
    "FrontEnd",
    "FrontEndRunner",
    "ORBConfig",
    "ORBExtractor",
    "StereoMatches",
    "extract_orb",
    "fast_thresholds",
    "get_frontend",
    "hamming_matches",
    "hamming_matrix",
    "rotation_consistent",
    "stereo_match",
]
