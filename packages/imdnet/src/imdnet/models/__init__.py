"""IMD-Net models."""

from .imdnet import ARCHS, PAPER_WIDTHS, IMDNet

__all__ = ["ARCHS", "IMDNet", "PAPER_WIDTHS"]
