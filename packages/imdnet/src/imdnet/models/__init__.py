"""IMD-Net models."""

from .imdnet import ARCHS, PAPER_WIDTHS, Arch, IMDNet, check_architecture

__all__ = ["ARCHS", "Arch", "IMDNet", "PAPER_WIDTHS", "check_architecture"]
