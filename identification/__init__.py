"""System identification: excitation signals, datasets, NNARX models, training, validation."""

from plantlab.identification.dataset import Dataset
from plantlab.identification.errors import IdentificationError
from plantlab.identification.nnarx import Lags, NNARXModel, Scaling

__all__ = ["Dataset", "IdentificationError", "Lags", "NNARXModel", "Scaling"]
