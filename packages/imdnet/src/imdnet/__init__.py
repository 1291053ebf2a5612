"""IMD-Net: icosahedral mesh denoising (model, losses, noise, metrics, data, training, inference).

The public names below are imported on first use (``imdnet.denoise``, from :mod:`imdnet.pipeline`, imports
torch, ``imdnet.noise`` only numpy), so ``import imdnet.noise`` or ``import imdnet.shapes`` does not pay for torch.

Examples
--------
>>> import imdnet
>>> imdnet.IMDNet(r=6).n_parameters()
925580
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from imdnet._lazy import lazy_names

__version__ = "0.1.0"

#: public name -> the submodule that defines it
_SOURCES = {
    "DEFAULT_MODEL": "imdnet.pipeline",
    "denoise": "imdnet.pipeline",
    "denoise_icosphere": "imdnet.pipeline",
    "from_pretrained": "imdnet.pipeline",
    "load_default_model": "imdnet.pipeline",
    "curvature_loss": "imdnet.losses",
    "edge_mean_curvature": "imdnet.losses",
    "edge_topology": "imdnet.losses",
    "position_loss": "imdnet.losses",
    "total_loss": "imdnet.losses",
    "angular_error": "imdnet.metrics",
    "distance_error": "imdnet.metrics",
    "IMDNet": "imdnet.models",
    "ImdnetError": "imdnet.errors",
    "InternalError": "imdnet.errors",
    "ModelFileError": "imdnet.errors",
    "ShapeBuildError": "imdnet.errors",
    "StaleRunError": "imdnet.errors",
    "TrainingError": "imdnet.errors",
    "NOISE_LEVELS": "imdnet.noise",
    "gaussian_normal_noise": "imdnet.noise",
    "impulsive_noise": "imdnet.noise",
    "tangential_noise": "imdnet.noise",
}

__all__ = [
    "DEFAULT_MODEL",
    "IMDNet",
    "ImdnetError",
    "InternalError",
    "ModelFileError",
    "NOISE_LEVELS",
    "ShapeBuildError",
    "StaleRunError",
    "TrainingError",
    "angular_error",
    "curvature_loss",
    "denoise",
    "denoise_icosphere",
    "distance_error",
    "edge_mean_curvature",
    "edge_topology",
    "from_pretrained",
    "gaussian_normal_noise",
    "impulsive_noise",
    "load_default_model",
    "position_loss",
    "tangential_noise",
    "total_loss",
]  # the keys of _SOURCES (tests/test_startup.py checks)

if TYPE_CHECKING:  # what type checkers and IDEs see: the names as eager imports
    from imdnet.errors import ImdnetError, InternalError, ModelFileError, ShapeBuildError, StaleRunError, TrainingError
    from imdnet.losses import curvature_loss, edge_mean_curvature, edge_topology, position_loss, total_loss
    from imdnet.metrics import angular_error, distance_error
    from imdnet.models import IMDNet
    from imdnet.noise import NOISE_LEVELS, gaussian_normal_noise, impulsive_noise, tangential_noise
    from imdnet.pipeline import DEFAULT_MODEL, denoise, denoise_icosphere, from_pretrained, load_default_model


__getattr__, __dir__ = lazy_names("imdnet", _SOURCES, globals())
