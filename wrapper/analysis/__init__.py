"""Post-processing of run directories (paper sections 3 and 5, Fig 3).

Compute objects over plain arrays (freud style: construct with the geometry, ``accumulate`` frames, read tables):
  TransverseProfiles  center-averaged profiles across the gap, eqs 3, 4, 28, block-jackknife errors
  VirtualCamera       the experiment's imaging: visible spheres, tracked displacements at F, strip area fractions
  FlowDevelopment     cross-sectional averaged volume fraction along the track (Fig 3)
Run-directory drivers (used by the CLI): run_profiles, run_camera, run_development (granseg.analysis.run), each an
analysis class (ProfilesAnalysis, CameraAnalysis, DevelopmentAnalysis) on one base, RunAnalysis: prepare, one frame,
conclude; results are AnalysisResult objects with typed properties. Given an ensemble directory (replicas) they
combine the replicas with between-replica errors (granseg.analysis.ensemble: combine_replicas, error_calibration).
Comparisons: compare_profiles (run vs run, in standard errors), rms_vs_theory (Fig 6 overlay).
"""

from .camera import VirtualCamera, camera_strip_edges
from .compare import camera_vs_interior, compare_profiles, rms_vs_theory, summarize_comparison
from .ensemble import combine_replicas, ensemble_camera, ensemble_profiles, ensemble_steadiness, error_calibration
from .development import FlowDevelopment, track_abscissa
from .profiles import AnalysisError, TransverseProfiles, relative_number_fraction, slice_edges
from .run import (AnalysisResult, CameraAnalysis, DevelopmentAnalysis, ProfilesAnalysis, RunAnalysis, run_camera,
                  run_development, run_profiles)

__all__ = [
    "TransverseProfiles", "VirtualCamera", "FlowDevelopment", "AnalysisError", "AnalysisResult",
    "slice_edges", "camera_strip_edges", "relative_number_fraction", "track_abscissa",
    "compare_profiles", "camera_vs_interior", "summarize_comparison", "rms_vs_theory", "run_profiles", "run_camera", "run_development",
    "RunAnalysis", "ProfilesAnalysis", "CameraAnalysis", "DevelopmentAnalysis",
    "combine_replicas", "ensemble_profiles", "ensemble_camera", "ensemble_steadiness", "error_calibration",
]
