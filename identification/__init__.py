"""System identification: excitation signals, datasets, NNARX models, training, validation."""

from identification.dataset import Dataset
from identification.errors import IdentificationError
from identification.nnarx import Lags, NNARXModel, Scaling

__all__ = ["Dataset", "IdentificationError", "Lags", "NNARXModel", "Scaling"]
