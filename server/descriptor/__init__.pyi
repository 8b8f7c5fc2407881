__all__ = [
    "DEFAULT_LAYERS",
    "LPIPS_LAYERS",
    "PADDINGS",
    "VGGWeights",
    "WeightsError",
    "build_gram",
    "build_gram_loss_grad",
    "build_lpips",
    "default_model_dir",
    "export_models",
    "get_session",
    "gram_layers",
    "gram_loss_grad",
    "gram_matrices",
    "layer_sequence",
    "load_lpips_archive",
    "load_user_weights",
    "lpips_distance",
    "model_info",
]

from ._build import PADDINGS, build_gram, build_gram_loss_grad, build_lpips
from ._export import default_model_dir, export_models
from ._session import get_session, gram_layers, gram_loss_grad, gram_matrices, lpips_distance, model_info
from ._vgg import DEFAULT_LAYERS, LPIPS_LAYERS, VGGWeights, layer_sequence
from ._weights import WeightsError, load_lpips_archive, load_user_weights
