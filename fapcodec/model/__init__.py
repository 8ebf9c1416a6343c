"""The head model: assets, the spline basis N of eq. (1) and the FAP deformation of eq. (5)."""

from fapcodec.model.assets import HeadModel, load_model, model_directory
from fapcodec.model.deformation import Deformer

__all__ = ["Deformer", "HeadModel", "load_model", "model_directory"]
