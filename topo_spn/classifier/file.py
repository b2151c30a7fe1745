"""The place classifier file: one versioned, pickle-free archive (:mod:`topo_spn.spn.io`).

Header metadata: categories, category-set name, the :class:`ClassifierConfig` (scan settings
included), the temperature, the training prior and the feature names (a file written for
another feature set is refused, not silently misread). Tensors: the feature scaling as
``scaling/mean`` and ``scaling/scale``, the network's parameters as ``network/<name>``.
The archive writer puts it in place atomically (temporary file in the same folder, then
``os.replace``; the temporary is removed on any error).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from topo_spn.classifier.errors import ClassifierError
from topo_spn.classifier.features import FEATURE_NAMES
from topo_spn.classifier.model import ClassifierConfig, FeatureScaling, PlaceClassifier, build_network
from topo_spn.spn.io import Archive, read_archive_as, write_archive

KIND = "topo_spn.place_classifier"
KIND_VERSION = 1
_NETWORK = "network/"


class ClassifierFileError(ClassifierError):
    """A place classifier file cannot be used: missing, corrupt, another kind or version,
    inconsistent content or other categories than expected. The message names the file."""


def save_place_classifier(path: str | Path, classifier: PlaceClassifier) -> None:
    metadata = {
        "categories": list(classifier.categories),
        "category_set": classifier.category_set,
        "config": classifier.config.to_dict(),
        "temperature": classifier.temperature,
        "prior": classifier.prior.tolist(),
        "features": list(FEATURE_NAMES),
    }
    tensors = {
        "scaling/mean": torch.as_tensor(classifier.scaling.mean, dtype=torch.float64),
        "scaling/scale": torch.as_tensor(classifier.scaling.scale, dtype=torch.float64),
    }
    tensors.update({_NETWORK + name: value for name, value in classifier.network.state_dict().items()})
    write_archive(path, Archive(KIND, KIND_VERSION, metadata, tensors))


def load_place_classifier(path: str | Path, categories: Sequence[str] | None = None) -> PlaceClassifier:
    """Read a classifier; with ``categories``, the file must have exactly these, in this order
    (the likelihood columns must line up with the consumer's categories)."""
    archive = read_archive_as(ClassifierFileError, path, KIND, KIND_VERSION, "classifier")
    meta, tensors = archive.metadata, archive.tensors
    try:
        if (features := list(meta["features"])) != list(FEATURE_NAMES):
            raise ClassifierFileError(
                f"{path}: written for features {features}, this code computes {list(FEATURE_NAMES)}"
            )
        found = tuple(str(c) for c in meta["categories"])
        if categories is not None and found != tuple(categories):
            raise ClassifierFileError(f"{path}: classifier categories {list(found)}, expected {list(categories)}")
        config = ClassifierConfig.from_dict(meta["config"])
        network = build_network(config, len(FEATURE_NAMES), len(found))
        params = {k[len(_NETWORK) :]: v.float() for k, v in tensors.items() if k.startswith(_NETWORK)}
        expected = network.state_dict()
        if set(params) != set(expected) or any(params[k].shape != v.shape for k, v in expected.items()):
            raise ClassifierFileError(f"{path}: network tensors do not fit the stored config")
        network.load_state_dict(params)
        scaling = FeatureScaling(tensors["scaling/mean"].numpy(), tensors["scaling/scale"].numpy())
        return PlaceClassifier(
            categories=found,
            config=config,
            scaling=scaling,
            network=network,
            temperature=float(meta["temperature"]),
            prior=np.asarray(meta["prior"], dtype=np.float64),
            category_set=str(meta.get("category_set", "")),
        )
    except ClassifierFileError:
        raise
    except (KeyError, TypeError, AttributeError) as exc:
        raise ClassifierFileError(f"{path}: malformed classifier metadata ({type(exc).__name__}: {exc})") from None
    except ValueError as exc:  # ClassifierError, ScanError and numpy's conversions
        raise ClassifierFileError(f"{path}: inconsistent classifier: {exc}") from None
