"""IMD-Net models."""

from .imdnet import ARCHS, FEATURES, PAPER_WIDTHS, IMDNet

__all__ = ["ARCHS", "FEATURES", "IMDNet", "PAPER_WIDTHS"]
