"""IMD-Net: icosahedral mesh denoising (model, losses, noise, metrics, data, training, inference).

Examples
--------
>>> import imdnet
>>> imdnet.IMDNet(r=6).n_parameters()
925580
"""

from imdnet.denoise import DEFAULT_MODEL, denoise, denoise_icosphere, from_pretrained, load_default_model
from imdnet.losses import curvature_loss, edge_mean_curvature, edge_topology, position_loss, total_loss
from imdnet.metrics import angular_error, distance_error
from imdnet.models import IMDNet
from imdnet.noise import NOISE_LEVELS, gaussian_normal_noise, impulsive_noise, tangential_noise

__version__ = "0.1.0"

__all__ = [
    "DEFAULT_MODEL",
    "IMDNet",
    "NOISE_LEVELS",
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
]
