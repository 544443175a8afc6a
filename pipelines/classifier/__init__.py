"""Material classification of RoI crops (paper section IV-A-2, Table II) and the reward r_m."""

from .crops import CROP_PLANES, CROP_ROWS, CROP_SIZE, CropSpec, roi_crop
from .model import MaterialCNN
from .reward import confidence_reward, entropy_reward_literal

__all__ = ["CROP_PLANES", "CROP_ROWS", "CROP_SIZE", "CropSpec", "roi_crop", "MaterialCNN", "confidence_reward", "entropy_reward_literal"]
