"""Place classification from range scans: category evidence for places the robot visits.

A real robot has no room annotations, so the SPN's evidence at a visited place comes from
what it senses there. :mod:`.scan` casts (or resamples) a 360-degree range scan,
:mod:`.features` describes it rotation-invariantly, :mod:`.model` turns the description
into calibrated likelihoods P(scan | category), :mod:`.file` stores a trained classifier,
:mod:`.samples` builds training data from labelled sequences, :mod:`.evaluation` scores and
:mod:`.compare` measures the settings across COLD's buildings.
No ROS imports: the ROS side hands over arrays (:func:`place_likelihoods`).
"""

from topo_spn.classifier.errors import ClassifierError
from topo_spn.classifier.file import ClassifierFileError, load_place_classifier, save_place_classifier
from topo_spn.classifier.model import ClassifierConfig, PlaceClassifier, place_likelihoods
from topo_spn.classifier.samples import PlaceSamples, SampleError, place_samples
from topo_spn.classifier.scan import RayEnd, Scan, ScanConfig, ScanError, cast_scans, resample_laser_scan

__all__ = [
    "ClassifierConfig",
    "ClassifierError",
    "ClassifierFileError",
    "PlaceClassifier",
    "PlaceSamples",
    "RayEnd",
    "SampleError",
    "Scan",
    "ScanConfig",
    "ScanError",
    "cast_scans",
    "load_place_classifier",
    "place_likelihoods",
    "place_samples",
    "resample_laser_scan",
    "save_place_classifier",
]
