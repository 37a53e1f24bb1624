"""Feature extraction and matching (SPEC §2): ORB with an adaptive FAST threshold."""

from aeroinspect.features.frontend import (
    FRONTENDS,
    FrontEnd,
    FrontEndRunner,
    LearnedFrontEndRunner,
    Runner,
    get_frontend,
    make_runner,
)
from aeroinspect.features.matching import (
    StereoMatches,
    descriptor_distances,
    descriptor_matches,
    descriptor_neighbours,
    hamming_matrix,
    rotation_consistent,
    row_distances,
    stereo_match,
)
from aeroinspect.features.orb import Features, ORBConfig, ORBExtractor, extract_orb
from aeroinspect.features.thresholds import fast_thresholds

__all__ = [
    "FRONTENDS",
    "Features",
    "FrontEnd",
    "FrontEndRunner",
    "LearnedFrontEndRunner",
    "ORBConfig",
    "ORBExtractor",
    "Runner",
    "StereoMatches",
    "descriptor_distances",
    "descriptor_matches",
    "descriptor_neighbours",
    "extract_orb",
    "fast_thresholds",
    "get_frontend",
    "hamming_matrix",
    "make_runner",
    "rotation_consistent",
    "row_distances",
    "stereo_match",
]
